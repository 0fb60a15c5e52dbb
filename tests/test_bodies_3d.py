"""Floating bodies in 3D (engine/bodies_3d.py, systems/rigid_body_3d.py): spheres and boxes
with a quaternion orientation, their motion and contacts on their own, and coupled to the
water through the same systems as in 2D."""
import numpy as np
import pytest

from engine import Simulation
from engine.bodies_3d import rotation_matrix
from systems.core.components import BoundaryParticles
from systems.rigid_body import RigidBodies
from test_bodies import momentum, refused_and_unchanged

S = 0.05


def tank(solver="dfsph", depth=0.4, domain=(1.0, 0.8, 1.0), **kw):
    sim = Simulation(3, domain=domain, spacing=S, solver=solver, **kw)
    if depth:
        sim.add_block((0.0, 0.0, 0.0), (domain[0], depth, domain[2]), hydrostatic=True)
    return sim


def run(sim, frames):
    for _ in range(frames):
        sim.step(1 / 60)


def quarter_turn_about_z():
    return (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))


# --- the API --------------------------------------------------------------------------------
def test_a_3d_box_has_its_mass_principal_moments_and_pose_and_takes_the_place_of_the_water():
    sim = tank()
    n = sim.count
    box = sim.add_body("box", size=(0.4, 0.2, 0.3), density=500.0, position=(0.5, 0.3, 0.5))
    assert box.mass == pytest.approx(500.0 * 0.024) and box.volume == pytest.approx(0.024)
    assert np.allclose(box.inertia, box.mass * np.array([0.13, 0.25, 0.20]) / 12)
    assert np.allclose(box.angle, (1.0, 0.0, 0.0, 0.0))
    x = sim.positions
    inside = np.all(np.abs(x - (0.5, 0.3, 0.5)) < (0.2, 0.1, 0.15), axis=1)
    assert not inside.any() and sim.count < n
    boundary = sim.component(BoundaryParticles)
    mine = boundary.position[boundary.owner == -2]
    depth = np.max(np.abs(mine - (0.5, 0.3, 0.5)) - (0.2, 0.1, 0.15), axis=1)
    assert len(mine) and np.all((depth <= 1e-12) & (depth >= -sim.h))    # inside, to depth h
    ball = sim.add_body("sphere", radius=0.12, mass=3.0, position=(0.2, 0.6, 0.2))
    assert np.allclose(ball.inertia, 0.4 * 3.0 * 0.12 ** 2)
    assert sim.component(RigidBodies).angle.shape == (2, 4)


def test_a_rotated_box_puts_its_boundary_where_it_turned():
    sim = tank(depth=0.0)
    box = sim.add_body("box", size=(0.4, 0.2, 0.2), density=500.0, position=(0.5, 0.4, 0.5),
                       orientation=quarter_turn_about_z())
    boundary = sim.component(BoundaryParticles)
    extent = np.ptp(boundary.position[boundary.owner == -2], axis=0)
    assert extent[1] > extent[0] + 0.1                    # its long side now stands along y
    assert np.allclose(box.angle, quarter_turn_about_z())


def test_forces_impulses_and_spin_move_a_3d_body():
    sim = tank(depth=0.0, gravity=(0.0, 0.0, 0.0))
    b = sim.add_body("sphere", radius=0.1, density=1000.0, position=(0.5, 0.4, 0.5))
    b.apply_impulse((0.0, 0.0, b.mass * 1.0))                    # +1 m/s along z
    sim.step(1 / 60)
    assert np.allclose(b.velocity, (0.0, 0.0, 1.0))
    b.velocity = (0.0, 0.0, 0.0)
    b.apply_impulse((0.0, b.mass, 0.0), point=b.position + (0.1, 0.0, 0.0))   # off-centre
    sim.step(1 / 60)
    assert np.allclose(b.angular_velocity, (0.0, 0.0, b.mass * 0.1 / b.inertia[2]))
    assert np.allclose(b.velocity, (0.0, 1.0, 0.0))


def test_a_box_spun_about_its_middle_axis_tumbles_keeping_its_angular_momentum():
    """The intermediate axis theorem: spun about the middle principal axis, a box flips over
    (its body-frame spin reverses, after 2.5 s here), while L and the energy stay."""
    sim = tank(depth=0.0, gravity=(0.0, 0.0, 0.0), domain=(2.0, 2.0, 2.0))
    box = sim.add_body("box", size=(0.5, 0.3, 0.15), density=500.0, position=(1.0, 1.0, 1.0))
    box.angular_velocity = (0.3, 4.0, 0.2)

    def body_frame():
        rigid = sim.component(RigidBodies)
        rot = rotation_matrix(rigid.angle[0])
        spin = rot.T @ rigid.omega[0]
        moments = rigid.inertia[0]
        return spin, rot @ (moments * spin), 0.5 * spin @ (moments * spin)

    _, l0, e0 = body_frame()
    middle = []
    for _ in range(200):
        sim.step(1 / 60)
        spin, momentum, energy = body_frame()
        middle.append(spin[1])
    assert min(middle) < -3.0                                # flipped over
    assert np.linalg.norm(momentum - l0) < 0.02 * np.linalg.norm(l0)
    assert energy == pytest.approx(e0, rel=0.02)
    assert np.linalg.norm(box.angle) == pytest.approx(1.0, abs=1e-12)


def test_a_box_dropped_in_an_empty_tank_comes_to_rest_and_a_ball_rolls():
    sim = tank(depth=0.0)
    box = sim.add_body("box", size=(0.3, 0.2, 0.3), density=800.0, position=(0.3, 0.6, 0.5),
                       orientation=(0.95, 0.2, 0.1, 0.2), velocity=(-1.0, 0.0, 0.5))
    ball = sim.add_body("sphere", radius=0.12, density=800.0, position=(0.75, 0.6, 0.3),
                        velocity=(0.0, 0.0, 0.2))
    run(sim, 180)
    assert np.linalg.norm(box.velocity) < 0.02 and np.linalg.norm(box.angular_velocity) < 0.1
    boundary = sim.component(BoundaryParticles)
    assert boundary.position[boundary.owner == -2, 1].min() > -0.5 * S   # not through the floor
    assert box.position[1] < 0.2
    assert ball.position[1] == pytest.approx(0.12, abs=0.005)           # on the floor
    assert abs(ball.velocity[1]) < 0.01
    speed = np.linalg.norm(ball.velocity)
    assert speed > 0.1                                      # rolling, not sliding: v = ω × r
    assert np.linalg.norm(ball.angular_velocity) * 0.12 == pytest.approx(speed, rel=0.05)


BAD = [
    (dict(shape="box", size=(0.2, 0.2, 0.2), density=0.0, position=(0.5, 0.6, 0.5)), "density"),
    (dict(shape="box", size=(0.2, 0.2), density=500.0, position=(0.5, 0.6, 0.5)), "size"),
    (dict(shape="circle", radius=0.1, density=500.0, position=(0.5, 0.6, 0.5)), "shape"),
    (dict(shape="polygon", points=[(0, 0), (0.2, 0), (0, 0.2)], density=500.0,
          position=(0.5, 0.6, 0.5)), "points"),
    (dict(shape="box", size=(0.2, 0.2, 0.2), density=500.0, position=(0.5, 0.6, 0.5),
          angle=0.3), "orientation"),
    (dict(shape="box", size=(0.2, 0.2, 0.2), density=500.0, position=(0.5, 0.6, 0.5),
          orientation=(0.0, 0.0, 0.0, 0.0)), "orientation"),
    (dict(shape="sphere", radius=0.1, density=500.0, position=(0.05, 0.6, 0.5)), "position"),
    (dict(shape="box", size=(1.2, 0.2, 0.2), density=500.0, position=(0.5, 0.6, 0.5)), "size"),
    (dict(shape="box", size=(0.3, 0.3, 0.04), density=500.0, position=(0.5, 0.6, 0.5)), "thinner"),
    (dict(shape="sphere", radius=0.1, density=500.0, position=(0.5, 0.6, 0.5),
          inertia=(1.0, -1.0, 1.0)), "inertia"),
]


@pytest.mark.parametrize("params, word", BAD)
def test_bad_3d_bodies_are_refused_naming_the_argument_and_change_nothing(params, word):
    refused_and_unchanged(tank(depth=0.3), params, word)


# --- with the water ---------------------------------------------------------------------------
def test_submerged_fraction_in_3d_is_zero_in_the_air_and_one_deep_down():
    sim = tank(depth=0.6)
    high = sim.add_body("sphere", radius=0.1, density=500.0, position=(0.3, 0.7, 0.3))
    deep = sim.add_body("box", size=(0.2, 0.2, 0.2), density=500.0, position=(0.7, 0.25, 0.7))
    assert sim.submerged_fraction(high) == 0.0
    assert sim.submerged_fraction(deep) == 1.0


def test_water_and_a_3d_body_keep_their_momentum_in_zero_gravity():
    sim = tank(depth=0.0, domain=(1.4, 1.4, 1.4), gravity=(0.0, 0.0, 0.0), xsph=0.0)
    sim.add_block((0.3, 0.3, 0.3), (1.1, 1.1, 1.1))
    ball = sim.add_body("sphere", radius=0.15, density=800.0, position=(0.6, 0.7, 0.7),
                        velocity=(1.5, 0.3, -0.2))
    p0 = momentum(sim)
    run(sim, 8)
    assert np.linalg.norm(ball.velocity - (1.5, 0.3, -0.2)) > 0.05    # the water pushed back
    assert np.linalg.norm(momentum(sim) - p0) < 1e-6 * np.linalg.norm(p0)
    x = sim.positions
    assert x.min() > 0.1 and x.max() < 1.3                             # nothing at a wall


def test_a_3d_body_pushed_through_the_water_slows_down_and_keeps_the_water_out():
    sim = tank("pbf", depth=0.6)
    ball = sim.add_body("sphere", radius=0.12, density=1000.0, position=(0.3, 0.3, 0.5),
                        velocity=(2.0, 0.0, 0.0))
    for _ in range(6):
        sim.step(1 / 60)
        r = np.linalg.norm(sim.positions - ball.position, axis=1)
        assert r.min() >= 0.12 - 1e-9
    assert ball.velocity[0] < 1.8


def test_a_dense_3d_box_sinks_onto_the_floor_as_the_film_under_it_drains():
    # systems/body_film.py; without it the cube rests on a last layer 0.45 spacing thick.
    # It rocks as it lands: a corner that pinches the film can kick it up once (a 7 cm rebound
    # at frame 21, down again by frame 107; docs/bodies.md), so the window starts at 2 s
    sim = tank(depth=0.3, domain=(0.6, 0.5, 0.6))
    box = sim.add_body("box", size=(0.25, 0.25, 0.25), density=2000.0, position=(0.3, 0.2, 0.3))
    run(sim, 120)
    bottoms = []
    for _ in range(30):
        sim.step(1 / 60)
        bottoms.append(box.position[1] - 0.125)
    assert -1e-6 < min(bottoms) and max(bottoms) < 0.1 * S  # measured 0.006 spacing


def test_a_3d_snapshot_saved_to_a_file_loads_and_continues_bit_for_bit(tmp_path):
    sim = tank("dfsph")
    sim.add_body("box", size=(0.3, 0.2, 0.3), density=600.0, position=(0.5, 0.4, 0.5),
                 orientation=(0.98, 0.0, 0.2, 0.0), angular_velocity=(0.0, 0.5, 0.0))
    run(sim, 4)
    sim.save(tmp_path / "tank.npz")
    run(sim, 4)
    loaded = Simulation.load(tmp_path / "tank.npz")
    run(loaded, 4)

    def state(s):
        rigid = s.component(RigidBodies)
        return np.concatenate([s.positions.ravel(), rigid.position.ravel(), rigid.angle.ravel(),
                               rigid.omega.ravel()])
    assert np.array_equal(state(loaded), state(sim))


@pytest.mark.slow
def test_archimedes_in_3d_a_cube_of_density_500_floats_half_submerged():
    """DFSPH at 5 cm, a 0.4 m cube (8 spacings), 4 s to settle, 1 s averaged (measured 0.52)."""
    sim = tank("dfsph")
    cube = sim.add_body("box", size=(0.4, 0.4, 0.4), density=500.0, position=(0.5, 0.4, 0.5))
    run(sim, 240)
    fractions = []
    for _ in range(60):
        sim.step(1 / 60)
        fractions.append(sim.submerged_fraction(cube))
    assert np.mean(fractions) == pytest.approx(0.50, abs=0.05)
    assert np.linalg.norm(cube.angle[1:]) < 0.1             # it floats upright


SCENE = """
[simulation]
dim = 3
domain = [1.0, 0.8, 1.0]
spacing = 0.05
solver = "pbf"

[[block]]
lo = [0.0, 0.0, 0.0]
hi = [1.0, 0.4, 1.0]

[[body]]
shape = "box"
size = [0.3, 0.2, 0.3]
density = 500.0
position = [0.5, 0.4, 0.5]
orientation = [0.9, 0.0, 0.3, 0.0]
"""


def test_a_3d_scene_file_declares_a_body_with_its_orientation(tmp_path):
    from engine.scene_file import SceneError, load
    path = tmp_path / "crate.toml"
    path.write_text(SCENE)
    sim = load(path)
    (crate,) = sim.bodies
    assert crate.mass == pytest.approx(9.0)
    assert np.allclose(crate.angle, np.array([0.9, 0.0, 0.3, 0.0]) / np.hypot(0.9, 0.3))
    path.write_text(SCENE.replace("orientation = [0.9, 0.0, 0.3, 0.0]", "orientation = [1.0, 0.0]"))
    with pytest.raises(SceneError, match=r"\[\[body\]\] #1: orientation"):
        load(path)
