"""Queries: what the water is like at arbitrary points, how high its surface is, how much
of it is in a region — SPH sums through the neighbour grid, O(points × neighbours).

What they return
----------------
* ``sample(sim, points)``: at each point x, over the fluid particles j within h, with the body's
  density kernel W (``Kernel.density_code``) and V_j = m_j/ρ_j:

  - density ρ(x) = Σ m_j W / Σ V_j W: the Shepard-interpolated particle density (the solver's
    own ρ_j, so still water below the surface reads ρ0 within its compression);
  - velocity Σ V_j v_j W / Σ V_j W and pressure likewise: Shepard-normalised, so a point half
    in water reads the water's values, not half of them;
  - wetness: how much of the kernel around x is water, 0 in air, 1 in the bulk, clamped to
    [0, 1]. Σ_j c_j W6(x − x_j) with W6 the poly6 kernel (∫W6 = 1) and c_j the particle's cell
    of the rest lattice (spacing^dim at rest: (m_j/ρ0_j) × systems.core.query
    .cell_volume_per_rest_volume). Poly6, not the body's density kernel: with the spiky kernel
    at h = 2 spacings such a sum swings from 1.27 on a particle to 0.92 between particles of
    still water; poly6's swings 0.99–1.01. The domain's walls count as a mirror: x's images in
    the walls within h add their sums (the water continued beyond the wall), so a point under
    water at the floor or a side wall reads 1, a dry point at a wall 0, and the surface at a
    wall ½. Outside the domain (in its walls) it is 0. Obstacles are not mirrored: next to one
    under water the wetness reads below 1 within h.

  A point with no fluid particle within h reads 0 everywhere (velocity 0). Before the first
  step (no densities yet) ρ_j is its material's ρ0.
* ``surface_height(sim, x)``: the highest height where the wetness crosses ½ above each x
  (2D) or (x, z) (3D): from h above the highest particle within h of the column down in steps
  of half a spacing to h below its lowest, the crossing then bisected to 1e-4 spacing; NaN
  where the wetness never reaches ½ (no water there; a wet layer thinner than half a spacing
  may be stepped over).
* ``amount_in(sim, region)``: count, volume (m³, m² in 2D), mass and mass-weighted mean
  velocity of the particles whose centres lie in the region (boundaries inclusive,
  systems.core.regions.inside), as the trigger effect (systems/trigger.py) reads them. The
  volume is the space the particles fill at rest, Σ m_i/ρ0_i scaled from the SPH volume 1/ΣW
  to the rest lattice's cell (``systems.core.query.cell_volume_per_rest_volume``): spacing^dim
  a particle, so a block ``add_block`` fills over an area A reads A. Summed serially in
  cell order: the same for any thread count.

Which grid
----------
The simulation's ``CellGrid`` describes rows 0..sorted_rows-1 as sorted at the start of the
last substep; they have drifted since by at most the fastest speed times the longest substep
the stepper could have taken (``_reach``: under a cell at the CFL numbers in use, more after a
sudden kick), so a point scans 1 + that many cells each way (at least 2) and a region its cells
widened as much; with lasting neighbour lists (``ListSkin``) the rows are sorted only when the
lists are built, and may have drifted half the skin more. PBF sorts the grid once more, on its
predicted positions x*, without reordering the rows (``grid.indirect``): its cells then hold
rows ``grid.order[k]``, which have moved since by at most PBF's corrections (iterations ×
CORRECTION_CAP × h); with ``one_search`` it reorders the rows by that sort, and they have
moved as much. Rows added since the sort
(``sorted_rows..count-1``) are checked one by one. Where ``sorted_rows`` is −1 (before the
first step, after rows were removed) the query counting-sorts the current positions into
arrays of its own (systems.core.grid.sort_by_cell), kept in ``_PRIVATE`` for that CellGrid
while a state key (the position array, count, next id, clock and a sample of 32 positions) is
unchanged, so repeated queries between frames sort once. No query writes to an array the
simulation holds.
"""
import math
import weakref
from dataclasses import dataclass

import numpy as np

from systems.core import checks
from systems.core.components import (WCSPH, CellGrid, Density, Domain, Fluid, Gravity, Kernel,
                                     ListSkin, Mass, Material, Phase, Position, Pressure,
                                     StepControl, Velocity)
from systems.core.grid import INDEX, sort_by_cell
from systems.core.query import (amount_in_cells, cell_volume_per_rest_volume, sample_points,
                                surface_columns, wetness_scale)
from systems.core.regions import region as checked_region
from systems.pbf import CORRECTION_CAP, PBF


@dataclass(frozen=True)
class Sample:
    density: np.ndarray      # (M,) kg/m³
    velocity: np.ndarray     # (M, dim) m/s
    pressure: np.ndarray     # (M,) Pa
    wetness: np.ndarray      # (M,) 0 in air, 1 in the bulk


@dataclass(frozen=True)
class Amount:
    count: int
    volume: float            # m³ (m² in 2D), rest volume
    mass: float              # kg
    velocity: np.ndarray     # (dim,) m/s, mass-weighted mean


SURFACE_STEP = 0.5           # coarse step down a column, in spacings
SURFACE_TOLERANCE = 1e-4     # bisection of the crossing, in spacings
_FINGERPRINT_ROWS = 32
_PRIVATE: "weakref.WeakKeyDictionary[CellGrid, tuple]" = weakref.WeakKeyDictionary()


def sample(sim, points) -> Sample:
    """Density, velocity, pressure and wetness at each of the (M, dim) ``points`` (module
    docstring)."""
    q = checks.rows("points", points, sim.dim)
    m = len(q)
    out = Sample(np.zeros(m), np.zeros((m, sim.dim)), np.zeros(m), np.zeros(m))
    if m == 0:
        return out
    k = sim.component(Kernel)
    pos, mass, rho, vel, prs, phase, rest = _fluid(sim)
    start, order, indirect, n_sorted, n, origin, inv_cell, dims, reach = _grid(sim)
    lo, hi, scale = _wet(sim)
    sample_points(q, pos, mass, rho, vel, prs, phase, rest, start, order, indirect, n_sorted, n,
                  origin, inv_cell, dims, reach, k.density_code, k.h, lo, hi, scale,
                  out.density, out.velocity, out.pressure, out.wetness)
    return out


def surface_height(sim, x):
    """Height (m) of the free surface above each x (2D: a number or (M,) array; 3D: (2,) or
    (M, 2) of (x, z)), NaN where there is no water; a number for a single column."""
    columns, single = _columns(x, sim.dim)
    height = np.full(len(columns), np.nan)
    if len(columns):
        pos, mass, _, _, _, phase, rest = _fluid(sim)
        start, order, indirect, n_sorted, n, origin, inv_cell, dims, reach = _grid(sim)
        lo, hi, scale = _wet(sim)
        k = sim.component(Kernel)
        surface_columns(columns, pos, mass, phase, rest, start, order, indirect, n_sorted, n,
                        origin, inv_cell, dims, reach, k.h, lo, hi, scale,
                        SURFACE_STEP * k.spacing, SURFACE_TOLERANCE * k.spacing, height)
    return float(height[0]) if single else height


def amount_in(sim, region) -> Amount:
    """Count, rest volume, mass and mean velocity of the particles whose centres lie in
    ``region`` (a Box, Circle or Sphere of systems.core.regions)."""
    kind, a, b = checked_region("region", region, sim.dim)
    lo_pt, hi_pt = (a, b) if kind == 0 else (a - b[0], a + b[0])
    pos, mass, _, vel, _, phase, rest = _fluid(sim)
    start, order, indirect, n_sorted, n, origin, inv_cell, dims, reach = _grid(sim)
    # the region's cells, widened by the drift and one more for rounding
    margin = reach / inv_cell
    lo = np.zeros(3, np.int64)
    hi = np.zeros(3, np.int64)
    for d in range(sim.dim):
        lo[d] = _cell(lo_pt[d] - margin, origin[d], inv_cell, dims[d])
        hi[d] = _cell(hi_pt[d] + margin, origin[d], inv_cell, dims[d])
    momentum = np.zeros(sim.dim)
    count, total, volume = amount_in_cells(pos, mass, vel, phase, rest, start, order, indirect,
                                           n_sorted, n, lo, hi, dims, kind, a, b, momentum)
    velocity = momentum / total if count else np.zeros(sim.dim)
    kernel = sim.component(Kernel)
    volume *= cell_volume_per_rest_volume(sim.spacing, sim.h, sim.dim, kernel.density_code)
    return Amount(int(count), float(volume), float(total), velocity)


# --- what the kernels read ---------------------------------------------------------------
def _fluid(sim) -> tuple:
    """(positions, masses, densities, velocities, pressures, phase, ρ0 table): the component
    arrays themselves (read only), the phase empty on a body of one material."""
    phase = sim.components_of(Phase)
    if phase is None:
        rest = np.array([sim.component(Material).rest_density], np.float64)
        phases = np.zeros(0, np.int32)
    else:
        rest = np.ascontiguousarray(phase.rest_density, np.float64)
        phases = phase.data
    return (sim.component(Position).data, sim.component(Mass).data,
            sim.component(Density).data, sim.component(Velocity).data,
            sim.component(Pressure).data, phases, rest)


def _wet(sim) -> tuple:
    """(domain lo, domain hi, scale): the walls the wetness mirrors across and the factor that
    turns Σ (m/ρ0)(h² − r²)³ into it (systems.core.query.wetness_scale)."""
    k = sim.component(Kernel)
    domain = sim.component(Domain)
    return (np.ascontiguousarray(domain.lo, np.float64),
            np.ascontiguousarray(domain.hi, np.float64),
            wetness_scale(k.spacing, k.h, k.dim, k.density_code))


def _grid(sim) -> tuple:
    """(start, order, indirect, n_sorted, n, origin, inv_cell, dims, reach) of the grid the
    kernels scan: the simulation's own where it describes the rows, else a private sort."""
    grid = sim.component(CellGrid)
    fluid = sim.component(Fluid)
    n = fluid.count
    common = (grid.origin, float(grid.inv_cell), grid.dims)
    # (per-particle sleep's two layers of cells are not what the kernels scan: a private sort)
    if grid.layers == 1 and 0 <= grid.sorted_rows <= n and grid.start[-1] == grid.sorted_rows:
        _PRIVATE.pop(grid, None)
        pbf = sim.components_of(PBF)
        if pbf is not None and (grid.indirect or grid.solver_sorted):
            # PBF sorted x* last (through grid.order, or reordering the rows: one_search); its
            # corrections moved the rows since
            drift_cells = pbf.iterations * CORRECTION_CAP
            return (grid.start, grid.order, grid.indirect, grid.sorted_rows, n, *common,
                    max(2, 1 + math.ceil(drift_cells - 1e-9)))
        skin = sim.components_of(ListSkin)      # rows unsorted for as long as its lists last
        return (grid.start, np.zeros(0, INDEX), False, grid.sorted_rows, n, *common,
                _reach(sim, 0.5 * skin.skin if skin is not None else 0.0))
    pos = sim.component(Position).data
    key = _state_key(sim, pos, n, fluid.next_id)
    cached = _PRIVATE.get(grid)
    if cached is None or cached[0] != key:
        start = np.zeros_like(grid.start)
        order = np.zeros(n, INDEX)
        sort_by_cell(pos, n, grid.origin, grid.inv_cell, grid.dims, start,
                     np.zeros(len(start) - 1, INDEX), np.zeros(n, INDEX), order)
        cached = (key, start, order)
        _PRIVATE[grid] = cached
    _, start, order = cached
    return (start, order, True, n, n, *common, 1)


def _state_key(sim, pos, n, next_id) -> tuple:
    """What identifies the particle state cheaply: it changes when rows are added, removed,
    moved by stepping or restored (the fingerprint covers a restore to the same clock)."""
    rows = pos[:n:max(n // _FINGERPRINT_ROWS, 1)]
    return (id(pos), n, next_id, sim.time, rows.tobytes())


def _reach(sim, unsorted=0.0) -> int:
    """Cells a point scans each way on the simulation's grid: 1 for the kernel's own reach
    plus the cells a particle may have drifted since the sort. The last substep lasted at most
    max_dt, λ h / (signal speed) and λ √(h / |g|) (engine.schedule.substep_limit), and moved
    particles at most at the fastest speed Integrate reported; lasting neighbour lists let
    rows drift ``unsorted`` (half their skin) before it."""
    control = sim.component(StepControl)
    h = sim.component(Kernel).h
    dt = control.max_dt
    eos = sim.components_of(WCSPH)
    signal = eos.sound_speed if eos is not None else control.signal_speed
    if signal > 0.0:
        dt = min(dt, control.cfl * h / signal)
    gravity = sim.components_of(Gravity)
    g = float(np.linalg.norm(gravity.vector)) if gravity is not None else 0.0
    if g > 0.0:
        dt = min(dt, control.cfl * math.sqrt(h / g))
    drift = control.max_speed * dt + unsorted
    cells = int(np.max(sim.component(CellGrid).dims))
    if not math.isfinite(drift) or drift / h >= cells:
        return cells
    return max(2, 1 + math.ceil(drift / h - 1e-9))


def _cell(x, origin, inv_cell, cells) -> int:
    t = (x - origin) * inv_cell
    return int(min(max(t, 0.0), cells - 1))


def _columns(x, dim):
    """(columns (M, dim − 1) float64, single): x checked as the columns of ``surface_height``."""
    if isinstance(x, bool) or isinstance(x, str):
        raise TypeError(f"x must be numbers, got {type(x).__name__} {x!r}")
    try:
        arr = np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"x must be numbers, got {type(x).__name__}") from None
    if dim == 2:
        single = arr.ndim == 0
        if arr.ndim > 1:
            raise ValueError(f"x must be a number or an (M,) array of x in 2D, got shape {arr.shape}")
    else:
        single = arr.ndim == 1
        if arr.ndim not in (1, 2) or arr.shape[-1] != 2:
            raise ValueError(f"x must be (2,) or (M, 2) of (x, z) in 3D, got shape {arr.shape}")
    columns = np.ascontiguousarray(arr.reshape(-1, dim - 1))
    if not np.all(np.isfinite(columns)):
        bad = int(np.argwhere(~np.isfinite(columns))[0, 0])
        raise ValueError(f"x has a NaN or infinite value (column {bad})")
    return columns, single
