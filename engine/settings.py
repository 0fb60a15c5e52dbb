"""A Simulation's settings: every constructor argument checked, then resolved against the
preset and the solver's defaults, before anything is built.

``resolve`` raises a ValueError or TypeError naming the first bad argument; what it returns
is plain data that the body, the solver and the effects are built from.
"""
from dataclasses import dataclass
from typing import Any

import numpy as np

from systems.core import checks
from systems.core.kernels import DENSITY_KERNELS
from systems.core.lattice import KERNEL_RADIUS, LATTICES, PACKED
from systems.core.materials import FluidMaterial
from systems.core.materials import material as resolve_material
from systems.viscosity_force import VISCOSITY_SOLVERS

from .presets import DEFAULT_PRESET, PRESETS, SOLVER_DEFAULTS
from .schedule import SOLVERS, solver_settings_class

STANDARD_GRAVITY = 9.81          # m/s²
STATE_EQUATIONS = {"linear": 1.0, "tait": 7.0}     # name → γ of p = c²ρ0/γ ((ρ/ρ0)^γ − 1)
# the neighbour lists' skin (fraction of h) a solver gets unless told (systems/neighbour_grid.py):
# where a substep moves particles a small part of h (WCSPH's sound-speed steps) lists last
# tens of substeps; at DFSPH's and PBF's CFL steps the stirred pool rebuilt them every one or
# two and gained nothing (docs/performance.md, "Lists that last")
LIST_SKIN = {"wcsph": 0.2}


@dataclass(frozen=True, eq=False)
class Settings:
    """The resolved settings of one Simulation (SI units)."""
    dim: int
    box: np.ndarray                 # domain size per axis (m)
    spacing: float                  # particle spacing (m)
    h: float                        # kernel support (m)
    solver: str
    preset: str | None
    cfl: float
    max_substeps: int
    max_dt: float                   # s
    min_dt: float                   # s: shorter frames are carried into the next one
    solver_settings: Any            # the solver's settings component; None for WCSPH
    material: FluidMaterial         # the body's own
    gravity: np.ndarray             # m/s²
    gamma: float                    # the state equation's γ (WCSPH)
    sound_speed: float | None       # m/s, None: automatic
    artificial_viscosity: float     # Monaghan's α
    restitution: float
    friction: float
    density_code: int               # systems.core.kernels.DENSITY_KERNELS value
    viscosity_solver: str
    viscosity: bool
    dtype: type
    xsph: float
    capacity: int
    list_skin: float                # neighbour lists' skin, in units of h (0: rebuilt every substep)
    lattice: str = "cubic"          # the rest lattice blocks and walls are laid on (core/lattice.py)


def resolve(dim, domain, spacing, solver, preset, h, material, gravity, cfl, max_substeps,
            max_dt, state_equation, sound_speed, artificial_viscosity, restitution, friction,
            density_kernel, solver_options, xsph, capacity, viscosity_solver, dtype,
            viscosity, list_skin=None, lattice="cubic") -> Settings:
    """Check ``Simulation``'s arguments (see its docstring) and fill in what was not given:
    a knob given explicitly wins over the preset's, the preset's over the solver's default."""
    if dim not in (2, 3) or isinstance(dim, bool):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    box = checks.vector("domain", domain, dim)
    if np.any(box <= 0):
        raise ValueError(f"domain sizes must be > 0 m, got {box.tolist()}")
    spacing = checks.number("spacing", spacing, positive=True)
    checks.choice("lattice", lattice, LATTICES)
    h = KERNEL_RADIUS[lattice] * spacing if h is None else checks.number("h", h, positive=True)
    if h < spacing:
        raise ValueError(f"h ({h} m) must be at least the spacing ({spacing} m)")
    if np.any(box < 2.0 * spacing):
        raise ValueError(f"domain {box.tolist()} is smaller than two spacings ({spacing} m)")
    chosen: dict[str, Any] = {}
    if preset is None and solver is None:
        preset = DEFAULT_PRESET
    if preset is not None:
        chosen = dict(PRESETS[checks.choice("preset", preset, PRESETS)])
    solver = solver if solver is not None else chosen["solver"]
    checks.choice("solver", solver, SOLVERS)
    if chosen.get("solver", solver) != solver:   # another solver: the preset's knobs don't apply
        chosen = {}
    defaults: dict[str, Any] = dict(SOLVER_DEFAULTS[solver], **{k: v for k, v in chosen.items() if k != "solver"})
    cfl = defaults["cfl"] if cfl is None else cfl
    max_substeps = defaults["max_substeps"] if max_substeps is None else max_substeps
    max_dt = defaults["max_dt"] if max_dt is None else checks.number("max_dt", max_dt, positive=True)
    options = dict(defaults.get("solver_options", {}))
    if solver_options is not None:
        if not isinstance(solver_options, dict):
            raise TypeError(f"solver_options must be a dict, got {type(solver_options).__name__}")
        options.update(solver_options)
    settings = None
    if solver != "wcsph":       # WCSPH's settings are this constructor's own arguments
        settings = solver_settings_class(solver).from_options(**options)
    elif options:
        raise ValueError(f"wcsph takes no solver_options (got {sorted(options)}); its "
                         "settings are sound_speed, state_equation, artificial_viscosity")
    body = resolve_material(material)
    g = np.zeros(dim)
    g[1] = -STANDARD_GRAVITY
    if gravity is not None:
        g = checks.vector("gravity", gravity, dim)
    cfl = checks.number("cfl", cfl, positive=True, maximum=1.0)
    max_substeps = checks.integer("max_substeps", max_substeps, minimum=1)
    checks.choice("state_equation", state_equation, STATE_EQUATIONS)
    if sound_speed is not None:
        sound_speed = checks.number("sound_speed", sound_speed, positive=True)
    alpha = checks.number("artificial_viscosity", artificial_viscosity, non_negative=True)
    restitution = checks.number("restitution", restitution, non_negative=True, maximum=1.0)
    friction = checks.number("friction", friction, non_negative=True)
    capacity = checks.integer("capacity", capacity, minimum=0)
    density_code = DENSITY_KERNELS[checks.choice("density_kernel", density_kernel, DENSITY_KERNELS)]
    checks.choice("viscosity_solver", viscosity_solver, VISCOSITY_SOLVERS)
    float_type = checks.float_type("dtype", dtype)
    if not isinstance(viscosity, bool):
        raise TypeError(f"viscosity must be True or False, got {viscosity!r}")
    if xsph is None:
        xsph = 0.0 if solver == "wcsph" else 0.02
    xsph = checks.number("xsph", xsph, non_negative=True)
    if list_skin is None:
        list_skin = LIST_SKIN.get(solver, 0.0)
    list_skin = checks.number("list_skin", list_skin, non_negative=True, maximum=1.0)
    if lattice in PACKED and PACKED[lattice] != dim:
        raise ValueError(f"lattice {lattice!r} is a {PACKED[lattice]}D lattice: a {dim}D body "
                         f"takes 'cubic' or {'hex' if dim == 2 else 'fcc'!r}")
    return Settings(dim=dim, box=box, spacing=spacing, h=h, solver=solver, preset=preset,
                    cfl=cfl, max_substeps=max_substeps, max_dt=max_dt,
                    min_dt=min(defaults["min_dt"], max_dt), solver_settings=settings,
                    material=body, gravity=g, gamma=STATE_EQUATIONS[state_equation],
                    sound_speed=sound_speed, artificial_viscosity=alpha,
                    restitution=restitution, friction=friction, density_code=density_code,
                    viscosity_solver=viscosity_solver, viscosity=viscosity, dtype=float_type,
                    xsph=xsph, capacity=capacity, list_skin=list_skin, lattice=lattice)
