"""The whole tick: a dam break behind Ritter's bound, the frame → substep policy, timings,
determinism across thread counts, no recompiles between scenes, embedding in a game's world."""
import math

import esper
import numba
import numpy as np
import pytest

import engine
import systems.collision
import systems.core.grid
import systems.core.runtime
import systems.density
import systems.integrate
import systems.pressure_force
import systems.viscosity_force
from engine import Simulation, embed, materials, scenes
from engine.reference import dam_break_time_scale, ritter_front_bound
from systems.core.parallel import ParallelKernel
from engine.schedule import substep_names

SYSTEMS = ["neighbour_grid", "density", "viscosity_force", "pressure_force", "integrate",
           "collision"]


def assert_sane(sim):
    p, v = sim.positions, sim.velocities
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(v))
    lo, hi = sim.domain
    assert np.all((p >= lo) & (p <= hi))


@pytest.mark.parametrize("dim,spacing,seconds", [(2, 0.05, 1.0), (3, 0.1, 0.4)])
def test_dam_break_runs_with_its_front_behind_ritters_bound(dim, spacing, seconds):
    """Front = the largest x of any particle (sensitive to one splashed particle, which makes
    the bound a strict test)."""
    sim = scenes.dam_break(spacing=spacing, dim=dim, column_width=0.5, column_height=1.0,
                           tank_width=2.0, tank_height=1.5, tank_depth=0.3, solver="wcsph")
    n = sim.count
    scale = dam_break_time_scale(0.5)
    ids = set(sim.ids.tolist())
    while sim.time < seconds - 1e-9:
        sim.step(1 / 60)
        assert_sane(sim)
        front = sim.positions[:, 0].max() / 0.5
        assert front <= ritter_front_bound(sim.time * scale)
    assert sim.count == n and set(sim.ids.tolist()) == ids
    assert sim.positions[:, 0].max() > 1.5 * 0.5     # it did break


def test_step_integrates_the_whole_frame_in_cfl_substeps():
    sim = scenes.dam_break(spacing=0.05, solver="wcsph")
    info = sim.step(1 / 60)
    assert not info.slow_motion
    assert info.simulated == pytest.approx(1 / 60, rel=1e-12)
    assert sim.time == info.simulated
    c, h = sim.sound_speed, sim.h
    assert info.substeps >= math.ceil((1 / 60) / (0.15 * h / c))
    assert c == pytest.approx(10 * math.sqrt(2 * 9.81 * 2.0), rel=0.02)


def test_a_frame_the_cap_cannot_cover_runs_in_slow_motion():
    sim = scenes.dam_break(spacing=0.05, max_substeps=5, solver="wcsph")
    info = sim.step(1 / 60)
    assert info.slow_motion and info.substeps == 5
    assert 0 < info.simulated < 1 / 60
    assert sim.time == pytest.approx(info.simulated)
    info = sim.step(10.0)                     # a hitch: still 5 bounded substeps
    assert info.slow_motion and info.substeps == 5
    assert_sane(sim)


def test_timings_name_every_system_that_ran_and_only_those():
    sim = scenes.dam_break(spacing=0.1, solver="wcsph")
    sim.step(1 / 60)
    assert list(sim.timings) == SYSTEMS
    from systems.registry import REGISTRY
    from engine.schedule import CONSTRAINTS, FORCES, SOURCES

    def stage(slot):                                   # effects' systems, slotted by stage
        return [n for n, c in REGISTRY.items() if getattr(c, "stage", None) == slot]
    assert "emit" in stage(SOURCES) and "obstacle" in stage(CONSTRAINTS)
    assert substep_names("wcsph") == (stage(SOURCES) + SYSTEMS[:3]
                                      + ["viscosity_implicit", "xsph", "stir"] + stage(FORCES)
                                      + SYSTEMS[3:5] + stage(CONSTRAINTS) + SYSTEMS[5:])
    assert all(ms >= 0 for ms in sim.timings.values())
    dry = Simulation(domain=(1.0, 1.0), spacing=0.05,
                     material=materials.FluidMaterial("inviscid", 1000.0, viscosity=0.0), solver="wcsph")
    dry.add_block((0, 0), (0.5, 0.5))
    dry.step(1 / 60)
    assert "viscosity_force" not in dry.timings and "viscosity_implicit" not in dry.timings


def run_dam_break(threads, solver):
    previous = numba.get_num_threads()
    systems.core.runtime.set_threads(threads)
    try:
        sim = scenes.dam_break(spacing=0.05, solver=solver)
        for _ in range(20):
            sim.step(1 / 60)
        return sim.positions, sim.velocities, sim.densities, sim.ids, sim.time
    finally:
        numba.set_num_threads(previous)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two cores")
@pytest.mark.parametrize("solver", sorted(engine.schedule.SOLVERS))
def test_state_is_bit_identical_with_one_and_two_threads(solver):
    one, two = run_dam_break(1, solver), run_dam_break(2, solver)
    for a, b in zip(one, two):
        assert np.array_equal(a, b)


KERNEL_TYPES = (numba.core.registry.CPUDispatcher, ParallelKernel)


def test_a_second_scene_compiles_nothing():
    first = scenes.dam_break(spacing=0.1, solver="wcsph")
    first.step(1 / 60)
    kernels = [obj for mod in (systems.density, systems.pressure_force, systems.viscosity_force,
                               systems.integrate, systems.collision, systems.core.grid)
               for obj in vars(mod).values() if isinstance(obj, KERNEL_TYPES)]
    before = {k: len(k.signatures) for k in kernels}
    second = scenes.pool_at_rest(spacing=0.04, width=1.3, solver="wcsph")
    second.add_particles([[0.3, 1.0]])           # grows capacity
    for _ in range(2):
        second.step(1 / 30)
    assert {k: len(k.signatures) for k in kernels} == before


class CountingGameProcessor(esper.Processor):
    def __init__(self, log):
        self.log = log

    def process(self, frame_dt):
        self.log.append(("game", frame_dt))


def test_embedding_runs_game_processors_once_per_frame_and_fluid_substeps_inside():
    log = []
    sim = scenes.dam_break(spacing=0.1, solver="wcsph")
    previous = esper.current_world
    esper.switch_world("test-game")
    try:
        esper.add_processor(CountingGameProcessor(log), priority=10)
        fluid = embed(sim, priority=5)
        for _ in range(3):
            esper.process(1 / 60)
        assert log == [("game", 1 / 60)] * 3
        assert sim.time == pytest.approx(3 / 60)
        assert fluid.last_step.substeps > 3
        assert esper.current_world == "test-game"
        sim.step(1 / 60)                           # still steppable directly
        assert esper.current_world == "test-game" and len(log) == 3
        assert sim.count == 10 * 20
    finally:
        esper.switch_world(previous)
        esper.delete_world("test-game")


def test_step_restores_the_callers_world():
    previous = esper.current_world
    esper.switch_world("someone-elses")
    try:
        sim = scenes.dam_break(spacing=0.1, solver="wcsph")
        sim.step(1 / 60)
        assert esper.current_world == "someone-elses"
    finally:
        esper.switch_world(previous)
        esper.delete_world("someone-elses")


def test_stirrer_pushes_water_along_its_motion_and_costs_nothing_when_gone():
    sim = scenes.pool_at_rest(width=1.0, depth=0.5, spacing=0.05, solver="wcsph")
    sim.step(1 / 60)
    assert "stir" not in sim.timings
    sim.stir((0.5, 0.25), velocity=(2.0, 0.0), radius=0.2)
    for _ in range(5):
        sim.step(1 / 60)
    assert "stir" in sim.timings
    near = np.linalg.norm(sim.positions - [0.5, 0.25], axis=1) < 0.2
    assert sim.velocities[near, 0].mean() > 0.3
    sim.stop_stirring()
    sim.step(1 / 60)
    assert "stir" not in sim.timings and sim.stirrer is None


def test_attracting_stirrer_pulls_water_towards_it():
    sim = scenes.pool_at_rest(width=1.0, depth=0.5, spacing=0.05, solver="wcsph")
    sim.stir((0.8, 0.3), radius=0.4, mode="attract")
    before = np.linalg.norm(sim.positions - [0.8, 0.3], axis=1)
    ids = sim.ids
    for _ in range(5):
        sim.step(1 / 60)
    after = np.linalg.norm(sim.positions - [0.8, 0.3], axis=1)
    order = np.argsort(sim.ids)
    moved = after[order] - before[np.argsort(ids)]
    assert moved[before[np.argsort(ids)] < 0.3].mean() < 0
