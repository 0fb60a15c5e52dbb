"""Error measures computed from a simulation's state — for the accuracy report, for tests,
and for game code that wants to know how compressed its water is.

Compression counts only over-density, mean of max(ρ/ρ0 − 1, 0): the free surface's natural
under-density (its kernels reach into air) is not an error of the solver.
"""
from types import SimpleNamespace

import numpy as np

from systems.core.components import BoundaryNeighbours, BoundaryParticles, FluidNeighbours, Kernel, Phase
from systems.core.grid import INDEX, gather_rows, grid_shape, sort_by_cell
from systems.density import compute_density, compute_density_phases
from systems.neighbour_grid import fill_lists

from .reference import KO_T, KO_Z, dam_break_time_scale
from .simulation import Simulation


def densities_now(sim: Simulation) -> np.ndarray:
    """ρ of every particle at its current position (row order of ``sim.positions``),
    recomputed from scratch — ``sim.densities`` holds the values of the last substep's start
    (with PBF's ``one_search``, those of its last iteration, before its last correction) —
    by the Density system's own kernels: Σⱼ mⱼ W for a body of one material, the number density
    mᵢ Σⱼ W of a body of several (systems/density.py). Leaves the simulation untouched."""
    pos = sim.positions
    n = len(pos)
    if n == 0:
        return np.zeros(0)
    kernel = sim.component(Kernel)
    boundary = sim.component(BoundaryParticles)
    lo, hi = sim.domain
    origin, dims = grid_shape(lo, hi, sim.h)
    cells = int(np.prod(dims))
    start = np.zeros(cells + 1, INDEX)
    order = np.zeros(n, INDEX)
    sort_by_cell(pos, n, origin, 1.0 / sim.h, dims, start, np.zeros(cells, INDEX),
                 np.zeros(n, INDEX), order)
    sorted_pos = np.empty_like(pos)
    gather_rows(pos, order, n, sorted_pos)
    mass = sim.masses[order]
    grid = SimpleNamespace(origin=origin, inv_cell=1.0 / sim.h, dims=dims)
    h2 = sim.h * sim.h
    nbrs = FluidNeighbours(np.zeros((n, 32), np.int32), np.zeros(n, np.int32))
    b_nbrs = BoundaryNeighbours(np.zeros((n, 32), np.int32), np.zeros(n, np.int32))
    fill_lists(sorted_pos, n, sorted_pos, start, grid, h2, nbrs)
    fill_lists(sorted_pos, n, boundary.position, boundary.start, grid, h2, b_nbrs)
    rho = np.zeros(n)
    args = (sorted_pos, mass, n, nbrs.index, nbrs.count, boundary.position, boundary.volume,
            b_nbrs.index, b_nbrs.count, kernel.density_code, kernel.h, kernel.density_constant)
    phase = sim.components_of(Phase)
    if phase is None:
        compute_density(*args, sim.rest_density, rho)
    else:
        compute_density_phases(*args, sim.material_ids[order], phase.rest_density, rho)
    out = np.empty(n)
    out[order] = rho
    return out


def compression_pct(densities: np.ndarray, rest_density) -> tuple[float, float]:
    """(mean, max) of max(ρ/ρ0 − 1, 0) in percent; ``rest_density`` a number or, for a body of
    several materials, each particle's (``sim.rest_densities``)."""
    if len(densities) == 0:
        return 0.0, 0.0
    over = np.maximum(np.asarray(densities) / rest_density - 1.0, 0.0)
    return 100.0 * float(over.mean()), 100.0 * float(over.max())


def volume_change_pct(sim: Simulation) -> float:
    """Σ mᵢ/ρᵢ against the volume the same mass fills at rest, Σ mᵢ/ρ0ᵢ (each particle's own
    material's ρ0), in percent (mass itself is conserved exactly: particles are never created
    or lost by the solvers)."""
    rho = densities_now(sim)
    if len(rho) == 0:
        return 0.0
    m = sim.masses
    return 100.0 * (float(np.sum(m / rho)) / float(np.sum(m / sim.rest_densities)) - 1.0)


def kinetic_energy(sim: Simulation) -> float:
    """½ Σ m v² (J, or J/m in 2D)."""
    v = sim.velocities
    return 0.5 * float(np.sum(sim.masses * np.sum(v * v, axis=1)))


def hydrostatic_error_pct(sim: Simulation, surface_height: float,
                          band: tuple[float, float] = (0.2, 0.8)) -> float:
    """Mean |p − ρ0 g d| / (ρ0 g H) in percent over the particles whose depth d below
    ``surface_height`` (H) lies in the given fraction band (the free-surface and floor layers
    are left out; see the README's limits)."""
    g = float(np.linalg.norm(sim.gravity))
    depth = surface_height - sim.positions[:, 1]
    keep = (depth > band[0] * surface_height) & (depth < band[1] * surface_height)
    if not np.any(keep):
        return float("nan")
    exact = sim.rest_density * g * depth[keep]
    return 100.0 * float(np.mean(np.abs(sim.pressures[keep] - exact))) / (sim.rest_density * g * surface_height)


def surge_front(sim: Simulation, column_width: float) -> float:
    """Z = x_front / L, the front being the largest x of the particles within one kernel
    radius of the floor (the surge Koshizuka & Oka filmed; a splash above it is ignored)."""
    p = sim.positions
    floor = sim.domain[0][1]
    near = p[:, 1] < floor + sim.h
    return float(p[near, 0].max()) / column_width if np.any(near) else float("nan")


def ko_front(T: float) -> float:
    """Koshizuka & Oka's measured Z at T (linear interpolation; NaN outside their data)."""
    if T < KO_T[0] or T > KO_T[-1]:
        return float("nan")
    return float(np.interp(T, KO_T, KO_Z))


def front_error(sim: Simulation, column_width: float, g: float = 9.81) -> tuple[float, float]:
    """(T, Z_sim − Z_KO) at the simulation's current time."""
    T = sim.time * dam_break_time_scale(column_width, g)
    return T, surge_front(sim, column_width) - ko_front(T)


__all__ = ["densities_now", "compression_pct", "volume_change_pct", "kinetic_energy",
           "hydrostatic_error_pct", "surge_front", "ko_front", "front_error"]
