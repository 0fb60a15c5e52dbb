"""Several materials in one body, the physics: honey and water pushing and dragging on each
other conserve momentum, lie still in layers, sink and overturn as their densities say, the
same on one thread or two, in 3D and in float32 (the solvers' several-materials kernels). The
bookkeeping and the helpers: tests/test_materials.py."""
import math

import numba
import numpy as np
import pytest

import systems.core.runtime
import systems.pbf
from engine import Simulation, scenes
from systems.core.components import Acceleration, StepControl, Viscosity
from systems.core.materials import FluidMaterial
from systems.viscosity_implicit import ImplicitViscosity
from test_materials import SOLVERS, SYRUP, by_id, jittered, two_layers


def mixed_blob(rng, dim=2):
    sim = jittered(rng, dim, 0.05, artificial_viscosity=0.1, viscosity_solver="explicit", solver="wcsph")
    sim.tick("neighbour_grid")
    sim.tick("density")
    return sim


def net_force(sim, systems_, dt=0.0):
    acc = sim.component(Acceleration)
    acc.data[:] = 0.0
    for name in systems_:
        sim.tick(name, dt)
    m = sim.masses[:, None]
    f = m * acc.data[:sim.count]
    return f.sum(0), np.abs(f).sum()


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("systems_", [("pressure_force",), ("viscosity_force",)])
def test_pair_forces_between_materials_conserve_momentum(dim, systems_, rng):
    sim = mixed_blob(rng, dim)
    assert sim.materials[1] == SYRUP and sim.components_of(Viscosity) is not None
    net, scale = net_force(sim, systems_)
    assert scale > 0 and np.all(np.abs(net) < 1e-12 * scale)


def test_implicit_viscosity_between_materials_conserves_momentum(rng):
    sim = mixed_blob(rng)
    sim.add_effect("viscosity", solver="implicit")
    solve = sim.component(ImplicitViscosity)
    solve.tolerance, solve.floor = 1e-12, 0.0
    net, scale = net_force(sim, ("viscosity_implicit",), 1e-3)
    assert solve.converged and scale > 0 and np.all(np.abs(net) < 1e-9 * scale)


@pytest.mark.parametrize("solver", ["dfsph", "pbf"])
def test_pressure_solves_between_materials_conserve_momentum(solver, rng, monkeypatch):
    """One whole step of DFSPH's or PBF's solve (their corrections are velocity changes and
    position shifts rather than forces) on a compressed honey–water blob, gravity off. PBF's
    per-particle cap on a correction (h/10 per iteration, and the correction speed) is lifted:
    capping one particle's shift and not its partners' is by design not conservative
    (measured: 0.5–2 % of the momentum exchanged, one material or two)."""
    monkeypatch.setattr(systems.pbf, "CORRECTION_CAP", 1e9)
    sim = jittered(rng, 2, 0.05, lower="honey", solver=solver, viscosity=False, xsph=0.0)
    sim.component(StepControl).correction_speed = math.inf
    m = by_id(sim, "masses")[:, None]
    before = by_id(sim, "velocities")
    sim.step(1 / 120)
    change = m * (by_id(sim, "velocities") - before)
    assert np.abs(change).sum() > 0
    assert np.all(np.abs(change.sum(0)) < 1e-10 * np.abs(change).sum())


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_still_two_layer_tank_stays_at_rest(solver):
    """Honey under water, both hydrostatic: the interface adds no motion to what the same
    tank of water alone does (the solvers' own settling, tests/test_stability.py), the honey
    lies still and no particle crosses the interface.

    Away from the side walls, that is: next to them honey creeps up at up to ~3 cm/s with
    DFSPH and PBF (3 mm/s WCSPH), half that in a tank of honey alone — the implicit solve's
    no-slip walls brake the gravity kick that the pressure solve only balances after it
    (README, limits)."""
    fastest = {}
    for lower in ("honey", None):
        sim = two_layers(solver, lower)
        start = by_id(sim, "positions")
        honey = by_id(sim, "material_ids") == 1
        top = 0.0
        for frame in range(60):
            sim.step(1 / 60)
            speed = np.linalg.norm(by_id(sim, "velocities"), axis=1)
            if frame >= 30:
                top = max(top, speed.max())
        fastest[lower] = top
        if lower is None:
            continue
        end = by_id(sim, "positions")
        inner = honey & (np.abs(start[:, 0] - 0.4) < 0.4 - 2 * sim.h)
        assert speed[honey].max() < 0.05                          # m/s, after 1 s
        assert np.linalg.norm(end - start, axis=1)[inner].max() < 0.25 * sim.spacing
        assert end[honey, 1].max() < 0.2 + 0.5 * sim.spacing     # honey stays under
        assert end[~honey, 1].min() > 0.2 - 0.5 * sim.spacing    # water stays over
    assert fastest["honey"] <= 1.1 * fastest[None]


@pytest.mark.parametrize("solver", SOLVERS)
def test_honey_laid_on_water_sinks_under_it(solver):
    """A slab of honey on a pool, clear of the side walls (a 1e4 Pa·s layer wall to wall is
    held by its no-slip walls for minutes): within a second it is at the bottom, under the
    water."""
    sim = Simulation(dim=2, domain=(0.8, 0.8), spacing=0.04, solver=solver)
    sim.add_block((0.25, 0.3), (0.55, 0.55), material="honey", hydrostatic=True)
    sim.add_block((0.0, 0.0), (0.8, 0.3), hydrostatic=True)
    ids = sim.material_ids
    y = sim.positions[:, 1]
    assert y[ids == 1].mean() > y[ids == 0].mean() + 0.2
    for _ in range(60):
        sim.step(1 / 60)
    ids = sim.material_ids
    y = sim.positions[:, 1]
    assert y[ids == 1].mean() < y[ids == 0].mean() - 0.03
    assert y[ids == 1].mean() < 0.15          # sunk to the floor (on a film of trapped water)


def test_a_runny_layer_on_top_overturns_wall_to_wall():
    """Rayleigh–Taylor: a 1 Pa·s layer as dense as honey over water, wall to wall, sinks
    through it."""
    sim = Simulation(dim=2, domain=(0.8, 0.8), spacing=0.04, solver="dfsph")
    sim.add_block((0.0, 0.3), (0.8, 0.55), material=FluidMaterial("runny", 1420.0, 1.0),
                  hydrostatic=True)
    sim.add_block((0.0, 0.0), (0.8, 0.3), hydrostatic=True)
    for _ in range(240):
        sim.step(1 / 60)
    ids = sim.material_ids
    y = sim.positions[:, 1]
    assert y[ids == 1].mean() < y[ids == 0].mean()


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two cores")
@pytest.mark.parametrize("solver", SOLVERS)
def test_two_materials_are_bit_identical_with_one_and_two_threads(solver):
    previous = numba.get_num_threads()
    states = []
    try:
        for threads in (1, 2):
            systems.core.runtime.set_threads(threads)
            sim = two_layers(solver, spacing=0.05)
            sim.add_effect("emitter", position=(0.4, 0.5), direction=(0.3, -1.0), speed=1.0,
                           material="honey")
            for _ in range(10):
                sim.step(1 / 60)
            states.append([sim.positions, sim.velocities, sim.densities, sim.material_ids])
    finally:
        numba.set_num_threads(previous)
    for a, b in zip(*states):
        assert np.array_equal(a, b)


def test_honey_under_water_in_3d():
    """Stays under it: three rows of each at 5 cm."""
    sim = Simulation(dim=3, domain=(0.4, 0.4, 0.2), spacing=0.05, solver="dfsph")
    sim.add_block((0.0, 0.15, 0.0), (0.4, 0.3, 0.2), hydrostatic=True)
    sim.add_block((0.0, 0.0, 0.0), (0.4, 0.15, 0.2), material="honey", hydrostatic=True)
    for _ in range(20):
        sim.step(1 / 60)
    assert np.all(np.isfinite(sim.velocities))
    ids = sim.material_ids
    assert sim.positions[ids == 1, 1].max() < 0.15 + 0.5 * sim.spacing
    # small 3D tanks jitter at 5–10 cm/s whatever their material (README, limits)
    assert np.linalg.norm(sim.velocities[ids == 1], axis=1).max() < 0.1


def test_float32_bodies_hold_several_materials():
    sim = two_layers("dfsph", spacing=0.05, dtype="float32")
    for _ in range(30):
        sim.step(1 / 60)
    assert sim.positions.dtype == np.float32 and np.all(np.isfinite(sim.velocities))
    honey = sim.material_ids == 1
    assert sim.positions[honey, 1].max() < 0.2 + 0.5 * sim.spacing


def test_the_honey_and_water_scene_runs_stable_at_game_speed():
    sim = scenes.build("honey_water")
    n = sim.count
    honey = sim.material_ids == 1
    assert 1000 < n < 5000 and 0.1 < honey.mean() < 0.5
    assert sim.solver == "dfsph" and sim.components_of(ImplicitViscosity) is not None
    lo, hi = sim.domain
    for _ in range(60):
        info = sim.step(1 / 60)
        p, v = sim.positions, sim.velocities
        assert np.all(np.isfinite(p)) and np.all(np.isfinite(v))
        assert np.all((p >= lo) & (p <= hi)) and not info.slow_motion
        assert np.linalg.norm(v, axis=1).max() < 2 * math.sqrt(2 * 9.81 * hi[1])
    assert sim.count == n
    ids = sim.material_ids
    assert sim.positions[ids == 1, 1].mean() < 0.3                     # the honey fell in
