"""Per-pair data (systems/core/pairs.py): DFSPH's factor pass and PBF's λ pass keep each pair's
kernel gradient (and PBF's s_corr) for the passes after them at the same positions. They are
the values those passes would compute, so a state does not change: in float64, and in float32
too, where the passes compute in float32."""
import numpy as np
import pytest

from engine import Simulation, scenes
from systems.core.components import (BoundaryNeighbours, BoundaryParticles, FluidNeighbours,
                                     Phase)
from systems.core.materials import FluidMaterial
from systems.core.pairs import PairData
from systems.dfsph_kernels import PAIR_PASSES
from systems.viscosity_implicit import ImplicitViscosity

SOLVERS = ("dfsph", "pbf")
FIELDS = ("positions", "velocities", "densities", "pressures")


def by_id(sim, name):
    return getattr(sim, name)[np.argsort(sim.ids)]


def dam(solver, pair_data, dim=2, dtype="float64", phases=False):
    options = dict(solver=solver, dtype=dtype, solver_options=dict(pair_data=pair_data))
    if dim == 3:
        sim = scenes.dam_break(dim=3, spacing=0.1, column_width=0.5, column_height=0.8,
                               tank_width=1.2, tank_height=1.0, column_depth=0.4,
                               tank_depth=0.4, **options)
    else:
        sim = scenes.dam_break(spacing=0.08, **options)
    if phases:                      # every other particle a heavier, runnier water
        sim.add_material(FluidMaterial("brine", 1200.0, 5e-4))
        sim.component(Phase).data[:sim.count:2] = 1
    return sim


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("case", ["2d", "3d", "two materials"])
def test_float64_pair_data_changes_no_bit_of_the_state(solver, case):
    kw = dict(dim=3) if case == "3d" else dict(phases=case == "two materials")
    kept, computed = dam(solver, True, **kw), dam(solver, False, **kw)
    for _ in range(3):
        kept.step(1 / 60)
        computed.step(1 / 60)
    assert kept.solver_settings.pair_data and not computed.solver_settings.pair_data
    for name in FIELDS:
        assert np.array_equal(by_id(kept, name), by_id(computed, name)), name


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("case", ["2d", "3d", "two materials"])
def test_float32_pair_data_changes_no_bit_either(solver, case):
    """The passes compute in the body's float type: what they keep is what they compute. (When
    they computed in float64, float32 pair data rounded each gradient once.)"""
    kw = dict(dim=3) if case == "3d" else dict(phases=case == "two materials")
    kept = dam(solver, True, dtype="float32", **kw)
    computed = dam(solver, False, dtype="float32", **kw)
    for _ in range(3):
        kept.step(1 / 60)
        computed.step(1 / 60)
    for name in FIELDS:
        assert np.array_equal(by_id(kept, name), by_id(computed, name)), name


@pytest.mark.parametrize("layers", [False, True])
def test_implicit_viscositys_kept_pair_weights_change_no_bit(layers):
    """Weiler et al.'s CG: the first matrix product keeps each pair's weight, the others read
    it (systems/viscosity_implicit.py); honey alone, and honey beside water (μ per pair)."""
    def run(pair_data):
        sim = scenes.build("honey", spacing=0.06)
        if layers:
            sim.add_block((0.7, 0.0), (1.3, 0.3))        # water beside the honey
        visc = sim.component(ImplicitViscosity)
        visc.pair_data = pair_data
        for _ in range(3):
            sim.step(1 / 60)
        assert visc.iterations > 1
        return sim
    kept, computed = run(True), run(False)
    assert ("pairs" in kept.component(ImplicitViscosity).scratch
            and kept.component(ImplicitViscosity).scratch["pairs"].values.shape[0] > 0)
    for name in FIELDS:
        assert np.array_equal(by_id(kept, name), by_id(computed, name)), name


def test_the_factor_pass_keeps_every_pairs_gradient_in_list_order():
    """The packed layout against a numpy brute force: row i's slot start[i] + k holds
    ∇ᵢW_spiky(xᵢ − x_index[i, k]), the lists' own order; walls likewise."""
    sim = dam("dfsph", True)
    sim.step(1 / 60)
    nbrs, bnbrs = sim.component(FluidNeighbours), sim.component(BoundaryNeighbours)
    boundary = sim.component(BoundaryParticles)
    n, h = sim.count, sim.h
    rng = np.random.default_rng(3)
    pos = np.ascontiguousarray(sim.positions + rng.normal(0, 0.1 * sim.spacing, (n, 2)))
    mass = np.full(n, 1.0)
    fluid, walls = PairData(), PairData()
    fluid.fit(nbrs.count, n, 2, np.float64)
    walls.fit(bnbrs.count, n, 2, np.float64)
    c_grad = 30.0 / (np.pi * h ** 5)
    PAIR_PASSES[pos.shape[1], True].factors(pos, mass, n, nbrs.index, nbrs.count, boundary.position, boundary.volume,
                    bnbrs.index, bnbrs.count, h, c_grad, True, (fluid.start, fluid.values),
                    (walls.start, walls.values), 1000.0, np.full(n, 1000.0), np.zeros(n))

    def spiky(d):
        r = np.linalg.norm(d, axis=1, keepdims=True)
        inside = (r > 0) & (r < h)
        return np.where(inside, -c_grad * (h - r) ** 2 / np.where(r > 0, r, 1.0) * d, 0.0)

    for lists, pairs, other in ((nbrs, fluid, pos), (bnbrs, walls, boundary.position)):
        assert np.array_equal(np.diff(pairs.start[:n + 1]), lists.count[:n])
        rows = np.repeat(np.arange(n), lists.count[:n])
        cols = np.concatenate([lists.index[i, :lists.count[i]] for i in range(n)])
        expected = spiky(pos[rows] - other[cols])
        total = pairs.start[n]
        assert np.allclose(pairs.values[:total], expected, rtol=1e-12, atol=1e-9 * c_grad * h)


def test_the_pair_data_grows_with_the_lists_and_is_reused_when_they_fit():
    pairs = PairData()
    count = np.array([3, 1, 4, 1, 5], np.int32)
    pairs.fit(count, 5, 3, np.float32)
    assert list(pairs.start[:6]) == [0, 3, 4, 8, 9, 14]
    assert pairs.values.shape[1] == 3 and pairs.values.dtype == np.float32
    storage = pairs.values
    pairs.fit(count[:4], 4, 3, np.float32)          # fewer pairs: the same storage
    assert pairs.values is storage and pairs.start[4] == 9


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("value, error", [("yes", TypeError), (1, TypeError)])
def test_pair_data_is_a_switch_and_anything_else_is_refused_by_name(solver, value, error):
    with pytest.raises(error, match="pair_data"):
        Simulation(solver=solver, solver_options=dict(pair_data=value))
