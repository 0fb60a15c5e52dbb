"""The demo headless: every built-in scene runs, the mouse stirs, the command line works."""
import os
import subprocess
import sys

import numpy as np
import pygame
import pytest

from demo.app import DEMO_SCENES, DemoApp, StirPath, demo_scene
from demo.grab import ray_entry


@pytest.mark.parametrize("index", range(len(DEMO_SCENES)))
def test_every_demo_scene_runs_a_few_frames(index):
    app = DemoApp(index, size=(320, 240))
    assert app.run(frames=3) == 3
    assert app.sim.time > 0
    mask = np.any(pygame.surfarray.array3d(app.screen) != (18, 20, 26), axis=2)
    assert mask.sum() > 500         # water (and walls, HUD) drawn


def post_drag(app, start, stop, steps=8, button=1):
    """Press at world point ``start``, drag to ``stop`` over ``steps`` frames."""
    to_px = lambda p: tuple(int(v) for v in app.camera.to_screen([p])[0])   # noqa: E731
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=to_px(start), button=button))
    for k in range(1, steps + 1):
        p = np.asarray(start) + (np.asarray(stop) - start) * k / steps
        pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=to_px(p), rel=(0, 0),
                                             buttons=(1, 0, 0) if button == 1 else (0, 0, 1)))
        app.frame()


def test_a_left_drag_pushes_water_along_the_drag_and_the_stirrer_leaves_with_the_button():
    still = dict(spacing=0.04, width=3.0, depth=0.8, tank_height=1.6)    # no scripted stirrer
    app = DemoApp(demo_scene("pool_at_rest"), size=(640, 360), overrides=still)
    app.frame()
    assert app.sim.stirrer is None and "stir" not in app.sim.timings
    post_drag(app, (1.0, 0.4), (1.6, 0.4))
    assert app.sim.stirrer is not None and "stir" in app.sim.timings
    near = np.linalg.norm(app.sim.positions - [1.6, 0.4], axis=1) < app.stir_radius
    assert app.sim.velocities[near, 0].mean() > 0.2
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONUP, pos=(0, 0), button=1))
    app.frame()
    assert app.sim.stirrer is None and "stir" not in app.sim.timings


def test_a_left_drag_on_a_body_grabs_it_and_releasing_throws_it():
    app = DemoApp(demo_scene("crates"), size=(640, 360))
    app.run(frames=60)                                    # the crates land
    ball = app.sim.bodies[2]                              # the circle
    start = ball.position
    throw = np.array([-0.35, 0.3])                        # up and left, into the air
    post_drag(app, start, start + throw, steps=10)        # 0.46 m in 1/6 s
    assert app.grab.active and app.sim.stirrer is None    # held, the water not stirred
    held = ball.position
    assert np.linalg.norm(held - (start + throw)) < 0.1
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONUP, pos=(0, 0), button=1))
    app.frame()
    assert not app.grab.active
    assert ball.velocity @ throw / np.linalg.norm(throw) > 1.0     # it flies on, thrown
    app.frame()
    assert ball.position[0] < held[0]


def test_keys_pause_reset_and_switch_scenes():
    app = DemoApp(0, size=(320, 240))
    app.frame()
    for key in (pygame.K_SPACE,):
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))
    app.frame()
    t = app.sim.time
    app.frame()
    assert app.paused and app.sim.time == t
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_2))
    app.frame()
    assert app.scene_index == 1
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE))
    app.frame()
    assert not app.running


def test_scripted_stir_path_sweeps_back_and_forth():
    path = StirPath.parse("0,0:2,0", speed=1.0)
    np.testing.assert_allclose(path.at(0.5)[0], [0.5, 0.0])
    np.testing.assert_allclose(path.at(3.0)[0], [1.0, 0.0])
    assert path.at(3.0)[1][0] == -1.0
    with pytest.raises(ValueError, match="stir"):
        StirPath.parse("nonsense")


def test_headless_command_line_writes_a_screenshot_and_frames(tmp_path):
    shot = tmp_path / "out.png"
    frames = tmp_path / "frames"
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "demo", "--headless", "--scene", "pool_at_rest", "--frames", "4",
           "--size", "320x240", "--screenshot", str(shot), "--record", str(frames),
           "--stir", "0.5,0.4:2.5,0.4"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    image = pygame.image.load(str(shot))
    assert image.get_size() == (320, 240)
    assert len(list(frames.glob("frame_*.png"))) == 2          # every second frame
    bad = subprocess.run([sys.executable, "-m", "demo", "--headless", "--scene", "atlantis"],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode != 0 and "atlantis" in bad.stderr


def mouse(kind, pos, button=1, shift=False, **extra):
    mod = pygame.KMOD_SHIFT if shift else 0
    if kind == pygame.MOUSEMOTION:
        return pygame.event.Event(kind, pos=pos, rel=(0, 0), buttons=(1, 0, 0), mod=mod)
    return pygame.event.Event(kind, pos=pos, button=button, mod=mod, **extra)


def test_3d_scenes_open_in_the_3d_view_with_an_orbit_camera():
    app = DemoApp(demo_scene("pool_3d"), size=(320, 240))
    assert app.view == "3d" and app.sim.dim == 3
    app.frame()
    camera = app.view3d.camera
    yaw, distance, target = camera.yaw, camera.distance, camera.target.copy()
    for event in (mouse(pygame.MOUSEBUTTONDOWN, (160, 120)), mouse(pygame.MOUSEMOTION, (200, 110)),
                  mouse(pygame.MOUSEBUTTONUP, (200, 110))):
        pygame.event.post(event)
    app.frame()
    assert camera.yaw != yaw and app.sim.stirrer is None              # left-drag rotates
    pygame.event.post(pygame.event.Event(pygame.MOUSEWHEEL, x=0, y=2, flipped=False, mod=0))
    app.frame()
    assert camera.distance < distance                                  # the wheel zooms
    for event in (mouse(pygame.MOUSEBUTTONDOWN, (160, 120), 3), mouse(pygame.MOUSEMOTION, (180, 140)),
                  mouse(pygame.MOUSEBUTTONUP, (180, 140), 3)):
        pygame.event.post(event)
    app.frame()
    assert not np.allclose(camera.target, target)                      # right-drag pans
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_r))
    app.frame()
    camera = app.view3d.camera                                         # R: scene and camera
    assert camera.yaw == yaw and camera.distance == distance


def test_shift_drag_stirs_at_the_depth_of_the_water_under_the_pointer():
    app = DemoApp(demo_scene("pool_3d"), size=(320, 240))
    app.frame()
    x, y = 160, 150
    assert app.view3d.renderer.depth_at(x, y) is not None              # water under the pointer
    radius = app.stir_radius
    pygame.event.post(pygame.event.Event(pygame.MOUSEWHEEL, x=0, y=1, flipped=False,
                                         mod=pygame.KMOD_SHIFT))
    pygame.event.post(mouse(pygame.MOUSEBUTTONDOWN, (x, y), shift=True))
    app.frame()
    assert app.stir_radius > radius                                    # Shift+wheel: the radius
    stirrer = app.sim.stirrer
    assert stirrer is not None and stirrer.mode == "push"
    assert abs(stirrer.position[1] - 0.3) < 0.12                       # at the water's surface
    start = stirrer.position.copy()
    pygame.event.post(mouse(pygame.MOUSEMOTION, (x + 40, y)))
    app.frame()
    moved = app.sim.stirrer.position - start
    right = app.view3d.camera.basis()[0]
    assert moved @ right > 0.05                                        # along the drag, facing the camera
    pygame.event.post(mouse(pygame.MOUSEBUTTONUP, (x + 40, y)))
    app.frame()
    assert app.sim.stirrer is None
    pygame.event.post(mouse(pygame.MOUSEBUTTONDOWN, (x, y), 3, shift=True))
    app.frame()
    assert app.sim.stirrer.mode == "attract"                           # Shift+right-drag pulls


def test_dim_view_and_tab_switch_between_2d_and_3d():
    k = demo_scene("dam_break", 3)
    assert DEMO_SCENES[k][2]["dim"] == 3
    assert DEMO_SCENES[demo_scene("honey", 3)][1] == "honey_3d"
    with pytest.raises(ValueError, match="3D"):
        demo_scene("fountain", 3)
    app = DemoApp(k, size=(320, 240), view="2d")
    assert app.sim.dim == 3 and app.view == "2d" and app.view3d is None
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_v))
    app.frame()
    assert app.view == "3d"
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_TAB))
    app.frame()
    assert app.sim.dim == 2 and app.view == "2d"


def test_headless_3d_screenshot_from_the_command_line(tmp_path):
    shot = tmp_path / "out3d.png"
    cmd = [sys.executable, "-m", "demo", "--headless", "--scene", "dam_break", "--dim", "3",
           "--frames", "3", "--size", "320x240", "--screenshot", str(shot)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    image = pygame.image.load(str(shot))
    assert image.get_size() == (320, 240)
    bad = subprocess.run([sys.executable, "-m", "demo", "--headless", "--scene", "fountain",
                          "--view", "3d", "--frames", "1"], capture_output=True, text=True,
                         timeout=600)
    assert bad.returncode != 0 and "--view 3d" in bad.stderr


def test_the_3d_view_draws_the_floating_bodies_where_they_are():
    from demo.bodies3d import BODY
    app = DemoApp(demo_scene("crates", dim=3), size=(480, 320))
    assert app.view == "3d" and len(app.sim.bodies) == 4
    app.run(frames=2)
    pixels = pygame.surfarray.array3d(app.screen)
    wood = np.all(np.abs(pixels.astype(int) - BODY) <= 80, axis=2) & (pixels[..., 0] > pixels[..., 2] + 40)
    ball = app.sim.bodies[2]
    x, y, _ = app.view3d.camera.project([ball.position], (480, 320))[0]
    assert wood.sum() > 500 and wood[int(x), int(y)]          # the ball's disc, at the ball


def test_in_the_3d_view_a_body_held_off_its_centre_hangs_from_the_pointer():
    from demo.grab import rotation_matrix
    app = DemoApp(demo_scene("crates_3d"), size=(640, 360))
    app.run(frames=60)
    size, camera = app.screen.get_size(), app.view3d.camera
    x, y, _ = (int(v) for v in camera.project([app.sim.bodies[0].position], size)[0])
    pygame.event.post(mouse(pygame.MOUSEBUTTONDOWN, (x + 12, y)))
    app.frame()
    grab = app.grab
    assert grab.active and np.linalg.norm(grab.local) > 0.1       # off its centre
    gaps = []
    for k in range(1, 121):                                      # lifted, then held for 5/3 s
        if k <= 20:
            pygame.event.post(mouse(pygame.MOUSEMOTION, (x + 12, y - 3 * k)))
        app.frame()
        body = grab.body
        gaps.append(np.linalg.norm(body.position + rotation_matrix(body.angle) @ grab.local
                                   - grab.target))
    # measured: within 1.2 cm, swinging at up to 4.4 rad/s; pulled by its mass alone, as in
    # 2D, the held box spun up to 1e19 rad/s
    assert max(gaps[20:]) < 0.03 and np.linalg.norm(grab.body.angular_velocity) < 20.0


def test_a_ray_enters_a_turned_box_and_a_sphere_where_their_surfaces_are():
    from engine.bodies_3d import rotation_matrix
    from systems.obstacle import BOX, CIRCLE
    box = np.array([-0.2, -0.1, -0.1, 0.2, 0.1, 0.1, 0.0])
    turn = rotation_matrix(np.array([np.cos(np.pi / 8), 0.0, np.sin(np.pi / 8), 0.0]))  # 45° about y
    down = np.array([0.0, -1.0, 0.0])
    # from above: the top face (y = 0.1) wherever the turned box covers the point
    assert ray_entry(BOX, box, np.zeros(3), turn, (0.1, 1.0, -0.1), down) == pytest.approx(0.9)
    # within the bounding sphere (0.245) but off the turned box's corner: a miss
    assert ray_entry(BOX, box, np.zeros(3), turn, (0.2, 1.0, -0.1), down) is None
    along = np.array([1.0, 0.0, 0.0])     # sideways through its middle: the 45° face, at 0.1 √2
    assert ray_entry(BOX, box, np.zeros(3), turn, (-1.0, 0.0, 0.0), along) == pytest.approx(
        1.0 - 0.1 * np.sqrt(2.0))
    assert ray_entry(BOX, box, np.zeros(3), turn, (0.0, 0.0, 0.0), along) == 0.0    # inside
    ball = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    assert ray_entry(CIRCLE, ball, np.ones(3), np.eye(3), (1.0, 3.0, 1.0), down) == pytest.approx(1.7)
    assert ray_entry(CIRCLE, ball, np.ones(3), np.eye(3), (1.0, 3.0, 1.0), -down) is None   # behind


def test_in_the_3d_view_a_left_drag_on_a_body_grabs_it_and_releasing_throws_it():
    app = DemoApp(demo_scene("crates_3d"), size=(640, 360))
    app.run(frames=60)                                    # the bodies land
    size, camera = app.screen.get_size(), app.view3d.camera
    before = {b.id: b.position for b in app.sim.bodies}
    x, y, _ = (int(v) for v in camera.project([app.sim.bodies[0].position], size)[0])
    pygame.event.post(mouse(pygame.MOUSEBUTTONDOWN, (x, y)))
    for k in range(1, 11):        # straight up the screen, 1/6 s (about 0.2 m: short of the lid)
        pygame.event.post(mouse(pygame.MOUSEMOTION, (x, y - 3 * k)))
        app.frame()
    body = app.grab.body                                  # the nearest under the pointer
    assert body is not None and app.view3d.drag == "grab"
    assert np.linalg.norm(app.grab.local) > 0.05          # at the point pressed, not the centre
    assert app.sim.stirrer is None and camera.yaw == camera.home[2]    # held: no stir, no turn
    assert body.position[1] > before[body.id][1] + 0.1    # lifted
    pygame.event.post(mouse(pygame.MOUSEBUTTONUP, (x, y - 30)))
    app.frame()
    assert not app.grab.active
    assert body.velocity[1] > 0.5                         # it flies on, thrown upwards
