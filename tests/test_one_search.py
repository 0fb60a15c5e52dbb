"""PBF's one_search (the fast preset): the solve's search on x* serves the next substep too.

The rows take the order of the sort on x*, and the next substep's density and XSPH read the
solve's lists and its last iteration's densities (systems/pbf.py). These tests hold that the
handed-over lists belong to the rows they index, that the water behaves as with a search of
its own each substep, and that the grid sorts again whenever rows or boundaries change.
"""
import numpy as np
import pytest

from engine import Simulation, measures, scenes
from systems.core.components import (BoundaryNeighbours, BoundaryParticles, CellGrid,
                                     FluidNeighbours, Kernel)
from systems.pbf import CORRECTION_CAP, PBF

FAST = dict(iterations=3, relaxation=0.15, chebyshev=0.8)


def pool(one_search, particles=2000):
    return scenes.build("pool", particles=particles, preset="fast",
                        solver_options=dict(FAST, one_search=one_search))


def pair_distances(a, b):
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def test_handed_over_lists_are_the_pairs_of_the_rows_they_index():
    sim = pool(True, particles=1000)
    h = sim.component(Kernel).h
    # the rows moved since the search by at most the corrections: pairs within h − 2d are
    # listed, and no listed pair is farther than h + 2d
    d = sim.components_of(PBF).iterations * CORRECTION_CAP * h
    for _ in range(20):
        sim.step(1 / 60)
        assert sim.component(CellGrid).holds_solver_lists(sim.count)
        pos = sim.positions
        dist = pair_distances(pos, pos)
        nbrs = sim.component(FluidNeighbours)
        listed = np.zeros_like(dist, bool)
        for i in range(sim.count):
            listed[i, nbrs.index[i, :nbrs.count[i]]] = True
        assert listed[dist < h - 2 * d].all()
        assert dist[listed].max() <= h + 2 * d
        walls = sim.component(BoundaryParticles).position
        bnbrs = sim.component(BoundaryNeighbours)
        wall_dist = pair_distances(pos, walls)
        wall_listed = np.zeros_like(wall_dist, bool)
        for i in range(sim.count):
            wall_listed[i, bnbrs.index[i, :bnbrs.count[i]]] = True
        assert wall_listed[wall_dist < h - 2 * d].all()
        assert wall_dist[wall_listed].max() <= h + d
        # the densities handed over are the rows' own: close to a summation at the rows now
        # (measured: 0.1 % on average, 3 % at most; the rows shifted by 7 read 0.9 %, 28 %)
        off = np.abs(sim.densities - measures.densities_now(sim)) / sim.rest_density
        assert off.mean() < 0.002 and off.max() < 0.05


def test_the_stirred_pool_is_the_same_water_with_one_search():
    """Compression, surface and speed of the stirred pool within a small margin of a search
    every substep (measured at 2,000 particles: 2.6 % either way)."""
    runs = {}
    for one_search in (False, True):
        sim = pool(one_search)
        errors = []
        for k in range(150):
            sim.step(1 / 60)
            if k >= 30 and k % 10 == 0:
                errors.append(measures.compression_pct(measures.densities_now(sim),
                                                       sim.rest_density)[0])
        speed = np.linalg.norm(sim.velocities, axis=1)
        runs[one_search] = (np.mean(errors), sim.positions[:, 1].max(), np.percentile(speed, 99))
    (e0, top0, v0), (e1, top1, v1) = runs[False], runs[True]
    assert abs(e1 - e0) < 0.25
    assert abs(top1 - top0) < sim.spacing
    assert abs(v1 - v0) < 0.2 * v0


def test_the_dam_break_front_is_where_a_search_every_substep_puts_it():
    fronts = []
    for one_search in (False, True):
        sim = scenes.build("dam_break", particles=1500, preset="fast",
                           solver_options=dict(FAST, one_search=one_search))
        for _ in range(30):
            sim.step(1 / 60)
        fronts.append(sim.positions[:, 0].max())
    assert abs(fronts[1] - fronts[0]) < 2 * sim.spacing


def _step_once(sim):
    sim.step(1 / 120)         # one substep: the fast preset's longest
    assert sim.last_step.substeps == 1


@pytest.mark.parametrize("change", ["add particles", "remove particles", "add an obstacle"])
def test_the_grid_sorts_again_when_rows_or_boundaries_change(change):
    sim = pool(True, particles=1000)
    for _ in range(3):
        _step_once(sim)
    grid = sim.component(CellGrid)
    assert grid.holds_solver_lists(sim.count)
    lo, hi = sim.domain
    if change == "add particles":
        sim.add_block((lo[0] + 0.1, hi[1] - 0.3), (lo[0] + 0.4, hi[1] - 0.1))
    elif change == "remove particles":
        sim.remove_particles(lambda p: p[:, 0] < lo[0] + 0.3)
    else:
        sim.add_effect("obstacle", shape="circle", centre=(0.5 * (lo[0] + hi[0]), 0.5),
                       radius=0.2)
    assert not grid.holds_solver_lists(sim.count)
    _step_once(sim)
    # after a substep with its own sort, the solve hands its lists over again
    assert grid.holds_solver_lists(sim.count)


def test_moving_boundaries_keep_the_grids_own_sort():
    sim = pool(True, particles=1000)
    width = float(sim.domain[1][0])
    surface = float(sim.positions[:, 1].max()) + 0.5 * sim.spacing
    sim.add_body("box", size=(0.3, 0.15), density=500.0, position=(0.5 * width, surface))
    for _ in range(5):
        _step_once(sim)
        # the body moved after the solve's search: its lists no longer hold
        assert not sim.component(CellGrid).holds_solver_lists(sim.count)


def test_one_search_is_a_checked_option():
    with pytest.raises(TypeError, match="one_search"):
        Simulation(solver="pbf", solver_options=dict(one_search="yes"))
    assert Simulation(preset="fast").components_of(PBF).one_search
    assert not Simulation(solver="pbf").components_of(PBF).one_search


def test_surface_tension_lists_reach_the_rows_moved_since_the_solvers_sort():
    """Surface tension builds its own lists (2h) from the grid's cells; with one search the
    rows have moved since that sort by the corrections, so the scan reaches that far too
    (neighbour_grid.unsorted_drift): every pair within 2h is found, against brute force."""
    from systems.neighbour_grid import unsorted_drift
    from systems.surface_tension import SurfaceNeighbours, SurfaceTension
    sim = scenes.build("dam_break", particles=1500, preset="fast")
    sim.add_effect("surface_tension", sigma=0.0728)
    support = sim.components_of(SurfaceTension).support
    grid = sim.component(CellGrid)
    left = 0.0
    for _ in range(30):
        sim.step(1 / 60)
        assert grid.holds_solver_lists(sim.count)
        pos = sim.positions
        # how far each row is outside the cell it was sorted into: the scan must allow it
        rows = np.arange(sim.count)
        cell = np.searchsorted(grid.start, rows, side="right") - 1
        corner = grid.origin[:2] + np.stack([cell % grid.dims[0], cell // grid.dims[0]], 1) / grid.inv_cell
        outside = np.maximum(corner - pos, pos - (corner + 1.0 / grid.inv_cell)).max()
        left = max(left, outside)
        assert outside <= unsorted_drift(None, sim.count, grid)
        sim.tick("surface_tension")      # lists of the rows as the next substep sees them
        nbrs = sim.component(SurfaceNeighbours)
        dist = pair_distances(pos, pos)
        for i in range(0, sim.count, 7):
            listed = set(nbrs.index[i, :nbrs.count[i]].tolist())
            assert listed == set(np.flatnonzero(dist[i] < support).tolist())
    assert left > 0.0          # rows did leave their cells: the drift was needed


def test_lasting_lists_keep_their_own_path():
    """With a list skin PBF filters its lasting lists in the rows' order: nothing to hand over."""
    sim = scenes.build("pool", particles=1000, preset="fast", list_skin=0.2)
    for _ in range(5):
        sim.step(1 / 60)
        assert not sim.component(CellGrid).holds_solver_lists(sim.count)
