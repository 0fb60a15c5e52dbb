"""The pymunk bridge (engine/pymunk_bridge.py): units and orientation both ways, what the
water gives back, floating and sinking through pymunk, static shapes as walls, kinematic
bodies, and bad input. Coarse: 2.5 cm spacing, as tests/test_bodies.py."""
import math

import numpy as np
import pymunk
import pytest

from engine import Simulation
from engine.bodies import world_outline
from engine.pymunk_bridge import couple
from systems.core.components import BoundaryParticles
from systems.rigid_body import RigidBodies

S = 0.025
DOMAIN = (1.6, 1.0)
PIXELS = 100.0           # pymunk units per metre in the y-down cases


def pool(solver="pbf", depth=0.5, **kw):
    sim = Simulation(2, domain=DOMAIN, spacing=S, solver=solver, **kw)
    if depth:
        sim.add_block((0.0, 0.0), (DOMAIN[0], depth), hydrostatic=True)
    return sim


def space_for(y_down, gravity=9.81):
    space = pymunk.Space()
    scale = PIXELS if y_down else 1.0
    space.collision_slop = 0.1 * S * scale        # its default 0.1 units is 10 cm in metres
    space.gravity = (0.0, gravity * scale) if y_down else (0.0, -gravity)
    return space, scale


def pixel(x, y, y_down):
    """A Flot point (m) in the pymunk units of the case."""
    return (x * PIXELS, (DOMAIN[1] - y) * PIXELS) if y_down else (x, y)


def box(space, scale, y_down, size, density, at, angle=0.0):
    body = pymunk.Body()
    body.position = pixel(*at, y_down)
    body.angle = -angle if y_down else angle
    shape = pymunk.Poly.create_box(body, (size[0] * scale, size[1] * scale))
    shape.density = density / scale ** 2           # kg per metre of depth, per unit²
    shape.friction = 0.5
    space.add(body, shape)
    return body


def ball(space, radius, density, at):
    """A dynamic pymunk circle of ``density`` (kg per m², y up, metres) at ``at``."""
    body = pymunk.Body()
    body.position = at
    shape = pymunk.Circle(body, radius)
    shape.density = density
    space.add(body, shape)
    return body


@pytest.mark.parametrize("y_down", [False, True])
def test_poses_and_boundary_particles_follow_pymunk_in_either_orientation(y_down):
    sim = pool(depth=0.0, gravity=(0.0, 0.0))
    space, scale = space_for(y_down, gravity=0.0)
    body = box(space, scale, y_down, (0.4, 0.2), 500.0, (0.8, 0.5), angle=0.3)
    coupling = couple(sim, space, scale=scale, y_down=y_down)
    flot = coupling.flot_bodies(body)[0]
    assert flot.mass == pytest.approx(40.0) and flot.inertia == pytest.approx(40.0 * 0.2 / 12)
    assert np.allclose(flot.position, (0.8, 0.5)) and flot.angle == pytest.approx(0.3)
    # pymunk's corners, in metres, are Flot's outline
    shape = next(iter(body.shapes))
    corners = np.array([coupling.to_flot(body.local_to_world(v)) for v in shape.get_vertices()])
    outline = world_outline(sim, flot)
    assert all(np.min(np.hypot(*(outline - c).T)) < 1e-9 for c in corners)
    # spun in pymunk: Flot follows, boundary particles and their velocities too
    body.angular_velocity = -2.0 if y_down else 2.0           # counter-clockwise in Flot
    body.velocity = (0.5 * scale, 0.0)
    coupling.step(1 / 60, split=1)
    coupling.pull()
    assert flot.angle == pytest.approx(0.3 + 2.0 / 60)
    assert flot.angular_velocity == pytest.approx(2.0)
    assert np.allclose(flot.velocity, (0.5, 0.0))
    b = sim.component(BoundaryParticles)
    mine = b.owner == -2
    r = b.position[mine] - flot.position
    assert np.allclose(b.velocity[mine], np.stack([0.5 - 2.0 * r[:, 1], 2.0 * r[:, 0]], 1))


@pytest.mark.parametrize("y_down", [False, True])
def test_the_water_s_impulse_and_angular_impulse_reach_pymunk_exactly(y_down):
    sim = pool(depth=0.0, gravity=(0.0, 0.0))
    space, scale = space_for(y_down, gravity=0.0)
    body = box(space, scale, y_down, (0.4, 0.2), 500.0, (0.8, 0.5))
    coupling = couple(sim, space, scale=scale, y_down=y_down, mass_scale=2.0)
    rows = sim.components_of(RigidBodies)
    rows.frame_impulse[0] = (4.0, 8.0)                 # N s (per metre of depth)
    rows.frame_angular_impulse[0] = 0.5                # N m s, counter-clockwise
    coupling.push()
    flot = coupling.flot_bodies(body)[0]
    # mass_scale 2: pymunk's 40 units are 80 kg
    assert np.allclose(coupling._vector(body.velocity), (4.0 / 80.0, 8.0 / 80.0))
    spin = -body.angular_velocity if y_down else body.angular_velocity
    assert spin == pytest.approx(0.5 / flot.inertia)
    assert np.all(rows.frame_impulse == 0.0) and np.all(rows.frame_angular_impulse == 0.0)


def test_the_water_s_push_as_a_force_over_pymunk_s_step_gives_the_same_impulse():
    sim = pool(depth=0.0, gravity=(0.0, 0.0))
    space, scale = space_for(True, gravity=0.0)
    body = box(space, scale, True, (0.4, 0.2), 500.0, (0.8, 0.5))
    coupling = couple(sim, space, scale=scale, y_down=True)
    rows = sim.components_of(RigidBodies)
    rows.frame_impulse[0] = (4.0, 8.0)
    rows.frame_angular_impulse[0] = 0.5
    coupling.push(0.01)
    assert np.allclose(coupling._vector(body.velocity), 0.0)      # nothing until pymunk steps
    space.step(0.01)
    flot = coupling.flot_bodies(body)[0]
    assert np.allclose(coupling._vector(body.velocity), (4.0 / 40.0, 8.0 / 40.0))
    assert -body.angular_velocity == pytest.approx(0.5 / flot.inertia)


def settle(density, y_down=False, frames=240, measured=60, size=(0.8, 0.4)):
    """tests/test_bodies.py's Archimedes protocol, the box moved by pymunk."""
    sim = pool()
    space, scale = space_for(y_down)
    height = size[1]
    y = 0.5 + height / 2 - height * min(density, 900.0) / 1000.0
    body = box(space, scale, y_down, size, density, (0.8, y))
    coupling = couple(sim, space, scale=scale, y_down=y_down, walls=True)
    flot = coupling.flot_bodies(body)[0]
    for _ in range(frames):
        coupling.step(1 / 60)
    fractions, heights = [], []
    for _ in range(measured):
        coupling.step(1 / 60)
        fractions.append(sim.submerged_fraction(flot))
        heights.append(flot.position[1])
    return sim, flot, np.mean(fractions), np.array(heights)


@pytest.mark.parametrize("density, y_down", [(250.0, False), (250.0, True), (500.0, True)])
def test_archimedes_through_pymunk_a_box_floats_with_its_density_ratio_submerged(density, y_down):
    _, flot, fraction, heights = settle(density, y_down)
    assert fraction == pytest.approx(density / 1000.0, abs=0.03)
    assert abs(flot.angle) < 0.05 and np.ptp(heights) < 0.3 * S


def test_a_dense_pymunk_box_sinks_and_rests_on_pymunk_s_floor():
    _, flot, fraction, heights = settle(2000.0, y_down=True, measured=30, size=(0.5, 0.25))
    assert fraction > 0.97
    bottom = heights - 0.125
    # into pymunk's floor by about its contact slop (0.1 S): the water's push is a force that
    # pymunk's contacts see (measured −0.12 S; as an impulse before its step, −0.38 S), and
    # the film under the box drains (systems/body_film.py; without it 0.7 S above the floor)
    assert np.all(bottom > -0.15 * S) and np.all(bottom < 0.1 * S)
    assert np.ptp(heights) < 0.05 * S and abs(flot.angle) < 0.01


def test_a_ball_thrown_in_slows_down_and_the_water_moves():
    sim = pool()
    space, scale = space_for(False)
    thrown = ball(space, 0.08, 800.0, (0.5, 0.6))
    coupling = couple(sim, space, walls=True)
    thrown.velocity = (3.0, -3.0)
    momentum0 = np.abs(sim.velocities).sum()
    for _ in range(12):
        coupling.step(1 / 60)
    falling, _ = space_for(False)                    # the same ball, thrown in air
    free = ball(falling, 0.08, 800.0, (0.5, 0.6))
    free.velocity = (3.0, -3.0)
    for _ in range(12):
        falling.step(1 / 60)
    assert thrown.velocity.length < 0.8 * free.velocity.length
    assert np.abs(sim.velocities).sum() > momentum0 + 10.0
    flot = coupling.flot_bodies(thrown)[0]
    inside = np.hypot(*(sim.positions - flot.position).T) < 0.08
    assert not inside.any()


def test_static_shapes_become_obstacles_and_wall_segments_are_the_walls():
    sim = pool()
    space, _ = space_for(False)
    rock = pymunk.Poly(space.static_body, [(0.3, 0.0), (0.6, 0.0), (0.45, 0.2)])
    pebble = pymunk.Circle(space.static_body, 0.06, offset=(1.2, 0.1))
    ledge = pymunk.Segment(space.static_body, (0.9, 0.3), (1.3, 0.3), 0.005)
    floor = pymunk.Segment(space.static_body, (0.0, 0.0), (1.6, 0.0), 0.01)
    space.add(rock, pebble, ledge, floor)
    n = sim.count
    coupling = couple(sim, space)
    assert coupling.obstacles == 3                   # the floor is the domain's own wall
    x = sim.positions
    assert sim.count < n
    assert not (np.hypot(x[:, 0] - 1.2, x[:, 1] - 0.1) < 0.06).any()
    assert not ((np.abs(x[:, 1] - 0.3) < 0.5 * sim.h) & (np.abs(x[:, 0] - 1.1) < 0.2)).any()


@pytest.mark.parametrize("y_down", [False, True])
def test_a_rounded_poly_floats_as_its_rounded_outline(y_down):
    """Poly.radius grows the outline: the body's area is w h + 2 r (w + h) + π r² (its corners
    arcs of 4 points: 0.24 % under), in pixels with y down too."""
    sim = pool(depth=0.0)
    space, scale = space_for(y_down)
    body = pymunk.Body()
    body.position = pixel(0.8, 0.6, y_down)
    shape = pymunk.Poly.create_box(body, (0.4 * scale, 0.2 * scale), radius=0.05 * scale)
    shape.density = 500.0 / scale ** 2
    space.add(body, shape)
    flot = couple(sim, space, scale=scale, y_down=y_down).flot_bodies(body)[0]
    exact = 0.4 * 0.2 + 2 * 0.05 * 0.6 + math.pi * 0.05 ** 2
    assert flot.volume == pytest.approx(exact, rel=5e-3) and flot.volume < exact
    assert np.allclose(flot.position, (0.8, 0.6))


def test_a_kinematic_body_pushes_the_water_and_takes_nothing_back():
    sim = pool()
    space, _ = space_for(False)
    paddle = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    paddle.position = (0.4, 0.3)
    space.add(paddle, pymunk.Poly.create_box(paddle, (0.1, 0.3)))
    coupling = couple(sim, space)
    paddle.velocity = (1.0, 0.0)
    for _ in range(20):
        coupling.step(1 / 60)
    assert paddle.velocity == (1.0, 0.0)
    assert paddle.position.x == pytest.approx(0.4 + 20 / 60)
    ahead = (sim.positions[:, 0] > 0.75) & (sim.positions[:, 0] < 0.9)
    assert sim.velocities[ahead, 0].mean() > 0.05


def _body(space, *shapes, mass=1.0, moment=1.0):
    body = pymunk.Body(mass, moment)
    body.position = (1.1, 0.6)
    space.add(body, *[make(body) for make in shapes])
    return body


BAD = [
    ("no shape", lambda space: _body(space), "no shape"),
    ("zero mass", lambda space: _body(space, lambda b: pymunk.Circle(b, 0.1), mass=0.0), "mass"),
    ("segment", lambda space: _body(space, lambda b: pymunk.Segment(b, (0, 0), (0.2, 0), 0.02)),
     "Segment"),
    ("thin", lambda space: _body(space, lambda b: pymunk.Poly.create_box(b, (0.3, 0.01))),
     "thinner"),
]


@pytest.mark.parametrize("case, make, word", BAD, ids=[b[0] for b in BAD])
def test_bad_pymunk_bodies_are_refused_naming_the_problem_and_change_nothing(case, make, word):
    sim = pool()
    space, _ = space_for(False)
    ball(space, 0.1, 500.0, (0.4, 0.6))
    coupling = couple(sim, space)
    before = (sim.count, sim.positions, len(sim.bodies))
    body = make(space)
    with pytest.raises((ValueError, TypeError), match=word):
        coupling.add(body)
    assert sim.count == before[0] and np.array_equal(sim.positions, before[1])
    assert len(sim.bodies) == before[2] and len(coupling.links) == 1


def test_a_body_refused_halfway_gives_back_the_water_of_its_first_shape():
    sim = pool()
    space, _ = space_for(False)
    body = pymunk.Body()
    body.position = (0.8, 0.4)
    big = pymunk.Poly.create_box(body, (0.3, 0.2))
    thin = pymunk.Poly(body, [(-0.15, 0.1), (0.15, 0.1), (0.15, 0.11), (-0.15, 0.11)])
    big.density = thin.density = 500.0
    space.add(body, big, thin)
    n, x = sim.count, sim.positions
    with pytest.raises(ValueError, match="thinner"):
        couple(sim, space)
    assert sim.count == n and np.array_equal(sim.positions, x) and sim.bodies == []


def test_bad_couplings_are_refused():
    space, _ = space_for(False)
    with pytest.raises(ValueError, match="scale"):
        couple(pool(depth=0.0), space, scale=0.0)
    with pytest.raises(ValueError, match="mass_scale"):
        couple(pool(depth=0.0), space, mass_scale=math.nan)
    with pytest.raises(TypeError, match="Space"):
        couple(pool(depth=0.0), object())
    with pytest.raises(ValueError, match="2D"):
        couple(Simulation(3, domain=(0.5, 0.5, 0.5), spacing=0.05, solver="pbf"), space)
    sim = pool(depth=0.0)
    body = box(space, 1.0, False, (0.3, 0.2), 500.0, (0.8, 0.5))
    coupling = couple(sim, space)
    with pytest.raises(ValueError, match="pymunk"):           # push it in pymunk, not in Flot
        coupling.flot_bodies(body)[0].apply_impulse((1.0, 0.0))
    with pytest.raises(ValueError, match="split"):
        coupling.step(1 / 60, split=0)


def test_embedded_in_a_game_world_one_processor_steps_water_and_pymunk_as_step_does(game_world):
    import esper

    def build():
        sim = pool()
        space, _ = space_for(False)
        body = box(space, 1.0, False, (0.4, 0.2), 500.0, (0.8, 0.5))
        return sim, space, body, couple(sim, space, walls=True)

    sim_a, _, body_a, coupling_a = build()
    for _ in range(20):
        coupling_a.step(1 / 60)
    sim_b, _, body_b, coupling_b = build()
    coupling_b.embed(priority=1)
    for _ in range(20):
        esper.process(1 / 60)
    assert np.array_equal(sim_a.positions, sim_b.positions)
    assert body_a.position == body_b.position and body_a.angle == body_b.angle
    esper.process(0.0)                                     # paused: nothing moves
    assert np.array_equal(sim_a.positions, sim_b.positions)
    coupling_b.close()
    esper.process(1 / 60)                                  # gone from the game's world
    assert body_b.position == body_a.position
