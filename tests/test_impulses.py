"""Impulses and blasts (systems/impulse.py, systems/blast.py): queued, applied at the start of
the next substep to exactly the particles they reach, all of them in order, then gone — a frame
without any pays nothing and is unchanged; embedded simulations and float32 bodies too."""
import esper
import numpy as np
import pytest

import systems.blast
import systems.impulse
from engine import Simulation, embed
from engine.schedule import substep_limit
from systems.blast import BlastQueue
from systems.core.components import Fluid, Kernel, StepControl, Velocity
from systems.core.regions import Box, Circle, Sphere
from systems.impulse import ImpulseQueue


def dam(dtype="float64", steps=3, **options):
    """About 300 particles of a PBF dam break; ``steps`` frames in, so velocities vary."""
    sim = Simulation(domain=(1.0, 1.0), spacing=0.03, solver="pbf", dtype=dtype, **options)
    sim.add_block((0.0, 0.0), (0.5, 0.5))
    for _ in range(steps):
        sim.step(1 / 60)
    return sim


def in_box(x, lo, hi):
    return np.all((x >= np.asarray(lo)) & (x <= np.asarray(hi)), axis=1)


def in_ball(x, centre, radius):
    e = x - np.asarray(centre, np.float64)
    return (e * e).sum(axis=1) <= radius * radius


def queued(sim, kind):
    """The entities of ``sim``'s own world holding a queue of type ``kind``."""
    with sim._body.in_world():
        return esper.get_component(kind)


def state(sim):
    return sim.positions.tobytes(), sim.velocities.tobytes(), sim.densities.tobytes(), sim.time


# --- what an impulse changes ---------------------------------------------------------------
@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("shape", ["box", "circle"])
def test_an_impulse_adds_delta_v_to_exactly_the_particles_in_its_region(dtype, shape):
    sim = dam(dtype)
    x, v0 = sim.positions, sim.velocities
    assert v0.dtype == np.dtype(dtype) and np.any(v0 != 0.0)
    if shape == "box":
        region, mask = Box((0.1, 0.05), (0.3, 0.25)), in_box(x, (0.1, 0.05), (0.3, 0.25))
    else:
        region, mask = Circle((0.2, 0.15), 0.11), in_ball(x, (0.2, 0.15), 0.11)
    assert 0 < mask.sum() < sim.count
    dv = np.array([0.7, -1.3])
    sim.apply_impulse(region, dv)
    assert sim.velocities.tobytes() == v0.tobytes()      # queued, not applied yet
    sim.tick("impulse")
    expected = v0.copy()
    expected[mask] += dv
    v1 = sim.velocities
    assert np.array_equal(v1, expected)
    assert np.array_equal(v1[~mask], v0[~mask])
    assert np.all(v1[mask] != v0[mask])
    assert np.array_equal(sim.positions, x)             # velocities only


def test_an_impulse_is_the_first_thing_the_next_substep_does():
    # substeps pinned to max_dt, so that the impulse's speed does not change their length:
    # queued before a frame = applied just before it, bit for bit
    a, b = dam(max_dt=1e-3), dam(max_dt=1e-3)
    region, dv = Box((0.0, 0.0), (0.25, 0.3)), (1.5, 0.5)
    a.apply_impulse(region, dv)
    b.apply_impulse(region, dv)
    b.tick("impulse")
    info_a, info_b = a.step(1 / 60), b.step(1 / 60)
    assert info_a.substeps == info_b.substeps > 1
    assert state(a) == state(b)
    assert list(a.timings)[0] == "impulse" and "impulse" not in b.timings
    c = dam(max_dt=1e-3)
    c.step(1 / 60)
    assert state(c) != state(a)                         # it did something


def test_a_3d_impulse_and_blast_reach_a_sphere():
    sim = Simulation(dim=3, domain=(0.5, 0.5, 0.5), spacing=0.05, solver="pbf")
    sim.add_block((0.0, 0.0, 0.0), (0.3, 0.3, 0.3))
    x, v0 = sim.positions, sim.velocities
    mask = in_ball(x, (0.15, 0.15, 0.15), 0.1)
    assert 0 < mask.sum() < sim.count
    sim.apply_impulse(Sphere((0.15, 0.15, 0.15), 0.1), (0.0, 2.0, -1.0))
    sim.tick("impulse")
    expected = v0.copy()
    expected[mask] += (0.0, 2.0, -1.0)
    assert np.array_equal(sim.velocities, expected)
    sim.blast((0.15, 0.15, 0.15), 0.1, 3.0)
    sim.tick("blast")
    kick = sim.velocities - expected
    assert np.all(kick[~mask] == 0.0) and np.any(kick[mask] != 0.0)


# --- several in one frame --------------------------------------------------------------------
def test_several_impulses_in_one_frame_all_apply_in_the_order_given():
    sim, one_by_one = dam(), dam()
    x, v0 = sim.positions, sim.velocities
    items = [(Box((0.0, 0.0), (0.3, 0.3)), np.array([0.1, 0.7])),
             (Circle((0.25, 0.2), 0.15), np.array([np.pi * 1e-3, 3.3])),
             (Box((0.2, 0.0), (0.5, 0.15)), np.array([-2.0, 1e-7]))]
    masks = [in_box(x, r.lo, r.hi) if isinstance(r, Box) else in_ball(x, r.centre, r.radius)
             for r, _ in items]
    assert np.any(masks[0] & masks[1] & masks[2])
    for region, dv in items:
        sim.apply_impulse(region, dv)
        one_by_one.apply_impulse(region, dv)
        one_by_one.tick("impulse")
    assert len(queued(sim, ImpulseQueue)) == 1          # one queue entity, three items
    assert len(queued(sim, ImpulseQueue)[0][1].items) == 3
    sim.tick("impulse")
    forward, backward = v0.copy(), v0.copy()
    for (_, dv), mask in zip(items, masks):
        forward[mask] += dv
    for (_, dv), mask in reversed(list(zip(items, masks))):
        backward[mask] += dv
    assert not np.array_equal(forward, backward)        # the order shows in the last bits
    assert np.array_equal(sim.velocities, forward)
    assert sim.velocities.tobytes() == one_by_one.velocities.tobytes()
    assert not queued(sim, ImpulseQueue)


def test_several_blasts_apply_in_order_and_impulses_come_first():
    sim, one_by_one = dam(), dam()
    blasts = [((0.2, 0.1), 0.3, 2.0), ((0.25, 0.15), 0.2, -0.7), ((0.1, 0.1), 0.4, 1e-3 * np.pi)]
    for b in blasts:
        sim.blast(*b)
        one_by_one.blast(*b)
        one_by_one.tick("blast")
    sim.tick("blast")
    assert sim.velocities.tobytes() == one_by_one.velocities.tobytes()
    # interleaved kinds in one frame: each kind in its own order, impulses before blasts
    sim.blast((0.2, 0.1), 0.3, 2.0)
    sim.apply_impulse(Box((0.0, 0.0), (1.0, 1.0)), (1.0, 0.0))
    sim.step(1 / 60)
    assert list(sim.timings)[:2] == ["impulse", "blast"]


# --- the blast's profile ---------------------------------------------------------------------
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_a_blast_is_radial_falls_to_zero_at_its_radius_and_spares_its_centre(dtype):
    sim = Simulation(domain=(1.0, 1.0), spacing=0.03, solver="pbf", dtype=dtype)
    sim.add_block((0.0, 0.0), (0.5, 0.5))
    x = sim.positions.astype(np.float64)
    assert not np.any(sim.velocities)
    k = int(np.argmin(((x - 0.25) ** 2).sum(axis=1)))
    centre, radius, strength = x[k].copy(), 0.2, 4.0         # a particle right at the centre
    sim.blast(centre, radius, strength)
    sim.tick("blast")
    v = sim.velocities.astype(np.float64)
    e = x - centre
    r = np.sqrt((e * e).sum(axis=1))
    within = (r > 0) & (r < radius)
    assert within.sum() > 50 and (r >= radius).sum() > 50
    assert np.all(v[r >= radius] == 0.0) and np.all(v[k] == 0.0)
    speed = np.sqrt((v * v).sum(axis=1))
    tol = 1e-12 if dtype == "float64" else 1e-6
    np.testing.assert_allclose(speed[within], strength * (1 - r[within] / radius), rtol=tol,
                               atol=tol)
    cos = (v[within] * e[within]).sum(axis=1) / (speed[within] * r[within])
    np.testing.assert_allclose(cos, 1.0, rtol=tol)      # along (x − c)/r, outwards
    # an implosion: a negative strength pulls the same particles inwards as much
    sim.blast(centre, radius, -2 * strength)
    sim.tick("blast")
    np.testing.assert_allclose(sim.velocities.astype(np.float64), -v, rtol=tol, atol=tol)


# --- nothing left behind ---------------------------------------------------------------------
def test_the_queue_is_gone_after_its_frame_and_runs_once(monkeypatch):
    calls = []
    original = systems.impulse.add_impulses

    def counted(*args):
        calls.append(1)
        return original(*args)
    monkeypatch.setattr(systems.impulse, "add_impulses", counted)
    sim = dam()
    sim.apply_impulse(Box((0.0, 0.0), (0.5, 0.5)), (0.0, 1.0))
    sim.blast((0.2, 0.2), 0.2, 1.0)
    info = sim.step(1 / 60)
    assert info.substeps > 1 and calls == [1]           # the later substeps find it gone
    assert {"impulse", "blast"} <= set(sim.timings)
    assert not queued(sim, ImpulseQueue) and not queued(sim, BlastQueue)
    sim.step(1 / 60)
    assert not {"impulse", "blast"} & set(sim.timings) and calls == [1]


def test_a_paused_frame_keeps_the_queue_for_the_next_substep():
    sim = dam()
    sim.apply_impulse(Box((0.0, 0.0), (0.5, 0.5)), (0.0, 1.0))
    sim.step(0.0)
    assert queued(sim, ImpulseQueue)
    sim.step(1 / 60)
    assert "impulse" in sim.timings and not queued(sim, ImpulseQueue)


def test_impulses_that_reach_no_water_change_nothing_then_or_after():
    # substeps pinned by max_dt: a queued kick's speed is counted in the next substep's CFL
    # (StepControl.kick_speed), which these stay below, so only the kicks themselves could differ
    never, kicked = dam(max_dt=1e-3, max_substeps=20), dam(max_dt=1e-3, max_substeps=20)
    kicked.apply_impulse(Box((0.8, 0.8), (0.9, 0.9)), (0.5, 0.5))   # in the air
    kicked.blast((0.9, 0.9), 0.1, 1.0)
    never.step(1 / 60)
    kicked.step(1 / 60)
    assert "impulse" in kicked.timings and "blast" in kicked.timings
    assert state(kicked) == state(never)
    for _ in range(3):
        never.step(1 / 60)
        kicked.step(1 / 60)
        assert "impulse" not in kicked.timings
        assert state(kicked) == state(never)


def test_a_kick_is_counted_in_the_next_substep_and_forgotten_once_applied():
    sim, calm = dam(), dam()
    sim.blast((0.25, 0.25), 0.3, 20.0)
    assert sim.component(StepControl).kick_speed == 20.0
    assert substep_limit_of(sim) < substep_limit_of(calm)
    sim.step(1 / 60)
    assert sim.component(StepControl).kick_speed == 0.0


def substep_limit_of(sim):
    with sim._body.in_world():
        return substep_limit(esper.get_components(Fluid, Kernel, StepControl, Velocity))


def test_an_impulse_adds_its_momentum():
    sim = dam()
    m = sim.masses
    x, v0 = sim.positions, sim.velocities
    region, dv = Circle((0.3, 0.2), 0.15), np.array([2.0, -0.5])
    sim.apply_impulse(region, dv)
    sim.tick("impulse")
    inside = in_ball(x, region.centre, region.radius)
    gained = (m[:, None] * sim.velocities).sum(axis=0) - (m[:, None] * v0).sum(axis=0)
    assert 0 < inside.sum() < sim.count
    np.testing.assert_allclose(gained, m[inside].sum() * dv, rtol=1e-10)


# --- embedded --------------------------------------------------------------------------------

def test_an_embedded_simulation_applies_impulses_as_it_would_alone(game_world):
    alone, shared = dam(), dam()
    embed(shared)
    for sim in (alone, shared):
        sim.apply_impulse(Box((0.0, 0.0), (0.3, 0.3)), (1.0, 2.0))
        sim.blast((0.2, 0.2), 0.25, 3.0)
    assert esper.current_world == game_world
    assert not esper.get_component(ImpulseQueue)        # queued in the body's world
    esper.process(1 / 60)
    alone.step(1 / 60)
    assert state(alone) == state(shared)
    assert "impulse" in shared.timings and not queued(shared, ImpulseQueue)
    reference = dam()
    reference.step(1 / 60)
    assert state(reference) != state(shared)
    esper.process(1 / 60)
    assert "impulse" not in shared.timings


# --- the effects' rules and bad input --------------------------------------------------------
def test_they_are_effects_too():
    sim = dam()
    item = sim.add_effect("impulse", region=Box((0.0, 0.0), (1.0, 1.0)), delta_v=(0.0, 1.0))
    blast = sim.add_effect("blast", centre=(0.2, 0.2), radius=0.3, strength=1.0)
    assert isinstance(item, systems.impulse.Impulse) and isinstance(blast, systems.blast.Blast)
    assert "impulse" not in sim.effects and "blast" not in sim.effects    # kicks, not kept
    v0 = sim.velocities
    sim.tick("impulse")
    assert np.array_equal(sim.velocities, v0 + (0.0, 1.0))


BAD_IMPULSES = [
    (dict(region=(0.0, 0.0, 1.0, 1.0), delta_v=(1.0, 0.0)), TypeError, "region"),
    (dict(region=Box((0.0, 0.0), (1.0, 1.0)), delta_v=(np.nan, 0.0)), ValueError, "delta_v"),
    (dict(region=Box((0.0, 0.0), (1.0, 1.0)), delta_v=(1.0, np.inf)), ValueError, "delta_v"),
    (dict(region=Box((0.0, 0.0), (1.0, 1.0)), delta_v=(1.0, 0.0, 0.0)), ValueError, "delta_v"),
    (dict(region=Box((0.0, 0.0), (1.0, 1.0)), delta_v="up"), (TypeError, ValueError), "delta_v"),
    (dict(region=Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), delta_v=(1.0, 0.0)), ValueError, "region"),
    (dict(region=Box((0.0, np.nan), (1.0, 1.0)), delta_v=(1.0, 0.0)), ValueError, "region"),
    (dict(region=Box((1.0, 1.0), (0.0, 0.0)), delta_v=(1.0, 0.0)), ValueError, "region"),
    (dict(region=Circle((0.5, 0.5), 0.0), delta_v=(1.0, 0.0)), ValueError, "region radius"),
    (dict(region=Circle((0.5, 0.5), -1.0), delta_v=(1.0, 0.0)), ValueError, "region radius"),
]
BAD_BLASTS = [
    (dict(centre=(0.5, 0.5), radius=0.0, strength=1.0), ValueError, "radius"),
    (dict(centre=(0.5, 0.5), radius=-0.1, strength=1.0), ValueError, "radius"),
    (dict(centre=(0.5, 0.5), radius=np.nan, strength=1.0), ValueError, "radius"),
    (dict(centre=(0.5, 0.5), radius=0.2, strength=np.inf), ValueError, "strength"),
    (dict(centre=(0.5, 0.5), radius=0.2, strength=True), TypeError, "strength"),
    (dict(centre=(0.5, 0.5), radius="big", strength=1.0), TypeError, "radius"),
    (dict(centre=(0.5, np.nan), radius=0.2, strength=1.0), ValueError, "centre"),
    (dict(centre=(0.5, 0.5, 0.5), radius=0.2, strength=1.0), ValueError, "centre"),
]


@pytest.mark.parametrize("params, error, word", BAD_IMPULSES)
def test_bad_impulses_are_refused_before_anything_is_queued(params, error, word):
    sim = dam(steps=0)
    with pytest.raises(error, match=word):
        sim.apply_impulse(**params)
    assert not queued(sim, ImpulseQueue)
    sim.step(1 / 60)
    assert "impulse" not in sim.timings


@pytest.mark.parametrize("params, error, word", BAD_BLASTS)
def test_bad_blasts_are_refused_before_anything_is_queued(params, error, word):
    sim = dam(steps=0)
    with pytest.raises(error, match=word):
        sim.blast(**params)
    assert not queued(sim, BlastQueue)
    sim.step(1 / 60)
    assert "blast" not in sim.timings
