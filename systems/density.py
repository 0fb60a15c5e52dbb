"""Density: ρᵢ = Σⱼ mⱼ W(rᵢⱼ) + ρ0 Σ_b V_b W(rᵢ_b), with the body's density kernel (spiky by
default, poly6 optional: see systems.core.kernels).

The second sum is the walls' contribution (Akinci et al. 2012, "Versatile rigid-fluid coupling
for incompressible SPH", eq. 5): boundary particles of volume V_b count as fluid at the body's
rest density, so a still pool is not under-dense at its floor and walls.

A body of several materials (it has a ``Phase``) uses Solenthaler & Pajarola's number density
(2008, "Density contrast SPH interfaces", SCA) instead:

    δᵢ = Σⱼ W(rᵢⱼ),   ρᵢ = mᵢ δᵢ + ρ0ᵢ Σ_b V_b W(rᵢ_b)

with mᵢ and ρ0ᵢ those of particle i's own material. Next to honey, Σⱼ mⱼ W would count the
heavier honey particles into water's density (water over-dense, honey under-dense over a
kernel's width: a spurious pressure jump at every interface); mᵢ δᵢ sees only how closely
packed the neighbours are, so ρᵢ/ρ0ᵢ is the same for both fluids at rest. With one material
(mⱼ = mᵢ) the two sums are the same, and single-material bodies keep ``compute_density``.
"""
import esper
import numba

from systems.core import components as c
from systems.core.grid import neighbour
from systems.core.kernels import FASTMATH, density_w_between
from systems.core.parallel import parallel_kernel


class Density(esper.Processor):
    """Summation density of every fluid particle (the component it fills is ``c.Density``)."""
    name = "density"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    requires = (c.Fluid, c.Position, c.Mass, c.Density, c.Kernel, c.Material, c.FluidNeighbours,
                c.BoundaryParticles, c.BoundaryNeighbours)

    def process(self, dt):
        for ent, (fluid, pos, mass, rho, kernel, material, nbrs, boundary, bnbrs) in \
                esper.get_components(*self.requires):
            grid = esper.try_component(ent, c.CellGrid)
            if grid is not None and grid.holds_solver_lists(fluid.count):
                continue              # PBF's one_search left its last iteration's densities
            phase = esper.try_component(ent, c.Phase)
            if phase is None:
                compute_density(pos.data, mass.data, fluid.awake, nbrs.index, nbrs.count,
                                boundary.position, boundary.volume, bnbrs.index, bnbrs.count,
                                kernel.density_code, kernel.h, kernel.density_constant,
                                material.rest_density, rho.data)
            else:
                compute_density_phases(pos.data, mass.data, fluid.awake, nbrs.index, nbrs.count,
                                       boundary.position, boundary.volume, bnbrs.index,
                                       bnbrs.count, kernel.density_code, kernel.h,
                                       kernel.density_constant, phase.data, phase.rest_density,
                                       rho.data)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def wall_density(pos, i, b_pos, b_volume, b_index, b_count, code, h, h2):
    """Σ_b V_b W(rᵢ_b) (un-normalised): the walls' share of ρᵢ per unit of rest density."""
    wall = 0.0
    for k in range(b_count[i]):
        b = neighbour(b_index, i, k)
        wall += b_volume[b] * density_w_between(pos, i, b_pos, b, code, h, h2)
    return wall


@parallel_kernel(fastmath=FASTMATH)
def compute_density(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, code, h,
                    c_density, rest_density, rho):
    h2 = h * h
    for i in numba.prange(n):
        fluid = 0.0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            fluid += mass[j] * density_w_between(pos, i, pos, j, code, h, h2)
        wall = wall_density(pos, i, b_pos, b_volume, b_index, b_count, code, h, h2)
        rho[i] = c_density * (fluid + rest_density * wall)


@parallel_kernel(fastmath=FASTMATH)
def compute_density_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, code,
                           h, c_density, phase, rest_density, rho):
    """ρᵢ = mᵢ Σⱼ W + ρ0ᵢ Σ_b V_b W (Solenthaler & Pajarola 2008); ``rest_density`` is the
    per-material table, ``phase`` each particle's index into it."""
    h2 = h * h
    for i in numba.prange(n):
        number = 0.0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            number += density_w_between(pos, i, pos, j, code, h, h2)
        wall = wall_density(pos, i, b_pos, b_volume, b_index, b_count, code, h, h2)
        rho[i] = c_density * (mass[i] * number + rest_density[phase[i]] * wall)
