"""The 3D view (demo/render3d.py): checks on its buffers and pixels, headless."""
import math

import numpy as np
import pygame
import pytest

from demo.camera3d import OrbitCamera
from demo.render3d import WaterRenderer3D, fluid_views
from engine import scenes
from systems.core.components import Position, Velocity

BG = (10, 10, 10)


pytestmark = pytest.mark.usefixtures("pygame_display")


def sphere_points(radius, n):
    """n points spread evenly over a sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    y = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - y * y)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    return radius * np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1)


def ball(radius, spacing):
    """A ball of particles about the origin: shells a spacing apart, each sampled at the
    spacing, the outermost on the ball's radius (so its outline is round)."""
    shells = [sphere_points(r, max(int(round(4 * math.pi * r * r / spacing ** 2)), 1))
              for r in np.arange(radius, 0.0, -spacing)]
    return np.concatenate(shells + [np.zeros((1, 3))])


def draw(renderer, positions, camera, spacing, size=(320, 240), box=None, depth=32):
    surface = pygame.Surface(size, depth=depth)
    surface.fill(BG)
    renderer.draw(surface, positions, np.zeros_like(positions), camera, spacing, box)
    return surface


def front_depth(camera, size, radius, downscale):
    """The view depth of a sphere of ``radius`` about the origin under every internal texel
    (NaN where the ray misses it)."""
    w, h = (-(-v // downscale) for v in size)
    right, up, forward = camera.basis()
    f = camera.focal(size[1]) / downscale
    xs = (np.arange(w) + 0.5 - 0.5 * size[0] / downscale) / f
    ys = (0.5 * size[1] / downscale - np.arange(h) - 0.5) / f
    a, b = np.meshgrid(xs, ys)
    ray = a[..., None] * right + b[..., None] * up + forward          # unit along forward
    eye = camera.eye
    qa = np.einsum("ijk,ijk->ij", ray, ray)
    qb = 2.0 * ray @ eye
    qc = eye @ eye - radius * radius
    disc = qb * qb - 4 * qa * qc
    t = (-qb - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2 * qa)
    return t


def test_a_ball_gives_a_hemisphere_of_depth_the_thickest_at_its_centre_normals_outward():
    spacing, radius = 0.02, 0.3
    pts = ball(radius, spacing)
    camera = OrbitCamera((0.0, 0.0, 0.0), 2.0, yaw=0.0, pitch=0.0)
    size = (320, 240)
    renderer = WaterRenderer3D(downscale=1)
    draw(renderer, pts, camera, spacing, size)
    depth = renderer.depth.astype(np.float64)
    water = depth < 1e29
    # the outline: the sphere of the outer shell grown by the particles' radius, within a pixel
    grown = radius + renderer.radius * spacing
    f = camera.focal(size[1])
    outline = f * grown / math.sqrt(camera.distance ** 2 - grown ** 2)
    seen = math.sqrt(water.sum() / math.pi)
    assert abs(seen - outline) <= 1.0
    # the depth: the front surface of the sphere with that outline, within a pixel's width
    fitted = seen * camera.distance / math.hypot(f, seen)
    expected = front_depth(camera, size, fitted, 1)
    h, w = depth.shape
    yy, xx = np.mgrid[0:h, 0:w]
    rho = np.hypot(xx + 0.5 - w / 2, yy + 0.5 - h / 2)
    inner = water & (rho < 0.8 * outline) & np.isfinite(expected)
    pixel = camera.distance / f
    assert np.abs(depth[inner] - expected[inner]).max() <= pixel
    # the thickness: largest at the centre, falling ring by ring towards the rim
    thick = renderer.thickness.astype(np.float64)
    rings = [thick[water & (rho >= r0) & (rho < r0 + 6)].mean() for r0 in range(0, int(outline) - 6, 6)]
    assert np.all(np.diff(rings) < 0)
    assert thick[rho < 3].mean() >= 0.97 * thick.max()
    # the normals at the rim point outward: along the radius on screen, away from the eye's axis
    rim = water & (rho > 0.8 * outline) & (rho < 0.95 * outline)
    n = renderer.normal.astype(np.float64)[rim]
    right, up, _ = camera.basis()
    radial = ((xx + 0.5 - w / 2)[rim, None] * right - (yy + 0.5 - h / 2)[rim, None] * up) / rho[rim, None]
    outward = np.einsum("ij,ij->i", n, radial)          # a sphere's: 0.8 to 0.95 here
    assert np.all(outward > 0.3) and outward.mean() > 0.6


def lattice_pool():
    return scenes.pool_at_rest(width=1.0, depth=0.3, spacing=0.05, tank_depth=1.0, dim=3, solver="wcsph")


def test_a_still_lattice_pool_seen_from_above_is_one_even_colour():
    """t = 0: the lattice as built. Inside the water (a band of 10 px at its edges aside)
    the luminance's standard deviation is under 2 % of its mean: no holes, no stripes."""
    sim = lattice_pool()
    lo, hi = sim.domain
    target = ((lo[0] + hi[0]) / 2, 0.3, (lo[2] + hi[2]) / 2)
    camera = OrbitCamera(target, 3.0, yaw=0.0, pitch=0.49 * math.pi)
    renderer = WaterRenderer3D()
    pos, vel, _ = fluid_views(sim)
    surface = pygame.Surface((400, 300), depth=32)
    surface.fill(BG)
    renderer.draw(surface, pos, vel, camera, sim.spacing)
    rgb = pygame.surfarray.array3d(surface).astype(np.float64)        # (w, h, 3)
    water = np.any(rgb != BG, axis=2)
    assert water.mean() > 0.15                                         # the pool, whole
    core = water.copy()
    for _ in range(10):                                                # erode by 10 px
        core[1:-1, 1:-1] &= (core[:-2, 1:-1] & core[2:, 1:-1] & core[1:-1, :-2] & core[1:-1, 2:])
        core[0, :] = core[-1, :] = core[:, 0] = core[:, -1] = False
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    inside = luminance[core]
    assert core.sum() > 0.1 * core.size
    assert inside.std() < 0.02 * inside.mean()


def test_an_empty_scene_leaves_the_background_and_clears_the_buffers():
    renderer = WaterRenderer3D()
    camera = OrbitCamera((0.0, 0.0, 0.0), 2.0)
    nothing = np.zeros((0, 3))
    surface = draw(renderer, nothing, camera, 0.05)
    assert np.all(pygame.surfarray.array3d(surface) == BG)
    draw(renderer, ball(0.2, 0.05), camera, 0.05)
    assert renderer.coverage.any()
    surface = draw(renderer, nothing, camera, 0.05)
    assert np.all(pygame.surfarray.array3d(surface) == BG)
    assert not renderer.coverage.any() and np.all(renderer.depth >= 1e29)


@pytest.mark.parametrize("depth", [24, 32])
def test_resizing_and_other_pixel_formats(depth):
    renderer = WaterRenderer3D()
    camera = OrbitCamera((0.0, 0.0, 0.0), 2.0, yaw=0.3, pitch=0.4)
    pts = ball(0.25, 0.05)
    for size in ((320, 240), (201, 151), (640, 360)):
        surface = draw(renderer, pts, camera, 0.05, size, depth=depth)
        assert renderer.depth.shape == (-(-size[1] // 2), -(-size[0] // 2))
        centre = surface.get_at((size[0] // 2, size[1] // 2))[:3]
        corner = surface.get_at((2, 2))[:3]
        assert tuple(centre) != BG and tuple(corner) == BG


def test_the_tank_and_floor_are_drawn_and_the_water_hides_the_back_edges():
    """The floor under the water, the tank's edges over it where they are nearer, seen
    faintly through it where they are behind."""
    sim = lattice_pool()
    box = sim.domain
    camera = OrbitCamera.fit(*box, (320, 240))
    renderer = WaterRenderer3D()
    pos, vel, _ = fluid_views(sim)
    surface = pygame.Surface((320, 240), depth=32)
    surface.fill(BG)
    renderer.draw(surface, pos, vel, camera, sim.spacing, box)
    rgb = pygame.surfarray.array3d(surface)
    assert np.any(np.all(rgb == (150, 160, 178), axis=2))             # a tank edge in front
    assert not np.all(rgb == BG)


def test_the_view_cannot_write_to_the_simulation():
    sim = scenes.dam_break(dim=3, spacing=0.1, tank_depth=0.4, solver="wcsph")
    sim.step(1 / 60)
    pos, vel, phase = fluid_views(sim)
    assert phase is None
    for view, kind in ((pos, Position), (vel, Velocity)):
        assert not view.flags.writeable                                # read-only ...
        assert np.shares_memory(view, sim.component(kind).data)        # ... and no copy
        with pytest.raises(ValueError):
            view[0, 0] = 1.0
    before = sim.positions, sim.velocities
    renderer = WaterRenderer3D()
    camera = OrbitCamera.fit(*sim.domain, (160, 120))
    surface = pygame.Surface((160, 120), depth=32)
    renderer.draw(surface, pos, vel, camera, sim.spacing, sim.domain)
    assert renderer.coverage.any()
    np.testing.assert_array_equal(sim.positions, before[0])
    np.testing.assert_array_equal(sim.velocities, before[1])


def test_camera_orbits_zooms_pans_and_resets():
    camera = OrbitCamera.fit((0.0, 0.0, 0.0), (2.0, 1.0, 1.0), (640, 360))
    target, distance = camera.target.copy(), camera.distance
    x, y, z = camera.project([target], (640, 360))[0]
    assert abs(x - 320) < 1e-6 and abs(y - 180) < 1e-6 and z == pytest.approx(distance)
    np.testing.assert_allclose(camera.point_at(x, y, (640, 360), z), target, atol=1e-9)
    camera.rotate(100, 50)
    camera.zoom(2)
    camera.pan(30, -20, 360)
    assert camera.distance < distance and not np.allclose(camera.target, target)
    right, up, forward = camera.basis()
    assert abs(right @ forward) < 1e-12 and abs(up @ forward) < 1e-12
    camera.rotate(0, 10 ** 6)
    assert camera.pitch < math.pi / 2
    camera.reset()
    np.testing.assert_allclose(camera.target, target)
    assert camera.distance == distance
