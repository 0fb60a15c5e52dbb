"""Queries right after particles are added beyond the body's capacity, which regrows its
arrays (systems/core/particles.py, ``reserve``)."""
import numpy as np

from engine import Simulation
from systems.core.components import CellGrid, Fluid


def test_queries_after_adding_particles_that_grow_the_arrays_read_the_old_water_too():
    """PBF's last sort by cell, which the queries read through ``CellGrid.order``, comes
    along when the arrays regrow, so the water below still reads as it did."""
    sim = Simulation(dim=2, domain=(0.6, 0.6), spacing=0.02, solver="pbf")
    sim.add_block((0.0, 0.0), (0.6, 0.2))
    sim.step(1 / 60)
    points = np.random.default_rng(1).uniform((0.0, 0.0), (0.6, 0.3), (100, 2))
    before = sim.sample(points)
    fluid, grid = sim.component(Fluid), sim.component(CellGrid)
    assert grid.indirect and fluid.capacity < fluid.count + 50
    n = sim.add_block((0.2, 0.4), (0.4, 0.55))       # more rows than the capacity: regrown
    assert n >= 50
    after = sim.sample(points)
    near_new = np.any(np.linalg.norm(points[:, None] - sim.positions[None, -n:], axis=2)
                      < sim.h, axis=1)
    assert np.all(np.isfinite(after.density))
    np.testing.assert_array_equal(after.density[~near_new], before.density[~near_new])
    sorted_rows, grid.sorted_rows = grid.sorted_rows, -1      # the same through a private sort
    try:
        private = sim.sample(points)
    finally:
        grid.sorted_rows = sorted_rows
    np.testing.assert_allclose(after.density, private.density, rtol=1e-12, atol=1e-9)
