"""Triggers: regions that record the fluid in them once a frame and dispatch ``fluid_entered``
/ ``fluid_left`` in the caller's world when the volume crosses the threshold, with hysteresis;
a scene without them pays nothing and is unchanged."""
import math

import esper
import numpy as np
import pytest

from engine import Simulation, embed, scenes
from systems.core.components import Outbox, Velocity
from systems.core.materials import FluidMaterial
from systems.core.regions import Ball, Box, Circle
from systems.splash import Splashes
from systems.trigger import ENTERED, LEFT, Reading, Trigger, Triggers

FRAME = 1 / 60



class Log:
    """Handlers for both events that record what they receive, and where."""

    def __init__(self, sim=None):
        self.sim = sim
        self.events = []          # (name, trigger, reading, frame, world, brute-force reading)
        self.frame = 0
        esper.set_handler(ENTERED, self.entered)     # bound methods of an object we keep
        esper.set_handler(LEFT, self.left)

    def entered(self, trigger, reading):
        self.record(ENTERED, trigger, reading)

    def left(self, trigger, reading):
        self.record(LEFT, trigger, reading)

    def record(self, name, trigger, reading):
        brute = brute_force(self.sim, trigger.region) if self.sim is not None else None
        self.events.append((name, trigger, reading, self.frame, esper.current_world, brute))

    def of(self, trigger):
        return [(e[0], e[3]) for e in self.events if e[1] is trigger]


def brute_force(sim, region):
    """(count, volume, mass, momentum) of the particles whose centres lie in ``region``, from
    the simulation's public arrays, in numpy."""
    x = sim.positions.astype(np.float64)
    if isinstance(region, Box):
        inside = np.all((x >= region.lo) & (x <= region.hi), axis=1)
    else:
        inside = ((x - region.centre) ** 2).sum(axis=1) <= region.radius ** 2
    m = sim.masses.astype(np.float64)[inside]
    v = sim.velocities.astype(np.float64)[inside]
    # each particle fills one cell of the rest lattice, spacing^dim, whatever its material
    return (int(inside.sum()), float(inside.sum() * sim.spacing ** sim.dim), float(m.sum()),
            (m[:, None] * v).sum(axis=0))


def assert_reads(reading, brute):
    count, volume, mass, momentum = brute
    assert reading.count == count
    assert reading.volume == pytest.approx(volume, rel=1e-6, abs=1e-15)   # float32 masses: their rounding
    assert reading.mass == pytest.approx(mass, rel=1e-12, abs=1e-15)
    mean = momentum / mass if mass > 0 else np.zeros_like(momentum)
    np.testing.assert_allclose(reading.velocity, mean, rtol=1e-9, atol=1e-12)


def small_dam_break(**options):
    return scenes.dam_break(spacing=0.05, column_width=0.5, column_height=1.0, tank_width=2.0,
                            tank_height=1.5, **options)


def run(sim, log, frames):
    for _ in range(frames):
        log.frame += 1
        sim.step(FRAME)


def test_the_dam_break_fills_the_far_trigger_once_and_drains_the_column_once(game_world):
    sim = small_dam_break(preset="fast")
    far = sim.add_trigger(Box((1.5, 0.0), (2.0, 0.3)), threshold=0.05, name="far")
    column = sim.add_trigger(Box((0.0, 0.0), (0.5, 1.0)), threshold=0.3, name="column")
    assert not far.inside and far.count == 0
    assert column.inside and column.count == sim.count      # attached in the full column
    log = Log(sim)
    for _ in range(70):
        run(sim, log, 1)
        for trigger in (far, column):                       # recorded every frame, exactly
            assert_reads(trigger.reading, brute_force(sim, trigger.region))
    assert [name for name, _ in log.of(far)] == [ENTERED]
    assert [name for name, _ in log.of(column)] == [LEFT]
    assert far.inside and not column.inside and far.entered == 1 and column.left == 1
    for name, trigger, reading, _, where, brute in log.events:
        assert where == game_world
        assert_reads(reading, brute)                         # the amounts of the crossing
        assert (reading.volume >= trigger.threshold) == (name == ENTERED)
    assert far.volume == pytest.approx(brute_force(sim, far.region)[1])


def test_hysteresis_fires_once_for_small_oscillations_about_the_threshold():
    def events(hysteresis, volumes):
        trigger = Trigger(Box((0, 0), (1, 1)), 1.0, hysteresis, None, 2,
                          Reading(0, 0.0, 0.0, np.zeros(2)))
        return [trigger.update(Reading(1, v, v, np.zeros(2))) for v in volumes]

    slosh = [0.5, 1.01, 0.97, 1.02, 0.96, 1.0, 0.93, 1.03, 0.95]     # ±5 % about 1.0
    fired = events(0.1, slosh)
    assert [e for e in fired if e] == [ENTERED]
    assert fired[1] == ENTERED
    unguarded = events(0.0, slosh)
    assert len([e for e in unguarded if e]) == 8               # every crossing, without it
    drained = events(0.1, slosh + [0.91, 0.89, 0.95, 1.05])
    assert [e for e in drained if e] == [ENTERED, LEFT, ENTERED]
    assert drained[-4:] == [None, LEFT, None, ENTERED]         # left only below 1.0 − 0.1


def test_a_sloshing_edge_does_not_flicker_with_hysteresis_and_does_without(game_world):
    sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.025, preset="fast")
    sim.component(Velocity).data[:sim.count, 0] = 0.3          # a slosh of ±15 particles
    volume = sim.spacing ** 2                                  # one particle's
    right = Box((0.6, 0.0), (0.8, 1.0))
    levels = [(k - 0.5) * volume for k in range(80, 121)]     # thresholds across the swing
    bare = [sim.add_trigger(right, t, hysteresis=0.0) for t in levels]
    guarded = [sim.add_trigger(right, t, hysteresis=3 * volume) for t in levels]
    log = Log()
    run(sim, log, 110)

    def gaps(trigger):
        frames = [frame for _, frame in log.of(trigger)]
        return np.diff(frames)

    assert any(len(gaps(t)) and gaps(t).min() <= 2 for t in bare)      # the edge flickers
    assert sum(len(log.of(t)) for t in guarded) >= 20                   # the swings fire
    for trigger in guarded:
        assert len(gaps(trigger)) == 0 or gaps(trigger).min() >= 5     # no flicker
        names = [name for name, _ in log.of(trigger)]
        assert all(a != b for a, b in zip(names, names[1:]))           # they alternate


def test_a_trigger_takes_the_waters_state_when_attached(game_world):
    sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.04, preset="fast")
    full = sim.add_trigger(Box((0.2, 0.0), (0.6, 0.2)), threshold=0.01)
    dry = sim.add_trigger(Box((0.6, 0.35), (0.8, 0.45)), threshold=0.001)
    tank = Box((0.0, 0.0), (0.8, 0.45))
    pool = brute_force(sim, tank)[1]
    early = sim.add_trigger(tank, threshold=pool + 1.5 * sim.particle_mass / sim.rest_density)
    assert full.inside and not dry.inside and not early.inside
    sim.add_particles(np.array([[0.40, 0.38], [0.44, 0.38], [0.40, 0.42]]))   # 3 more
    log = Log()
    run(sim, log, 10)
    assert log.of(full) == [] and log.of(dry) == []            # a full basin fires nothing
    assert log.of(early) == [(ENTERED, 1)]                     # water that came after does


def test_events_reach_the_world_that_called_step_and_no_other(game_world):
    sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.04, preset="fast")
    trigger = sim.add_trigger(Box((0.2, 0.0), (0.6, 0.2)), threshold=100.0)
    elsewhere = []

    def stray(trigger, reading):
        elsewhere.append(trigger)

    with sim._body.in_world():                       # a handler in the body's own world
        esper.set_handler(ENTERED, stray)
    log = Log()
    trigger.threshold = 0.01                         # the next frame crosses it
    run(sim, log, 2)
    assert log.of(trigger) == [(ENTERED, 1)] and log.events[0][4] == game_world
    assert elsewhere == []
    assert esper.current_world == game_world
    with sim._body.in_world():
        esper.remove_handler(ENTERED, stray)


def test_embedded_simulations_dispatch_their_own_triggers_in_the_game_world(game_world):
    def basin():
        sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.04, preset="fast")
        trigger = sim.add_trigger(Box((0.2, 0.0), (0.6, 0.2)), threshold=100.0)
        trigger.threshold = 0.01
        return sim, trigger

    (first, a), (second, b) = basin(), basin()
    embed(first)
    embed(second, priority=1)
    log = Log()
    for _ in range(3):
        log.frame += 1
        esper.process(FRAME)
    assert log.of(a) == [(ENTERED, 1)] and log.of(b) == [(ENTERED, 1)]
    assert all(e[4] == game_world for e in log.events)
    assert a.count == brute_force(first, a.region)[0]
    assert b.count == brute_force(second, b.region)[0]


def test_a_scene_without_triggers_pays_nothing_and_one_with_them_is_unchanged(game_world,
                                                                                 monkeypatch):
    plain, watched = small_dam_break(preset="fast"), small_dam_break(preset="fast")
    watched.add_trigger(Ball((1.0, 0.2), 0.3), threshold=0.01)
    watched.add_effect("splash", speed=1.0)
    for _ in range(15):
        watched.step(FRAME)
    assert "trigger" in watched.timings and "splash" in watched.timings

    def refuse(self, dt):
        raise AssertionError(f"{self.name} ran in a scene without it")

    monkeypatch.setattr(Triggers, "process", refuse)
    monkeypatch.setattr(Splashes, "process", refuse)
    for _ in range(15):
        plain.step(FRAME)
        assert "trigger" not in plain.timings and "splash" not in plain.timings
    with plain._body.in_world():
        assert esper.get_component(Outbox) == []
    assert plain.positions.tobytes() == watched.positions.tobytes()
    assert plain.velocities.tobytes() == watched.velocities.tobytes()


def test_a_frame_that_simulates_nothing_records_nothing(game_world):
    sim = Simulation(dim=2, domain=(0.8, 0.6), spacing=0.04, preset="balanced")
    sim.add_block((0.0, 0.0), (0.8, 0.2))
    trigger = sim.add_trigger(Box((0.0, 0.0), (0.8, 0.6)), threshold=100.0)
    trigger.threshold = 0.01
    log = Log()
    sim.step(0.0)
    sim.step(0.0004)                      # shorter than DFSPH's min_dt: carried, not simulated
    assert log.events == [] and "trigger" not in sim.timings
    sim.step(FRAME)
    assert len(log.events) == 1 and "trigger" in sim.timings


def test_removing_a_trigger_stops_its_events(game_world):
    sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.04, preset="fast")
    kept = sim.add_trigger(Box((0.2, 0.0), (0.6, 0.2)), threshold=100.0)
    gone = sim.add_trigger(Box((0.2, 0.0), (0.6, 0.2)), threshold=100.0)
    other = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.04, preset="fast")
    theirs = other.add_trigger(Box((0.2, 0.0), (0.6, 0.2)), threshold=1.0)
    sim.remove_trigger(gone)
    kept.threshold = gone.threshold = 0.01
    before = gone.reading
    log = Log()
    run(sim, log, 2)
    assert log.of(kept) == [(ENTERED, 1)] and log.of(gone) == []
    assert gone.reading is before and not gone.inside      # no longer recorded
    with pytest.raises(ValueError, match="not a trigger of this simulation"):
        sim.remove_trigger(gone)
    with pytest.raises(ValueError, match="not a trigger of this simulation"):
        sim.remove_trigger(theirs)
    with pytest.raises(TypeError, match="Trigger"):
        sim.remove_trigger("kept")


def test_moving_a_trigger_moves_what_it_reads(game_world):
    sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.04, preset="fast")
    trigger = sim.add_trigger(Box((0.0, 0.5), (0.8, 0.6)), threshold=0.01)
    sim.step(FRAME)
    assert trigger.count == 0
    trigger.region = Box((0.0, 0.0), (0.4, 0.1))
    log = Log()
    run(sim, log, 1)
    assert log.of(trigger) == [(ENTERED, 1)]
    assert trigger.count == brute_force(sim, trigger.region)[0] > 0
    with pytest.raises(TypeError, match="Box, Circle or Sphere"):
        trigger.region = (0.0, 0.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_float32_and_several_materials_read_each_particles_own_rest_density(game_world, dim):
    oil = FluidMaterial("oil", rest_density=800.0, viscosity=0.0)
    size = (0.6, 0.5, 0.3)[:dim]
    sim = Simulation(dim=dim, domain=size, spacing=0.05, preset="fast", dtype="float32")
    sim.add_block((0.0,) * dim, (0.3, 0.2, 0.3)[:dim])
    sim.add_block((0.3,) + (0.0,) * (dim - 1), (0.6, 0.2, 0.3)[:dim], material=oil)
    box = Box((0.2,) + (0.0,) * (dim - 1), (0.45, 0.15, 0.2)[:dim])
    ball = Ball((0.3, 0.1, 0.15)[:dim], 0.12)
    triggers = [sim.add_trigger(box, 1e-4), sim.add_trigger(ball, 1e-4)]
    for _ in range(5):
        sim.step(FRAME)
        for trigger in triggers:
            assert_reads(trigger.reading, brute_force(sim, trigger.region))
    assert sim.positions.dtype == np.float32 and len(set(sim.material_ids[:])) == 2


@pytest.mark.parametrize("params, error, match", [
    (dict(region=Box((0, 0), (1, 1)), threshold=0.0), ValueError, "threshold must be > 0"),
    (dict(region=Box((0, 0), (1, 1)), threshold=-1.0), ValueError, "threshold must be > 0"),
    (dict(region=Box((0, 0), (1, 1)), threshold=math.nan), ValueError, "threshold"),
    (dict(region=Box((0, 0), (1, 1)), threshold="1"), TypeError, "threshold"),
    (dict(region=Box((0, 0), (1, 1)), threshold=1.0, hysteresis=-0.1), ValueError,
     "hysteresis must be ≥ 0"),
    (dict(region=Box((0, 0), (1, 1)), threshold=1.0, hysteresis=1.0), ValueError,
     "hysteresis must be below the threshold"),
    (dict(region=((0, 0), (1, 1)), threshold=1.0), TypeError, "Box, Circle or Sphere"),
    (dict(region=Box((0, 0, 0), (1, 1, 1)), threshold=1.0), ValueError, "components"),
    (dict(region=Box((1, 1), (0, 0)), threshold=1.0), ValueError, "must not be below"),
    (dict(region=Circle((0, 0), 0.0), threshold=1.0), ValueError, "radius must be > 0"),
    (dict(region=Box((0, 0), (1, 1)), threshold=1.0, name=3), TypeError, "name"),
])
def test_bad_triggers_are_refused_and_add_nothing(game_world, params, error, match):
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, preset="fast")
    with pytest.raises(error, match=match):
        sim.add_trigger(**params)
    with sim._body.in_world():
        assert esper.get_component(Trigger) == []


def test_the_trigger_is_an_effect_too(game_world):
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, preset="fast")
    sim.add_block((0.0, 0.0), (1.0, 0.3))
    trigger = sim.add_effect("trigger", region=Box((0, 0), (1, 0.5)), threshold=0.1)
    assert isinstance(trigger, Trigger) and trigger.inside and trigger.name is None
    assert trigger.hysteresis == pytest.approx(0.01)           # a tenth of the threshold
    assert "trigger" in sim.effects
    table = sim.add_trigger({"centre": (0.5, 0.1), "radius": 0.1}, 0.001)   # a scene table
    assert isinstance(table.region, Ball) and table.inside
    named = sim.add_trigger(Box((0, 0), (1, 0.5)), 0.1, name="basin")
    assert named.name == "basin" and "basin" in repr(named)
