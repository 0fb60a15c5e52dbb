"""Components of a fluid body: plain dataclasses holding struct-of-arrays numpy data.

A body of fluid is one esper entity. Per-particle data lives in ``ParticleArray`` components
whose ``data`` has one row per particle slot (``capacity`` rows, the first ``Fluid.count``
active). Adding particles fills free rows, so esper's query cache is not invalidated and the
numba kernels always see the same array types (no recompiles).

Every ``ParticleArray`` on the entity is reordered by cell each substep by the NeighbourGrid
system, unless its class says ``recomputed = True`` (rebuilt every substep after the grid, so
reordering it would be wasted work). A new per-particle quantity is therefore one new subclass:
nothing else needs to know about it.
"""
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np


# --- the body itself -------------------------------------------------------------------------
@dataclass(eq=False)
class Fluid:
    """Marks an entity as a body of fluid: how many particle rows are active, of how many.
    With per-particle sleep (systems/sleep.py) the last ``asleep`` of the ``count`` live rows
    sleep: the systems compute rows ``0..awake-1`` only, and read the others as neighbours."""
    dim: int
    count: int = 0
    capacity: int = 0
    next_id: int = 0      # next stable particle id to hand out
    asleep: int = 0       # sleeping rows at the end of the live ones (0 unless sorted so)

    @property
    def awake(self) -> int:
        """The rows the systems compute: ``count`` less the sleeping ones at the end."""
        return self.count - self.asleep


@dataclass(eq=False)
class Kernel:
    """Smoothing-kernel support ``h`` (metres), the particle ``spacing`` it was chosen for, the
    density kernel (``density_code`` of systems.core.kernels.DENSITY_KERNELS, normalised by
    ``density_constant``) and the 2D/3D constants of the spiky gradient and viscosity
    Laplacian. ``spiky_grad`` is divided by the rest lattice's gradient normalisation
    ``gradient_normalisation`` (systems.core.lattice), so the pressure force is exact for a linear
    pressure field."""
    h: float
    spacing: float
    density_code: int
    density_constant: float
    spiky_grad: float
    viscosity_laplacian: float
    gradient_normalisation: float = 1.0
    dim: int = 2


@dataclass(eq=False)
class Material:
    """Rest density ρ0 (kg/m³) and name of the body's own fluid: the material of its blocks
    and emitters unless they name another (then the body also has a ``Phase``)."""
    name: str
    rest_density: float


@dataclass(eq=False)
class Viscosity:
    """Dynamic viscosity μ (Pa·s). Present only on bodies that simulate viscosity."""
    dynamic: float


@dataclass(eq=False)
class WCSPH:
    """Weakly compressible SPH state equation (the ``wcsph`` solver).

    ``p = k (ρ − ρ0)`` with ``k = c²`` (linear), or Tait ``p = B((ρ/ρ0)^γ − 1)``, ``B = ρ0 c²/γ``.
    Negative pressures are clamped to 0 (no tensile instability at the free surface).
    ``artificial_viscosity`` is Monaghan's α (1992); it damps the acoustic noise that weak
    compressibility brings, and is 0 to switch it off.
    """
    sound_speed: float
    gamma: float = 1.0                 # 1 = linear state equation, 7 = Tait
    artificial_viscosity: float = 0.0
    auto_sound_speed: bool = True      # c follows the scene's fluid height (10·sqrt(2 g H))
    scratch: np.ndarray = field(default_factory=lambda: np.zeros(0))   # p/ρ² per particle

    @property
    def stiffness(self) -> float:
        """k = c² (m²/s²) of the linear state equation."""
        return self.sound_speed ** 2


@dataclass(eq=False)
class Gravity:
    """Uniform body acceleration (m/s²), applied by Integrate."""
    vector: np.ndarray


@dataclass(eq=False)
class Domain:
    """Axis-aligned box from ``lo`` to ``hi`` (metres) that no particle leaves."""
    lo: np.ndarray
    hi: np.ndarray
    _inner: dict = field(default_factory=dict, repr=False)

    def inner(self, dtype):
        """(lo, hi) rounded inwards to numbers ``dtype`` holds exactly, so a particle put on a
        wall in float32 is not a rounding step outside it."""
        key = np.dtype(dtype)
        if key not in self._inner:
            lo, hi = self.lo.astype(key), self.hi.astype(key)
            lo = np.where(lo < self.lo, np.nextafter(lo, key.type(np.inf)), lo)
            hi = np.where(hi > self.hi, np.nextafter(hi, key.type(-np.inf)), hi)
            self._inner[key] = (lo.astype(np.float64), hi.astype(np.float64))
        return self._inner[key]


@dataclass(eq=False)
class Walls:
    """How particles that reach the domain's walls rebound: ``restitution`` of the normal
    velocity (1 = elastic) and Coulomb ``friction`` on the tangential velocity."""
    restitution: float = 0.0
    friction: float = 0.0


@dataclass(eq=False)
class StepControl:
    """Frame → substep policy (engine.schedule.substep_limit): CFL number λ (dt ≤ λ h / (c +
    |v|max), h the support radius), the acceleration and viscosity limits, ``max_dt`` and the
    cap on substeps per frame. ``max_speed`` and ``max_acceleration`` are kept up to date by
    Integrate."""
    cfl: float = 0.15
    max_substeps: int = 1000
    max_dt: float = float("inf")
    # frames shorter than this are not simulated but carried into the next frame: measured,
    # a 1 µs step made DFSPH and PBF turn a compressed blob's density error into ~100 m/s
    min_dt: float = 0.0
    max_speed: float = 0.0
    max_acceleration: float = 0.0      # largest |a + g| of the last substep (Integrate)
    # the fastest an effect puts particles in (an emitter's jet): counted in the CFL from the
    # start, so the substep in which a jet first appears is already short enough
    source_speed: float = 0.0
    # the speed kicks queued for the next substep add (impulses, blasts): counted in that
    # substep's CFL, reset once they are applied. Measured: a 20 m/s blast in a PBF pool
    # reached 69 m/s within the frame when its substep was sized for the speeds before it
    kick_speed: float = 0.0
    # explicit viscosity's stability limit 0.125 h² ρ0 / μ (inf without explicit viscosity)
    viscous_dt: float = float("inf")
    # speed the scene can reach without a solver's sound speed: √(2 g H) of a fall from the
    # fluid's height (set by Simulation); CFL-limits incompressible solvers even at rest
    signal_speed: float = 0.0
    # the fastest a pressure solve may push particles apart: 10·√(2 g H), the artificial
    # sound speed WCSPH uses (set by Simulation). Without it a compressed blob given a tiny
    # step was "fixed" at once, at ~1e4 m/s (DFSPH, PBF)
    correction_speed: float = float("inf")


# --- per-particle arrays ---------------------------------------------------------------------
@dataclass(eq=False)
class ParticleArray:
    """Base of every per-particle component: ``data`` has one row per particle slot."""
    data: np.ndarray
    recomputed: ClassVar[bool] = False


class Position(ParticleArray):
    """(capacity, dim) metres."""


class Velocity(ParticleArray):
    """(capacity, dim) m/s."""


class Mass(ParticleArray):
    """(capacity,) kg."""


class ParticleId(ParticleArray):
    """(capacity,) int64 stable ids: row order changes every substep, ids do not."""


class Density(ParticleArray):
    """(capacity,) kg/m³, from the Density system."""
    recomputed = True


class Pressure(ParticleArray):
    """(capacity,) Pa, from the pressure solver."""
    recomputed = True


class SleepRows(ParticleArray):
    """(capacity, 3) in the body's float type: each particle's seconds of stillness, 1.0 where
    it sleeps and 1.0 where it is calm (per-particle sleep: systems/sleep.py,
    systems/core/sleeping.py)."""


class Acceleration(ParticleArray):
    """(capacity, dim) m/s²: forces per unit mass, summed by the force systems each substep and
    consumed (and cleared) by Integrate."""
    recomputed = True


@dataclass(eq=False)
class Phase(ParticleArray):
    """(capacity,) int32: each particle's material, an index into ``materials`` (0 is the
    body's own, ``Simulation(material=...)``), with the per-material tables the kernels read:
    ``rest_density`` ρ0 (kg/m³), ``viscosity`` μ (Pa·s) and ``pair_viscosity`` μ_ab, the
    symmetric viscosity of a pair of particles of materials a and b
    (systems.core.materials.pair_viscosity). Only a body that holds more than one material has it;
    a body without it runs the single-material kernels, unchanged."""
    materials: tuple = ()
    rest_density: np.ndarray = field(default_factory=lambda: np.zeros(0))
    viscosity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pair_viscosity: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


# --- neighbour search ------------------------------------------------------------------------
@dataclass(eq=False)
class CellGrid:
    """Uniform grid of cell size h over the domain padded by one cell (walls' boundary
    particles lie in the pad). Cell ``c = (iz·ny + iy)·nx + ix``; particles of cell c are rows
    ``start[c]:start[c+1]`` after sorting."""
    origin: np.ndarray           # (3,) world position of cell (0,0,0)
    inv_cell: float
    dims: np.ndarray             # (3,) int64 cells per axis (nz = 1 in 2D)
    start: np.ndarray            # (cells+1,) int32 (systems.core.grid.INDEX)
    fill: np.ndarray             # (cells,) int32 scratch for the counting sort
    scratch_cell: np.ndarray     # (capacity,) int32 scratch: each row's cell
    order: np.ndarray            # (capacity,) int32: sorted row k came from row order[k]
    spares: dict = field(default_factory=dict)   # (dtype, row shape) -> scratch array
    # rows 0..sorted_rows-1 are the ones ``start`` describes (set by NeighbourGrid; rows added
    # since lie after them); −1 when rows were removed or replaced since, so ``start`` is stale
    sorted_rows: int = -1
    # ``start`` describes rows ``order[k]`` (PBF's sort of x*, rows not reordered), not rows k
    indirect: bool = False
    # the solver sorted the rows on its predicted positions x* and reordered them, and left its
    # lists and densities for the next substep (PBF's ``one_search``): while rows 0..n−1 stay
    # those ``sorted_rows`` counts, the next substep's grid and density reuse them
    solver_sorted: bool = False
    # how far the solver's corrections may have moved the rows since its sort (m)
    solver_drift: float = 0.0
    # 2 with per-particle sleep: ``start`` has 2·cells + 1 entries, awake rows' cells first,
    # then the sleeping rows' (systems/sleep.py), and lists scan both
    layers: int = 1

    def holds_solver_lists(self, n):
        """Whether the lists and densities in place are the solver's from the last substep, for
        these n rows (none added or removed since, no boundary moved: ``solver_sorted``)."""
        return self.solver_sorted and self.sorted_rows == n


@dataclass(eq=False)
class NeighbourList:
    """Fixed-stride neighbour lists: row i's neighbours are ``index[i, :count[i]]`` (within h,
    self included for fluid lists). The stride grows when a particle has more neighbours."""
    index: np.ndarray            # (capacity, stride) int32
    count: np.ndarray            # (capacity,) int32


class FluidNeighbours(NeighbourList):
    """Fluid particles within h of each fluid particle (itself included)."""
    # spare columns a stride is given beyond the fullest list (+ a quarter): fluid lists swell
    # where a stirrer compresses the water (13 → 19 in the pool), and each overflow is a rebuild
    headroom = 4


class BoundaryNeighbours(NeighbourList):
    """Boundary particles within h of each fluid particle."""
    # walls do not move, so the fullest list barely changes (5 in the pool, whatever the
    # stirring); only particles at a wall have any, so every spare column is wasted on the rest
    headroom = 1


@dataclass(eq=False)
class BoundaryParticles:
    """Static wall particles (Akinci et al. 2012), sorted by cell of the same CellGrid.

    They contribute ``ρ0 · volume · W`` to a fluid particle's density and push back with the
    particle's own (mirrored) pressure."""
    position: np.ndarray         # (M, dim)
    volume: np.ndarray           # (M,) m^dim
    start: np.ndarray            # (cells+1,) int32, like CellGrid.start
    # (M,) int64: −1 for the walls, k for obstacle k (systems/obstacle.py moves its own),
    # −2 − k floating body k (systems/rigid_body.py)
    owner: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    # (M, dim) velocities where boundaries move (floating bodies set them), or no rows: all at
    # rest. DFSPH's divergence and density predictions read them.
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def moving(self) -> bool:
        return len(self.velocity) == len(self.position) and len(self.velocity) > 0


@dataclass(eq=False)
class ListSkin:
    """Neighbour lists that last (Verlet lists with a skin, as LAMMPS keeps them): every pair
    within h + ``skin``, found with a sort by cell at the ``reference`` positions and kept while
    no particle and no boundary particle has moved more than skin/2 from there, so that no
    pair can have come within h unseen (systems/neighbour_grid.py). Rows 0..built_rows-1 are
    in the cell order of that build."""
    skin: float                  # m beyond h
    fluid: "NeighbourList"       # pairs within h + skin, rows as ``Position``'s
    walls: "NeighbourList"
    reference: np.ndarray        # (capacity, dim) the positions at the build
    wall_reference: np.ndarray   # (M, dim) the boundary particles' positions at the build
    built_rows: int = -1         # rows the lists hold; −1: none (build at the next substep)
    builds: int = 0              # builds and reuses since the body was made (benchmarks)
    reuses: int = 0

    @classmethod
    def empty(cls, skin, fluid, walls, dim, dtype):
        """No lists yet, strides from the body's own lists (``fluid``, ``walls``), ×2 for the
        wider reach (they grow when they must)."""
        def like(nbrs):
            return type(nbrs)(np.zeros((nbrs.index.shape[0], 2 * nbrs.index.shape[1]), np.int32),
                              np.zeros(nbrs.index.shape[0], np.int32))
        return cls(float(skin), like(fluid), like(walls), np.zeros((fluid.index.shape[0], dim), dtype),
                   np.zeros((0, dim), dtype))


# --- effects ---------------------------------------------------------------------------------
@dataclass(eq=False)
class Stirrer:
    """A hand in the water (the demo's mouse), on an entity of its own that exists only while
    it acts. ``mode`` "push" drags particles within ``radius`` towards the stirrer's
    ``velocity`` at rate ``strength`` (1/s); "attract" pulls them towards ``position`` with
    ``strength``² (1/s²), damped at ``strength``."""
    position: np.ndarray
    velocity: np.ndarray
    radius: float
    strength: float = 30.0
    mode: str = "push"


# --- events ----------------------------------------------------------------------------------
@dataclass(eq=False)
class Outbox:
    """Events queued during a frame, as ``(name, args)``, on an entity of its own in the body's
    world; the first trigger or splash effect creates it, so a body without them has none.
    ``engine.schedule.FluidProcessor`` empties it after the frame and dispatches each with
    ``esper.dispatch_event(name, *args)`` in the world that called it (the game's)."""
    events: list = field(default_factory=list)

    def queue(self, name: str, *args):
        self.events.append((name, args))

    def take(self) -> list:
        """The queued events, oldest first; the outbox is empty afterwards."""
        events, self.events = self.events, []
        return events
