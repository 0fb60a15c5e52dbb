"""NeighbourGrid finds exactly the pairs the O(n²) all-pairs search finds, and reorders every
per-particle array consistently."""
import numpy as np
import pytest

from conftest import brute_force_pairs, listed_pairs
from engine import Simulation
from systems.core.components import BoundaryNeighbours, BoundaryParticles, FluidNeighbours


def sim_with(positions, dim, domain, spacing=0.05, velocities=None):
    sim = Simulation(dim=dim, domain=domain, spacing=spacing, solver="wcsph")
    sim.add_particles(positions, velocities)
    sim.tick("neighbour_grid")
    return sim


def check_lists(sim):
    pos = sim.positions
    fluid = sim.component(FluidNeighbours)
    assert listed_pairs(fluid, sim.count) == brute_force_pairs(pos, pos, sim.h)
    boundary = sim.component(BoundaryParticles)
    walls = sim.component(BoundaryNeighbours)
    assert listed_pairs(walls, sim.count) == brute_force_pairs(pos, boundary.position, sim.h)


CASES = {
    "random": lambda rng, box, n: rng.uniform(0, 1, (n, len(box))) * box,
    "clustered": lambda rng, box, n: np.clip(
        box * 0.3 + rng.normal(0, 0.03, (n, len(box))), 0, box),
    "one_point": lambda rng, box, n: np.tile(box * 0.5, (n, 1)),
    "on_walls_and_cell_edges": lambda rng, box, n: np.minimum(np.round(
        rng.uniform(0, 1, (n, len(box))) * box / 0.05) * 0.05, box),
}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("case", sorted(CASES))
def test_grid_equals_brute_force(dim, case, rng):
    box = np.array([1.0, 0.6, 0.4][:dim])
    n = 120 if case == "one_point" else 600
    sim = sim_with(CASES[case](rng, box, n), dim, box)
    check_lists(sim)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1.5, 2.0, 2.5])
def test_lists_wider_than_a_cell_equal_brute_force(dim, reach, rng):
    """A radius of several cells (surface tension's lists reach 2h) scans far enough."""
    from systems.core.components import CellGrid
    from systems.neighbour_grid import fill_lists
    box = np.array([1.0, 0.6, 0.4][:dim])
    sim = sim_with(CASES["clustered"](rng, box, 400), dim, box)
    grid, pos, n = sim.component(CellGrid), sim.positions, sim.count
    wide = FluidNeighbours(np.zeros((n, 1), np.int32), np.zeros(n, np.int32))
    fill_lists(np.ascontiguousarray(pos), n, pos, grid.start, grid, (reach * sim.h) ** 2, wide)
    assert listed_pairs(wide, n) == brute_force_pairs(pos, pos, reach * sim.h)


def test_pairs_at_exactly_h_are_decided_as_brute_force(rng):
    """A lattice whose spacing is h/2: many pairs sit at distance h, within an ulp."""
    spacing = 0.05
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=spacing, solver="wcsph")
    sim.add_block((0.0, 0.0), (1.0, 1.0))
    sim.tick("neighbour_grid")
    check_lists(sim)


def test_stride_grows_when_particles_crowd():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, solver="wcsph")
    before = sim.component(FluidNeighbours).index.shape[1]
    sim.add_particles(np.full((before * 3, 2), 0.5))
    sim.tick("neighbour_grid")
    nbrs = sim.component(FluidNeighbours)
    assert nbrs.index.shape[1] >= before * 3
    assert np.all(nbrs.count[:sim.count] == before * 3)


def test_reorder_keeps_rows_together(rng):
    """Every accessor's row k is the same particle after the sort: ids follow positions."""
    box = np.array([1.0, 1.0])
    pos = rng.uniform(0, 1, (500, 2))
    vel = rng.normal(size=(500, 2))
    sim = sim_with(pos, 2, box, velocities=vel)
    ids = sim.ids
    assert sorted(ids.tolist()) == list(range(500))
    np.testing.assert_array_equal(sim.positions, pos[ids])
    np.testing.assert_array_equal(sim.velocities, vel[ids])
    # sorted by cell: the rows' cells never decrease
    cells = np.floor(sim.positions / sim.h).astype(int) + 1
    keys = cells[:, 1] * 1000 + cells[:, 0]
    assert np.all(np.diff(keys) >= 0)


def test_a_box_needing_more_grid_cells_than_int32_holds_is_refused_by_name():
    """The grid's starts and sort order are int32 (systems.core.grid.INDEX): a box of more than
    2³¹ cells gets a clear error, not an overflow in a kernel."""
    with pytest.raises(ValueError, match="grid cells"):
        Simulation(dim=3, domain=(100.0, 100.0, 100.0), spacing=0.005, solver="wcsph")
