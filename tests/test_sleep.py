"""Sleeping water (systems/sleep.py): a still pool stops computing, keeps its state bit for
bit while it sleeps, wakes in the frame something can move it, and goes on from where it
stopped."""
import numpy as np
import pytest

from engine import Simulation, scenes
from systems.core.regions import Box
from systems.sleep import Sleep

SETTINGS = dict(speed=0.03, after=0.25)     # a small pool gets this still in a few seconds


def state(sim):
    return {k: getattr(sim, k).copy() for k in ("positions", "velocities", "densities",
                                                "pressures", "ids")}


def same(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module")
def sleeping():
    """A fast-preset pool of 1,500 particles, left alone until it sleeps: its snapshot."""
    sim = scenes.build("pool", particles=1500, stir=False)
    sim.add_effect("sleep", **SETTINGS)
    for _ in range(600):
        if sim.step(1 / 60).asleep:
            return sim.snapshot()
    pytest.fail("the pool did not fall asleep within 10 s")


def asleep_pool(snap):
    sim = scenes.build("pool", particles=1500, stir=False)
    sim.add_effect("sleep", **SETTINGS)
    sim.restore(snap)
    return sim


def test_a_still_pool_falls_asleep_and_its_state_does_not_change_while_it_sleeps(sleeping):
    sim = asleep_pool(sleeping)
    before, t0 = state(sim), sim.time
    for _ in range(30):
        info = sim.step(1 / 60)
        assert info.asleep and info.substeps == 0 and info.simulated == pytest.approx(1 / 60)
    assert same(before, state(sim))
    assert sim.time == pytest.approx(t0 + 0.5)
    assert sim.timings == {}                  # no system ran
    v = np.linalg.norm(before["velocities"], axis=1)
    assert np.percentile(v, 99) < SETTINGS["speed"]


WAKERS = {
    "particles added": lambda sim: sim.add_particles([[1.2, 2.0]]),
    "particles removed": lambda sim: sim.remove_particles(lambda x: x[:, 0] < 0.1),
    "an impulse": lambda sim: sim.apply_impulse(Box((0.0, 0.0), (0.5, 2.0)), (0.5, 0.0)),
    "a blast": lambda sim: sim.blast((1.0, 1.0), 0.5, 1.0),
    "gravity set": lambda sim: sim.set_gravity((1.0, -9.81)),
    "gravity turning": lambda sim: sim.add_effect("gravity", turn=0.3),
    "a stirrer in reach": lambda sim: sim.stir((1.0, 1.0), radius=0.3),
    "an emitter on": lambda sim: sim.add_effect("emitter", position=(1.0, 2.5),
                                                direction=(0.0, -1.0), speed=1.0),
    "an obstacle added": lambda sim: sim.add_effect("obstacle", shape="circle",
                                                    centre=(2.0, 2.6), radius=0.2),
    "a moving obstacle": lambda sim: sim.add_effect("obstacle", shape="circle",
                                                    centre=(2.0, 2.6), radius=0.2,
                                                    amplitude=(0.1, 0.0)),
    "a body dropped in": lambda sim: sim.add_body("circle", radius=0.15, density=500.0,
                                                  position=(1.2, 2.2)),
}


@pytest.mark.parametrize("what", sorted(WAKERS))
def test_it_wakes_in_the_frame_something_can_move_it(sleeping, what):
    sim = asleep_pool(sleeping)
    assert sim.step(1 / 60).asleep
    WAKERS[what](sim)
    info = sim.step(1 / 60)
    assert not info.asleep and info.substeps >= 1
    assert not sim.component(Sleep).asleep


RESTING = {
    "a stirrer out of reach": lambda sim: sim.stir((1.0, 2.8), radius=0.1),
    "an emitter that is off": lambda sim: sim.add_effect("emitter", position=(1.0, 2.5),
                                                         on=False),
    "a dry drain": lambda sim: sim.add_effect("drain", lo=(0.0, 2.5), hi=(0.3, 2.9)),
    "queries": lambda sim: (sim.sample([[1.0, 0.5]]), sim.surface_height([1.0]),
                            sim.amount_in(Box((0.0, 0.0), (1.0, 1.0)))),
}


@pytest.mark.parametrize("what", sorted(RESTING))
def test_what_cannot_move_the_water_lets_it_sleep(sleeping, what):
    sim = asleep_pool(sleeping)
    before = state(sim)
    RESTING[what](sim)
    for _ in range(3):
        assert sim.step(1 / 60).asleep
    assert same(before, state(sim))


def test_woken_water_goes_on_from_where_it_stopped(sleeping):
    """Woken after a second asleep, the pool's first frame is the frame it would have taken
    when it fell asleep: the same bits, whatever woke it from far away."""
    a, b = asleep_pool(sleeping), asleep_pool(sleeping)
    for _ in range(60):
        b.step(1 / 60)                         # b sleeps through a second
    for sim in (a, b):
        sim.component(Sleep).wake()            # as if touched, with nothing added
        sim.step(1 / 60)
    assert same(state(a), state(b))


def test_a_sleeping_pool_keeps_its_surface_when_touched(sleeping):
    """No jump: a kick at one end leaves the surface at the other end where it slept."""
    sim = asleep_pool(sleeping)
    x = np.array([2.2, 2.3])
    height = sim.surface_height(x)
    sim.apply_impulse(Box((0.0, 0.0), (0.3, 2.0)), (0.3, 0.0))
    sim.step(1 / 60)
    assert np.all(np.abs(sim.surface_height(x) - height) < 0.1 * sim.spacing)


def test_calm_water_settles_and_fast_water_is_left_alone():
    """The drag acts only while every particle is slower than ``calm``."""
    def blob(effect):
        sim = Simulation(2, domain=(1.0, 1.0), spacing=0.04, solver="pbf")
        sim.add_block((0.3, 0.3), (0.7, 0.7), velocity=(0.0, -1.0))
        if effect:
            sim.add_effect("sleep")
        return sim
    fast, plain = blob(True), blob(False)
    for _ in range(10):                         # falling at ≥ 1 m/s: not calm
        fast.step(1 / 60)
        plain.step(1 / 60)
    assert np.array_equal(fast.positions, plain.positions)
    still = blob(True)
    still.component(Sleep).calm = 5.0           # calm at 1 m/s: the drag slows it
    for _ in range(10):
        still.step(1 / 60)
    assert np.mean(still.velocities[:, 1]) > np.mean(plain.velocities[:, 1])


def test_without_settling_a_sloshing_pool_stays_awake():
    sim = scenes.build("pool", particles=1500, stir=False)
    sim.add_effect("sleep", settle=None, **SETTINGS)
    sim.apply_impulse(Box((0.0, 0.0), (0.5, 2.0)), (0.5, 0.0))
    assert not any(sim.step(1 / 60).asleep for _ in range(60))


def test_removing_sleep_wakes_the_water(sleeping):
    sim = asleep_pool(sleeping)
    assert sim.step(1 / 60).asleep
    sim.remove_effect("sleep")
    info = sim.step(1 / 60)
    assert not info.asleep and info.substeps >= 1 and "sleep" not in sim.effects


def test_a_saved_sleeping_pool_loads_asleep(sleeping, tmp_path):
    sim = asleep_pool(sleeping)
    sim.save(tmp_path / "pool.flot")
    loaded = Simulation.load(tmp_path / "pool.flot")
    before = state(loaded)
    assert loaded.step(1 / 60).asleep and same(before, state(loaded))


@pytest.mark.parametrize("params, problem", [
    (dict(speed=0.0), "speed"), (dict(speed=-1.0), "speed"), (dict(after=-1.0), "after"),
    (dict(settle=0.0), "settle"), (dict(calm=float("nan")), "calm"), (dict(sped=1.0), "sped"),
])
def test_bad_sleep_settings_are_refused(params, problem):
    sim = Simulation(2, domain=(1.0, 1.0), spacing=0.05, solver="pbf")
    with pytest.raises((TypeError, ValueError), match=problem):
        sim.add_effect("sleep", **params)


def test_sleep_is_added_once():
    sim = Simulation(2, domain=(1.0, 1.0), spacing=0.05, solver="pbf")
    sim.add_effect("sleep")
    with pytest.raises(ValueError, match="already"):
        sim.add_effect("sleep")


@pytest.mark.parametrize("amplitude, sleeps", [(None, True), ((0.1, 0.0), False)])
def test_a_moving_obstacle_keeps_the_water_awake_and_a_still_one_does_not(amplitude, sleeps):
    sim = scenes.build("pool", particles=1500, stir=False)
    sim.add_effect("obstacle", shape="circle", centre=(2.0, 2.6), radius=0.2,
                   amplitude=amplitude)          # above the water: it touches nothing
    sim.add_effect("sleep", **SETTINGS)
    assert any(sim.step(1 / 60).asleep for _ in range(600)) == sleeps
