"""Built-in scenes: functions that return a ready ``Simulation``.

``SCENES`` maps each name to its builder; ``build(name, **overrides)`` calls it. Every builder
takes ``particles=N`` as an alternative to ``spacing``: the spacing is then chosen so that the
scene's fluid holds about N particles. Any other keyword goes to ``Simulation``.
"""
import math
import pathlib
from collections.abc import Callable

from . import scene_file
from .simulation import Simulation


def _spacing(spacing, particles, extents):
    """``spacing``, or with ``particles`` given, the largest spacing whose lattice fills a block
    of these extents with at least that many particles."""
    if particles is None:
        return spacing
    if isinstance(particles, bool) or not isinstance(particles, int) or particles < 1:
        raise ValueError(f"particles must be a positive int, got {particles!r}")
    s = (math.prod(extents) / particles) ** (1.0 / len(extents))
    while math.prod(math.floor(e / s + 1e-9) for e in extents) < particles:
        s *= 0.998
    return s


def dam_break(column_width: float = 1.0, column_height: float = 2.0, tank_width: float = 4.0,
              tank_height: float = 3.0, spacing: float = 0.02, solver: str | None = None,
              dim: int = 2, column_depth: float | None = None, tank_depth: float | None = None,
              particles: int | None = None, **options) -> Simulation:
    """A water column against the left wall of a tank, released at t = 0 (Koshizuka & Oka
    1996 with the defaults: column 1 × 2 m, tank 4 × 3 m). In 3D the column spans the tank's
    depth (0.64 m unless given). The column starts hydrostatic."""
    if dim == 3:
        tank_depth = 0.64 if tank_depth is None else tank_depth
        column_depth = tank_depth if column_depth is None else column_depth
    hi = (column_width, column_height) + ((column_depth,) if dim == 3 else ())
    spacing = _spacing(spacing, particles, hi)
    domain = (tank_width, tank_height) + ((tank_depth,) if dim == 3 else ())
    sim = Simulation(dim=dim, domain=domain, spacing=spacing, solver=solver, **options)
    sim.add_block(lo=(0.0,) * dim, hi=hi, hydrostatic=True)
    return sim


def pool_at_rest(width: float = 2.0, depth: float = 1.0, tank_height: float | None = None,
                 spacing: float = 0.02, solver: str | None = None, dim: int = 2,
                 tank_depth: float | None = None, particles: int | None = None,
                 **options) -> Simulation:
    """A tank of still water ``depth`` deep, filled wall to wall and initialised hydrostatic
    (p = ρ0 g depth), so it stays at rest. In 3D the tank is ``tank_depth`` (default: width/2)
    deep along z."""
    if dim == 3:
        tank_depth = width / 2.0 if tank_depth is None else tank_depth
    tank_height = 1.5 * depth if tank_height is None else tank_height
    spacing = _spacing(spacing, particles, (width, depth) + ((tank_depth,) if dim == 3 else ()))
    # the tank's width is a whole number of spacings so the lattice meets both walls
    cells = max(round(width / spacing), 2)
    width = cells * spacing
    if dim == 3:
        assert tank_depth is not None       # set above for dim == 3
        tank_depth = max(round(tank_depth / spacing), 2) * spacing
    domain = (width, tank_height) + ((tank_depth,) if dim == 3 else ())
    sim = Simulation(dim=dim, domain=domain, spacing=spacing, solver=solver, **options)
    sim.add_block(lo=(0.0,) * dim, hi=(width, depth) + ((tank_depth,) if dim == 3 else ()),
                  hydrostatic=True)
    return sim


def pool(particles: int = 20000, spacing: float = 0.05, depth_spacings: int = 30, dim: int = 2,
         preset: str | None = None, solver: str | None = None, stir: bool = True,
         stir_speed: float = 2.0, viscosity: bool = False, dtype: str = "float32",
         **options) -> Simulation:
    """Game-scale water: a wide, shallow tank ``depth_spacings`` particle spacings deep (30 ×
    0.05 m = 1.5 m of water) whose width grows with ``particles`` (in 3D, width and depth along
    z, 2 : 1), filled wall to wall and hydrostatic, twice as high as the water. With ``stir``
    a scripted stirrer (the ``sweep`` effect) sweeps back and forth through it at mid-depth at
    ``stir_speed`` m/s, so it is never a still pool. The ``fast`` (game) preset unless a
    ``solver`` or ``preset`` is named. Water's viscosity is an effect this scene leaves out: at
    5 cm spacing μ = 1e-3 Pa·s moves nothing visible (XSPH smooths the particle noise), and
    its pass would cost a tenth of the frame; ``viscosity=True`` adds it. float32 arrays: half
    the memory, the same density error as float64 here (``dtype="float64"`` for the other)."""
    if isinstance(particles, bool) or not isinstance(particles, int) or particles < 1:
        raise ValueError(f"particles must be a positive int, got {particles!r}")
    if preset is None and solver is None:
        preset = "fast"
    columns = math.ceil(particles / depth_spacings)      # lattice columns (2D) or cells (3D)
    if dim == 3:
        across = max(2, round(math.sqrt(columns / 2.0)))
        extent: tuple[float, ...] = (math.ceil(columns / across) * spacing, across * spacing)
    else:
        extent = (columns * spacing,)
    depth = depth_spacings * spacing
    width = extent[0]
    domain = (width, 2.0 * depth) + extent[1:]
    sim = Simulation(dim=dim, domain=domain, spacing=spacing, solver=solver, preset=preset,
                     viscosity=viscosity, dtype=dtype, **options)
    sim.add_block(lo=(0.0,) * dim, hi=(width, depth) + extent[1:], hydrostatic=True)
    if stir:
        middle = tuple(0.5 * e for e in extent[1:])
        ends = [(0.1 * width, 0.5 * depth) + middle, (0.9 * width, 0.5 * depth) + middle]
        sim.add_effect("sweep", points=ends, speed=stir_speed, radius=6 * spacing)
    return sim


SCENES: dict[str, Callable[..., Simulation]] = {
    "dam_break": dam_break,
    "pool_at_rest": pool_at_rest,
    "pool": pool,
}


def names() -> list[str]:
    """Every scene ``build`` knows by name: the Python builders and the built-in scene files."""
    return sorted(set(SCENES) | set(scene_file.built_in()))


def build(name: str | pathlib.Path, **overrides) -> Simulation:
    """The scene ``name`` built with ``overrides``: a Python builder of SCENES, a built-in scene
    file (engine/scene_files/<name>.toml), or the path of a scene file (engine.scene_file)."""
    if not isinstance(name, (str, pathlib.Path)):
        raise TypeError(f"scene must be a name or a path, got {name!r}")
    if name in SCENES:
        return SCENES[name](**overrides)
    files = scene_file.built_in()
    if name in files:
        return scene_file.load(files[name], **overrides)
    if str(name).endswith(".toml"):
        return scene_file.load(name, **overrides)
    raise ValueError(f"unknown scene {name!r}; known: {names()} (or a path to a .toml scene file)")
