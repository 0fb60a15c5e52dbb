"""Floating bodies (docs/bodies.md): the API and its checks, two-way coupling (momentum, drag,
displacement), contacts, no tunnelling, snapshots, embedding and determinism. Coarse: 2.5 cm
spacing, bodies 8–20 spacings across."""
import math
import os
import subprocess
import sys

import esper
import numpy as np
import pytest

import engine
from engine import Simulation
from systems.core.components import BoundaryParticles
from systems.rigid_body import RigidBodies

S = 0.025
SLOW = pytest.mark.slow          # WCSPH's cases: 25–35 s each
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pool(solver="dfsph", depth=0.5, domain=(1.6, 1.0), **kw):
    sim = Simulation(2, domain=domain, spacing=S, solver=solver, **kw)
    if depth:
        sim.add_block((0.0, 0.0), (domain[0], depth), hydrostatic=True)
    return sim


def run(sim, frames):
    for _ in range(frames):
        sim.step(1 / 60)


# --- the API ------------------------------------------------------------------------------
def test_a_body_has_its_mass_inertia_and_pose_and_takes_the_place_of_the_water():
    sim = pool()
    n, walls = sim.count, len(sim.component(BoundaryParticles).volume)
    box = sim.add_body("box", size=(0.4, 0.2), density=500.0, position=(0.8, 0.4), angle=0.0)
    assert box.mass == pytest.approx(500.0 * 0.08)
    assert box.inertia == pytest.approx(box.mass * (0.16 + 0.04) / 12)
    assert np.allclose(box.position, (0.8, 0.4)) and box.angle == 0.0
    assert np.allclose(box.velocity, 0.0) and box.angular_velocity == 0.0
    x = sim.positions
    inside = (np.abs(x[:, 0] - 0.8) < 0.2) & (np.abs(x[:, 1] - 0.4) < 0.1)
    assert not inside.any() and sim.count == n - 16 * 8      # the block's sites in it, gone
    owner = sim.component(BoundaryParticles).owner
    assert len(owner) > walls and np.all(owner[owner < -1] == -2)
    ball = sim.add_body("circle", radius=0.1, mass=3.0, position=(0.3, 0.8))
    tri = sim.add_body("polygon", points=[(0, 0), (0.3, 0), (0, 0.3)], density=800.0,
                       position=(1.2, 0.7))
    assert ball.mass == 3.0 and ball.inertia == pytest.approx(0.5 * 3.0 * 0.01)
    assert tri.mass == pytest.approx(800.0 * 0.045)
    assert np.allclose(tri.position, (1.3, 0.8))            # the centroid
    assert sim.bodies == [box, ball, tri]
    sim.remove_body(ball)
    assert sim.bodies == [box, tri]
    assert np.all(sim.component(BoundaryParticles).owner >= -3)
    with pytest.raises(KeyError):
        _ = ball.position


def test_forces_impulses_and_velocity_move_a_body():
    sim = pool(depth=0.0, gravity=(0.0, 0.0))
    b = sim.add_body("circle", radius=0.1, density=1000.0, position=(0.8, 0.5))
    b.apply_impulse((b.mass * 1.0, 0.0))                    # +1 m/s
    sim.step(1 / 60)
    assert b.velocity[0] == pytest.approx(1.0)
    b.apply_force((0.0, b.mass * 6.0))                      # 6 m/s² for one frame
    sim.step(1 / 60)
    assert b.velocity[1] == pytest.approx(0.1)
    sim.step(1 / 60)                                        # the force was for one frame
    assert b.velocity[1] == pytest.approx(0.1)
    b.apply_impulse((0.0, b.mass), point=b.position + (0.1, 0.0))   # off-centre: it spins
    sim.step(1 / 60)
    assert b.angular_velocity == pytest.approx(b.mass * 0.1 / b.inertia)
    b.velocity = (0.0, 0.0)
    assert np.allclose(b.velocity, 0.0)


BAD = [
    (dict(shape="box", size=(0.2, 0.2), density=0.0, position=(0.5, 0.7)), "density"),
    (dict(shape="box", size=(0.2, 0.2), density=-5.0, position=(0.5, 0.7)), "density"),
    (dict(shape="box", size=(0.2, 0.2), density=float("nan"), position=(0.5, 0.7)), "density"),
    (dict(shape="polygon", points=[(0, 0), (0.3, 0), (0.05, 0.05), (0, 0.3)], density=500.0,
          position=(0.5, 0.7)), "convex"),
    (dict(shape="polygon", points=[(0, 0), (0.1, 0), (0.2, 0)], density=500.0,
          position=(0.5, 0.7)), "points"),
    (dict(shape="box", size=(2.0, 0.2), density=500.0, position=(0.8, 0.7)), "size"),
    (dict(shape="circle", radius=0.2, density=500.0, position=(0.1, 0.7)), "position"),
    (dict(shape="box", size=(0.2, 0.02), density=500.0, position=(0.5, 0.7)), "thinner"),
    (dict(shape="blob", size=(0.2, 0.2), density=500.0, position=(0.5, 0.7)), "shape"),
]


def refused_and_unchanged(sim, params, word):
    """``sim.add_body(**params)`` raises naming ``word`` and leaves water, walls and bodies."""
    before = (sim.count, sim.positions, sim.component(BoundaryParticles).position.copy())
    with pytest.raises((ValueError, TypeError), match=word):
        sim.add_body(**params)
    assert sim.count == before[0] and np.array_equal(sim.positions, before[1])
    assert np.array_equal(sim.component(BoundaryParticles).position, before[2])
    assert sim.bodies == []


@pytest.mark.parametrize("params, word", BAD)
def test_bad_bodies_are_refused_naming_the_argument_and_change_nothing(params, word):
    refused_and_unchanged(pool(), params, word)


def test_a_scene_without_bodies_runs_none_of_their_systems():
    sim = pool()
    run(sim, 2)
    assert not any(name.startswith("body") for name in sim.timings)
    sim.add_body("box", size=(0.3, 0.2), density=500.0, position=(0.8, 0.5))
    run(sim, 1)
    assert {"body_drag", "body_forces", "body_integrate", "body_push_out",
            "body_film_drain"} <= set(sim.timings)


# --- floating, sinking, resting -------------------------------------------------------------
def settle(solver, density, frames=180, measured=30, size=(0.5, 0.25)):
    sim = pool(solver)
    height = size[1]
    y = 0.5 + height / 2 - height * min(density, 900.0) / 1000.0
    body = sim.add_body("box", size=size, density=density, position=(0.8, y))
    run(sim, frames)
    fractions, heights = [], []
    for _ in range(measured):
        sim.step(1 / 60)
        fractions.append(sim.submerged_fraction(body))
        heights.append(body.position[1])
    return sim, body, np.mean(fractions), np.array(heights)


@pytest.mark.parametrize("solver", ["dfsph", "pbf"])
def test_a_light_box_floats_upright_and_a_lighter_one_higher(solver):
    _, light, f250, _ = settle(solver, 250.0)
    _, mid, f500, y500 = settle(solver, 500.0)
    assert 0.15 < f250 < f500 < 0.75          # floats, part above the surface; measured below
    assert abs(mid.angle) < 0.05 and np.ptp(y500) < 0.2 * S


@pytest.mark.parametrize("solver", ["dfsph", "pbf", pytest.param("wcsph", marks=SLOW)])
def test_a_dense_box_sinks_and_rests_on_the_floor_without_jitter(solver):
    sim, body, fraction, heights = settle(solver, 2000.0, frames=360)
    assert fraction > 0.97
    bottom = heights - 0.125
    # on the floor, not through it: the film under it drains (systems/body_film.py; measured
    # 0.003 spacing for DFSPH, 0.007 for PBF, 0 for WCSPH; without the drain they rested
    # 0.7, 0.2 and 0.64 above it, on a last layer)
    assert np.all(bottom > -1e-6) and np.all(bottom < 0.1 * S)
    # and still on it (measured: a ptp of 0.001 spacing for DFSPH, 0.02 for PBF)
    assert np.ptp(heights) < 0.05 * S


def test_a_film_under_a_floating_box_does_not_drain():
    """Only a denser body squeezes its film out: a light one pushed down comes up again."""
    sim = pool("pbf")
    box = sim.add_body("box", size=(0.5, 0.25), density=500.0, position=(0.8, 0.3))
    for _ in range(30):
        box.velocity = (0.0, -1.0)
        sim.step(1 / 60)
    assert box.position[1] - 0.125 < S                      # pushed down onto the floor
    run(sim, 90)
    assert box.position[1] - 0.125 > 5 * S                  # and floats up again (measured 11)


def test_a_wide_heavy_box_sinks_onto_the_floor_of_a_pbf_pool_without_rebounding():
    """0.8 × 0.4 m at 2000 kg/m³ (640 kg per metre) squeezes the water from under it. Before PBF
    held its stiffness per unit time (PBF.stiffness_memory) the substeps went from 2 to 8 a
    frame and the box went back up at up to 6.2 m/s; measured now: 0.50 m/s, in its first bob
    after it is put in, and it rests on the floor within a second."""
    sim = pool("pbf")
    box = sim.add_body("box", size=(0.8, 0.4), density=2000.0, position=(0.8, 0.34))
    rising = 0.0
    for _ in range(150):
        sim.step(1 / 60)
        rising = max(rising, box.velocity[1])
    assert rising < 1.0 and box.position[1] - 0.2 < 0.5 * S


@pytest.mark.parametrize("solver, density", [("pbf", 250.0), ("pbf", 500.0), ("dfsph", 250.0),
                                             ("dfsph", 500.0), ("wcsph", 500.0),
                                             pytest.param("wcsph", 250.0, marks=SLOW)])
def test_archimedes_a_box_floats_with_its_density_ratio_submerged(solver, density):
    # a hydrostatic pool, 4 s to settle, the mean over the next second; the box 32 × 16
    # spacings, so that even at 250 it draws 4 spacings (the 20 × 10 box of the other tests
    # draws 2.5 there and floats at 0.20: its free-surface layer is not resolved; at 1.25 cm
    # spacing it floats at 0.247). Measured: PBF 0.244 and 0.482, DFSPH 0.249 and 0.503,
    # WCSPH 0.255 and 0.509 (30 s a case).
    _, _, fraction, _ = settle(solver, density, frames=240, measured=60, size=(0.8, 0.4))
    assert fraction == pytest.approx(density / 1000.0, abs=0.03)


@pytest.mark.parametrize("solver", ["pbf", "dfsph", pytest.param("wcsph", marks=SLOW)])
def test_a_plank_put_in_on_its_end_settles_lying_flat(solver):
    sim = pool(solver)
    plank = sim.add_body("box", size=(0.8, 0.2), density=500.0, position=(0.8, 0.5), angle=1.4)
    run(sim, 240)                # measured: flat within a second, then |tilt| ≤ 0.03 (WCSPH 0.037)
    assert abs(math.remainder(plank.angle, math.pi)) < 0.06
    assert 0.4 < sim.submerged_fraction(plank) < 0.65


def test_submerged_fraction_is_zero_in_the_air_and_one_deep_down():
    sim = pool(depth=0.6)
    high = sim.add_body("circle", radius=0.1, density=500.0, position=(0.4, 0.85))
    deep = sim.add_body("box", size=(0.3, 0.2), density=3000.0, position=(1.1, 0.2))
    assert sim.submerged_fraction(high) == 0.0
    assert sim.submerged_fraction(deep) == 1.0


# --- two-way ----------------------------------------------------------------------------------
def momentum(sim):
    p = (sim.water_masses[:, None] * sim.velocities).sum(axis=0)
    for b in sim.bodies:
        p = p + b.mass * b.velocity
    return p


def test_water_and_body_keep_their_momentum_in_zero_gravity():
    sim = pool(depth=0.0, domain=(2.0, 1.6), gravity=(0.0, 0.0), xsph=0.0)
    sim.add_block((0.5, 0.4), (1.5, 1.2))
    ball = sim.add_body("circle", radius=0.12, density=800.0, position=(0.8, 0.8),
                        velocity=(1.5, 0.3))
    p0 = momentum(sim)
    run(sim, 12)
    assert np.linalg.norm(ball.velocity - (1.5, 0.3)) > 0.05        # the water pushed back
    assert np.linalg.norm(momentum(sim) - p0) < 1e-6 * np.linalg.norm(p0)
    x = sim.positions
    assert x[:, 0].min() > 0.2 and x[:, 0].max() < 1.8                 # nothing at a wall


def test_a_body_pushed_through_the_water_slows_down():
    sim = pool(depth=0.7)
    body = sim.add_body("circle", radius=0.1, density=1000.0, position=(0.4, 0.35),
                        velocity=(2.0, 0.0))
    run(sim, 6)
    drag = body.mass * (2.0 - body.velocity[0]) / 0.1            # N, mean over 0.1 s
    assert body.velocity[0] < 1.8 and drag > 0.0


def test_a_ball_thrown_into_the_pool_keeps_every_particle_out():
    sim = pool("pbf", depth=0.5)
    ball = sim.add_body("circle", radius=0.1, density=1500.0, position=(0.3, 0.75),
                        velocity=(6.0, -8.0))                    # 10 m/s
    for _ in range(20):
        sim.step(1 / 60)
        r = np.linalg.norm(sim.positions - ball.position, axis=1)
        assert r.min() >= 0.1 - 1e-9


def test_a_heavy_box_raises_the_water_by_its_submerged_volume():
    sim = pool("dfsph", depth=0.4, domain=(1.2, 1.0))
    probes = np.linspace(0.05, 1.15, 12)
    probes = probes[(probes < 0.35) | (probes > 0.85)]          # away from the box
    run(sim, 120)
    before = np.mean(sim.surface_height(probes))
    box = sim.add_body("box", size=(0.3, 0.2), density=2000.0, position=(0.6, 0.515))
    assert sim.submerged_fraction(box) == 0.0                    # dropped from the air
    run(sim, 240)
    levels, fractions = [], []
    for _ in range(120):                      # the slosh of its fall, averaged out (measured:
        # 0.979 of the expected rise; 0.94 when measured a second earlier, for one second)
        sim.step(1 / 60)
        levels.append(np.mean(sim.surface_height(probes)))
        fractions.append(sim.submerged_fraction(box))
    rise = np.mean(levels) - before
    expected = np.mean(fractions) * box.volume / 1.2
    assert rise == pytest.approx(expected, rel=0.05)


# --- snapshots, embedding, determinism ---------------------------------------------------------
def state(sim):
    rigid = sim.component(RigidBodies)
    return np.concatenate([sim.positions.ravel(), sim.velocities.ravel(), rigid.position.ravel(),
                           rigid.velocity.ravel(), rigid.angle, rigid.omega])


def test_a_restored_snapshot_continues_bit_for_bit_with_its_bodies():
    sim = pool("pbf")
    sim.add_body("box", size=(0.4, 0.2), density=600.0, position=(0.8, 0.5), angle=0.2)
    run(sim, 10)
    snap = sim.snapshot()
    run(sim, 10)
    first = state(sim)
    sim.restore(snap)
    run(sim, 10)
    assert np.array_equal(state(sim), first)


def test_a_saved_file_with_bodies_loads_and_continues_bit_for_bit(tmp_path):
    sim = pool("dfsph")
    sim.add_body("circle", radius=0.1, density=500.0, position=(0.5, 0.6))
    sim.add_body("box", size=(0.3, 0.15), density=800.0, position=(1.1, 0.55), angle=-0.3)
    run(sim, 6)
    sim.save(tmp_path / "level.npz")
    run(sim, 6)
    loaded = Simulation.load(tmp_path / "level.npz")
    assert len(loaded.bodies) == 2
    run(loaded, 6)
    assert np.array_equal(state(loaded), state(sim))


def test_embedding_puts_the_bodies_in_the_game_world():
    sim = pool("pbf")
    body = sim.add_body("circle", radius=0.1, density=500.0, position=(0.8, 0.8))
    esper.switch_world("bodies-game")
    try:
        engine.embed(sim)
        mirrored = esper.get_component(RigidBodies)
        assert len(mirrored) == 1 and mirrored[0][1] is sim.component(RigidBodies)
        y = body.position[1]
        esper.process(1 / 60)
        assert body.position[1] < y                              # falling, stepped by the game
    finally:
        sim.close()
        esper.switch_world("default")
        esper.delete_world("bodies-game")


SCRIPT = """
import hashlib, numpy as np
from engine import Simulation
sim = Simulation(2, domain=(1.2, 1.0), spacing=0.025, solver="{solver}")
sim.add_block((0, 0), (1.2, 0.4), hydrostatic=True)
sim.add_body("box", size=(0.3, 0.2), density=700.0, position=(0.5, 0.55), angle=0.3)
sim.add_body("circle", radius=0.1, density=400.0, position=(0.85, 0.6))
for _ in range(15):
    sim.step(1 / 60)
b = [x for body in sim.bodies for x in (*body.position, *body.velocity, body.angle)]
print(hashlib.sha1(np.concatenate([sim.positions.ravel(), b]).tobytes()).hexdigest())
"""


@pytest.mark.parametrize("solver", ["dfsph", "pbf"])
def test_bodies_give_the_same_result_on_one_thread_and_two(solver):
    digests = []
    for threads in ("1", "2"):
        env = dict(os.environ, NUMBA_NUM_THREADS=threads, PYTHONPATH=ROOT)
        out = subprocess.run([sys.executable, "-c", SCRIPT.format(solver=solver)], env=env,
                             capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert out.returncode == 0, out.stderr
        digests.append(out.stdout.strip())
    assert digests[0] == digests[1]


def test_a_fast_body_shortens_the_substeps():
    slow, fast = pool("pbf"), pool("pbf")
    slow.add_body("circle", radius=0.1, density=500.0, position=(0.8, 0.8))
    fast.add_body("circle", radius=0.1, density=500.0, position=(0.8, 0.8), velocity=(9.0, 0.0))
    slow.step(1 / 60)
    fast.step(1 / 60)
    assert fast.last_step.substeps > slow.last_step.substeps


# --- scene files ---------------------------------------------------------------------------------
SCENE = """
[simulation]
dim = 2
domain = [1.6, 1.0]
spacing = 0.025
solver = "pbf"

[[block]]
lo = [0.0, 0.0]
hi = [1.6, 0.5]

[[body]]
shape = "box"
size = [0.4, 0.2]
density = 500.0
position = [0.8, 0.5]
"""


def test_a_scene_file_declares_bodies_and_its_checks_name_the_key(tmp_path):
    from engine.scene_file import SceneError, load
    path = tmp_path / "crate.toml"
    path.write_text(SCENE)
    sim = load(path)
    assert len(sim.bodies) == 1 and sim.bodies[0].mass == pytest.approx(40.0)
    path.write_text(SCENE + "colour = 3\n")
    with pytest.raises(SceneError, match="colour"):
        load(path)
    path.write_text(SCENE.replace("density = 500.0", "density = -1.0"))
    with pytest.raises(SceneError, match=r"\[\[body\]\] #1: density"):
        load(path)


def test_float32_water_carries_a_body():
    sim = pool("pbf", dtype="float32")
    crate = sim.add_body("box", size=(0.5, 0.25), density=250.0, position=(0.8, 0.5625))
    run(sim, 60)
    assert sim.positions.dtype == np.float32
    assert 0.1 < sim.submerged_fraction(crate) < 0.5
    local = np.abs(sim.positions - crate.position)
    assert not np.any((local[:, 0] < 0.24) & (local[:, 1] < 0.115))   # none inside (it is level)
    assert abs(crate.angle) < 0.05
