"""Density: rest density everywhere in a filled box (walls and corners too), and agreement with a
brute-force summation."""
import numpy as np
import pytest

from engine import Simulation
from systems.core.components import BoundaryParticles, Kernel
from systems.core.kernels import constants


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("density_kernel", ["spiky", "poly6"])
def test_filled_box_is_at_rest_density_up_to_the_walls(dim, density_kernel):
    box = (0.5, 0.4, 0.3)[:dim]
    sim = Simulation(dim=dim, domain=box, spacing=0.05, density_kernel=density_kernel, solver="wcsph")
    sim.add_block((0.0,) * dim, box)
    sim.tick("neighbour_grid")
    sim.tick("density")
    np.testing.assert_allclose(sim.densities, 1000.0, rtol=1e-12)


def brute_force_density(sim):
    pos, m = sim.positions, sim.masses
    h = sim.h
    k = constants(h, sim.dim)
    boundary = sim.component(BoundaryParticles)

    def spiky_sum(a, b, weights):
        r = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
        return (np.clip(h - r, 0, None) ** 3 * weights[None, :]).sum(1) * k.spiky

    return spiky_sum(pos, pos, m) + sim.rest_density * spiky_sum(pos, boundary.position, boundary.volume)


@pytest.mark.parametrize("dim", [2, 3])
def test_density_equals_brute_force_summation(dim, rng):
    box = np.array([0.6, 0.5, 0.4][:dim])
    sim = Simulation(dim=dim, domain=box, spacing=0.05, solver="wcsph")
    sim.add_particles(rng.uniform(0, 1, (400, dim)) * box)
    sim.tick("neighbour_grid")
    sim.tick("density")
    assert sim.component(Kernel).density_code == 0
    np.testing.assert_allclose(sim.densities, brute_force_density(sim), rtol=1e-10)
