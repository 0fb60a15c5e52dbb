"""Metaball renderer: pixel checks on headless surfaces."""
import numpy as np
import pygame
import pytest

from demo.render import FOAM, Camera, MetaballRenderer

BG = (10, 10, 10)


pytestmark = pytest.mark.usefixtures("pygame_display")


def block(lo, hi, spacing):
    xs = np.arange(lo[0] + spacing / 2, hi[0], spacing)
    ys = np.arange(lo[1] + spacing / 2, hi[1], spacing)
    return np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)


def render(positions, velocities, size=(400, 300), spacing=0.05, tank=False):
    surface = pygame.Surface(size, depth=32)
    surface.fill(BG)
    camera = Camera.fit((0.0, 0.0), (2.0, 1.5), size, margin=0)
    container = camera.rect((0.0, 0.0), (2.0, 1.5)) if tank else None
    MetaballRenderer().draw(surface, positions, velocities, camera, spacing, container)
    return surface, camera


def water_mask(surface):
    rgb = pygame.surfarray.array3d(surface)          # (w, h, 3)
    return np.any(rgb != BG, axis=2)


def components(mask):
    """Number of 4-connected regions of True pixels (flood fill)."""
    seen = np.zeros_like(mask)
    count = 0
    w, h = mask.shape
    for x0, y0 in zip(*np.nonzero(mask)):
        if seen[x0, y0]:
            continue
        count += 1
        stack = [(x0, y0)]
        seen[x0, y0] = True
        while stack:
            x, y = stack.pop()
            for a, b in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if 0 <= a < w and 0 <= b < h and mask[a, b] and not seen[a, b]:
                    seen[a, b] = True
                    stack.append((a, b))
    return count


@pytest.mark.parametrize("spacing", [0.05, 0.02])
def test_a_block_is_one_connected_body_with_no_holes_and_nothing_outside(spacing):
    lo, hi = (0.5, 0.3), (1.4, 0.9)
    pts = block(lo, hi, spacing)
    surface, camera = render(pts, np.zeros_like(pts), spacing=spacing)
    mask = water_mask(surface)
    assert components(mask) == 1
    rect = camera.rect(lo, hi)
    s_px = int(np.ceil(spacing * camera.scale))
    inner = rect.inflate(-2 * s_px, -2 * s_px)                            # corners are rounded
    assert mask[inner.left:inner.right, inner.top:inner.bottom].all()      # no holes
    reach = int(np.ceil(spacing * camera.scale)) + 2                       # outline within a spacing
    outer = rect.inflate(2 * reach, 2 * reach)
    outside = mask.copy()
    outside[outer.left:outer.right, outer.top:outer.bottom] = False
    assert not outside.any()
    rgb = pygame.surfarray.array3d(surface)
    assert np.all(rgb[~mask] == BG)                                         # background elsewhere


def test_fast_particles_get_the_foam_colour():
    pts = block((0.5, 0.3), (1.4, 0.9), 0.05)
    still, camera = render(pts, np.zeros_like(pts))
    fast, _ = render(pts, np.tile([20.0, 0.0], (len(pts), 1)))
    centre = camera.to_screen([[0.95, 0.6]])[0].astype(int)
    foam = np.array(fast.get_at(tuple(centre))[:3])
    water = np.array(still.get_at(tuple(centre))[:3])
    assert np.abs(foam - FOAM).max() <= 3
    assert np.abs(water - FOAM).max() > 60


def test_deeper_water_is_darker_and_walls_are_not_air():
    """A pool filling a tank: dark at the bottom (the floor and walls are solid), light at the
    surface; a free-standing thin column stays light all the way down."""
    pool = block((0.0, 0.0), (2.0, 1.0), 0.05)
    surface, camera = render(pool, np.zeros_like(pool), tank=True)
    colour = lambda x, y: np.array(surface.get_at(tuple(camera.to_screen([[x, y]])[0].astype(int)))[:3])  # noqa: E731
    assert colour(1.0, 0.03).sum() < colour(1.0, 0.97).sum() - 150
    assert colour(0.02, 0.1).sum() < colour(1.0, 0.97).sum() - 150
    sheet = block((1.0, 0.0), (1.1, 1.4), 0.05)
    surface, camera = render(sheet, np.zeros_like(sheet), tank=True)
    assert colour(1.05, 0.2).sum() > colour(1.05, 1.35).sum() - 60


def test_camera_round_trips_and_fits_the_domain():
    camera = Camera.fit((0.0, 0.0), (4.0, 3.0), (1280, 720), margin=10, top=40)
    rect = camera.rect((0.0, 0.0), (4.0, 3.0))
    assert rect.top >= 40 and rect.bottom <= 720 and rect.left >= 0 and rect.right <= 1280
    np.testing.assert_allclose(camera.to_world(*camera.to_screen([[1.5, 2.5]])[0]), [1.5, 2.5])


@pytest.mark.parametrize("depth", [16, 24, 32])
def test_empty_input_leaves_the_background_and_a_block_colours_its_place_in_any_format(depth):
    """On a 16-, 24- or 32-bit surface (the first two drawn through a 32-bit copy): no
    particles change no pixel, before or after a draw with particles (nothing left over from
    it); a block of particles colours every pixel inside its outline and none a spacing and a
    field cell beyond it."""
    size = (200, 150)
    surface = pygame.Surface(size, depth=depth)
    surface.fill(BG)
    background = pygame.surfarray.array3d(surface)
    camera = Camera.fit((0.0, 0.0), (2.0, 1.5), size, margin=0)
    renderer = MetaballRenderer()
    nothing = np.zeros((0, 2))
    renderer.draw(surface, nothing, nothing, camera, 0.05)
    assert np.array_equal(pygame.surfarray.array3d(surface), background)
    lo, hi = (0.5, 0.3), (1.4, 0.9)
    pts = block(lo, hi, 0.05)
    renderer.draw(surface, pts, np.zeros_like(pts), camera, 0.05)
    drawn = np.any(pygame.surfarray.array3d(surface) != background, axis=2)
    rect = camera.rect(lo, hi)
    s_px = int(np.ceil(0.05 * camera.scale))
    inner = rect.inflate(-2 * s_px, -2 * s_px)                  # corners are rounded
    assert drawn[inner.left:inner.right, inner.top:inner.bottom].all()
    reach = s_px + renderer.cell + 2
    outer = rect.inflate(2 * reach, 2 * reach)
    drawn[outer.left:outer.right, outer.top:outer.bottom] = False
    assert not drawn.any()
    surface.fill(BG)
    renderer.draw(surface, nothing, nothing, camera, 0.05)
    assert np.array_equal(pygame.surfarray.array3d(surface), background)


def field_at_pixels(renderer, camera, positions, spacing, size):
    """The splat field of the renderer evaluated exactly at every pixel centre (w, h)."""
    cell = renderer.cell
    s_px = spacing * camera.scale
    radius = max(renderer.radius * s_px / cell, 1.5)
    weight = (s_px / cell) ** 2 / (np.pi * radius * radius / 3.0)
    centres = camera.to_screen(positions) / cell - 0.5
    fx = (np.arange(size[0]) + 0.5) / cell - 0.5
    fy = (np.arange(size[1]) + 0.5) / cell - 0.5
    field = np.zeros(size)
    for px, py in centres:
        q = 1.0 - ((fx[:, None] - px) ** 2 + (fy[None, :] - py) ** 2) / radius ** 2
        field += weight * np.where(q > 0.0, q * q, 0.0)
    return field


def test_zoomed_in_the_outline_follows_the_field_without_steps_at_its_cells():
    """A disc of particles seen close (18 px a spacing, 4.5 cells): the outline is the exact
    field's iso-line to within the pixels it crosses, not a polygon of cell-sized facets."""
    s = 0.05
    g = np.arange(-0.3, 0.3 + 1e-9, s)
    pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < 0.28] + [0.5, 0.4]
    size = (400, 300)
    surface = pygame.Surface(size, depth=32)
    surface.fill(BG)
    camera = Camera.fit((0.0, 0.0), (1.0, 0.8), size, margin=0)
    renderer = MetaballRenderer()
    renderer.draw(surface, pts, np.zeros_like(pts), camera, s)
    exact = field_at_pixels(renderer, camera, pts, s, size) > renderer.threshold
    outline = (exact != np.roll(exact, 1, 0)).sum() + (exact != np.roll(exact, 1, 1)).sum()
    assert (water_mask(surface) != exact).sum() <= 0.05 * outline     # bilinear: 0.1


def test_the_depth_tint_has_no_vertical_bands():
    """A pool whose surface rises gently (8 cm a metre, crossing a field row every 12 cells):
    the distance to the surface grows smoothly along a row, not in steps of a cell where the
    surface crosses a row (those were the bands), and the colour along a line parallel to the
    surface stays the same."""
    pts = block((0.0, 0.0), (2.0, 1.0), 0.05)
    pts[:, 1] *= 1.0 + 0.08 * pts[:, 0]
    renderer = MetaballRenderer()
    surface = pygame.Surface((400, 300), depth=32)
    surface.fill(BG)
    camera = Camera.fit((0.0, 0.0), (2.0, 1.5), (400, 300), margin=0)
    renderer.draw(surface, pts, np.zeros_like(pts), camera, 0.05, camera.rect((0.0, 0.0), (2.0, 1.5)))
    depth = renderer._depth[1]
    for row in (50, 60):                                  # cells, well below the surface
        assert np.abs(np.diff(depth[row, 5:95])).max() < 0.2     # the slope: 0.08 a cell
    rgb = pygame.surfarray.array3d(surface).astype(np.float64).sum(axis=2)
    xs = np.arange(20, 380)
    line = np.stack([xs / camera.scale, 1.0 + 0.08 * xs / camera.scale - 0.5], axis=1)
    colour = rgb[xs, camera.to_screen(line)[:, 1].astype(int)]
    assert colour.max() - colour.min() <= 6
