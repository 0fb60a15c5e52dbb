"""A 3D view of the water for pygame, on the CPU: screen-space fluid rendering (Simon Green,
GDC 2010; van der Laan, Green & Sainz, I3D 2009) into any ``pygame.Surface``, with numba.

Passes per frame (demo/kernels3d.py), at an internal resolution of the window's size divided
by ``downscale`` (2: 640×360 for a 1280×720 window):

  1. ``splat``: project the particles, sort them into bands of rows (one thread a band, so
     no two threads write one texel), and splat each as a sphere of radius ``radius``
     spacings: its front surface into a depth buffer (the nearest wins), its chord
     additively into a thickness buffer (m), chord × speed into a speed buffer;
  2. ``smooth``: the narrow-range filter of Truong & Yuksel (2018) on the depth, as 1D passes
     along rows then columns (Gaussian over ``smoothing`` spacings, taps from another layer
     left out), so the surface is one body and not a heap of balls; the thickness gets the
     same Gaussian;
  3. ``shade``: normals rebuilt from the smoothed depth (at an edge, the smaller of the forward
     and backward differences), then Fresnel (Schlick) reflection of a sky gradient over the
     floor seen through the water, bent by the normal and absorbed by thickness per channel
     (Beer–Lambert: shallow water light, deep water dark blue-green), a specular highlight,
     foam where the water is fast (the 2D renderer's 3.5 m/s);
  4. ``composite``: bilinear upscale into the window, weighted by coverage (premultiplied,
     so edges fade into the background by a window pixel or two and no empty texel's colour
     bleeds in); pixels the water does not cover are left as they were;
  5. ``lines``: the tank's edges, depth-tested against the water (behind it they show through
     faintly). The floor is a plane reaching past the tank, drawn before the water (under
     it when the eye is above the floor, over it when below), with a grid every ``grid`` m.

``timings`` holds the ms of each pass of the last draw. The renderer reads the simulation's
arrays through read-only views (``fluid_views``) and never writes to them.
"""
import math
import time

import numba
import numpy as np
import pygame

from systems.core.components import Phase, Position, Velocity

from . import kernels3d as k3
from .camera3d import NEAR, OrbitCamera, box_edges, clip_near, clip_polygon_near, floor_grid

__all__ = ["OrbitCamera", "WaterRenderer3D", "fluid_views", "WATER", "HONEY"]

# absorption per metre (r, g, b), in-scattered (deep) colour and the haze of shallow water
WATER = dict(absorb=(3.2, 1.1, 0.75), scatter=(8.0, 70.0, 96.0), shallow=(140.0, 210.0, 225.0))
HONEY = dict(absorb=(0.9, 2.4, 7.0), scatter=(150.0, 80.0, 10.0), shallow=(250.0, 200.0, 90.0))
SKY = dict(horizon=(196.0, 214.0, 228.0), zenith=(70.0, 118.0, 186.0), ground=(46.0, 52.0, 62.0))
FLOOR = (58, 64, 76)
GRID = (78, 86, 100)
TANK = (150, 160, 178)
BAND = 8                        # rows per band of the splat
MAX_SMOOTH_PX = 24              # widest filter radius in internal pixels


def fluid_views(sim):
    """(positions, velocities, phase or None) of ``sim``'s live particles: read-only views of
    the simulation's own arrays, no copies."""
    n = sim.count
    out = []
    for kind in (Position, Velocity):
        view = sim.component(kind).data[:n].view()
        view.flags.writeable = False
        out.append(view)
    phase = sim.components_of(Phase)
    if phase is not None:
        phase = phase.data[:n].view()
        phase.flags.writeable = False
    return out[0], out[1], phase


def _read_only(array):
    view = array.view()
    view.flags.writeable = False
    return view


class WaterRenderer3D:
    """Draws particles as a body of water seen through an ``OrbitCamera``.

    ``downscale``: window pixels per internal pixel (2). ``radius``: sphere radius in
    particle spacings (0.75). ``smoothing``: the filter's radius in spacings (2.25: a
    Gaussian of σ = 0.75 spacings, cut at 3σ, which leaves nothing of the lattice's bumps);
    ``smooth_passes``: row+column pairs (1). ``colours``: WATER or HONEY (a dict with
    ``absorb`` per metre and ``scatter`` RGB), ``second``: a second material's.
    ``foam_speed``: (start, full) m/s. ``grid``: floor grid step (m; 0 for none).
    ``haze``: how far what is seen through the water turns to the ``shallow`` colour (0.35).
    """

    def __init__(self, downscale=2, radius=0.75, smoothing=2.25, smooth_passes=1,
                 colours=WATER, second=HONEY, foam_speed=(3.5, 8.0), refraction=6.0,
                 grid=0.5, haze=0.35):
        self.downscale = max(int(downscale), 1)
        self.radius, self.smoothing = float(radius), float(smoothing)
        self.smooth_passes = max(int(smooth_passes), 0)
        self.grid = float(grid)
        lo, hi = (float(v) for v in foam_speed)
        light = np.array([-0.35, 0.85, 0.4])
        light /= np.linalg.norm(light)
        self.look = np.array([*colours["absorb"], *second["absorb"], *colours["scatter"],
                              *second["scatter"], *SKY["horizon"], *SKY["zenith"],
                              *SKY["ground"], *light, lo, 1.0 / max(hi - lo, 1e-9),
                              float(refraction), 0.02, 400.0, 0.8, *colours["shallow"],
                              *second["shallow"], float(haze)], np.float64)
        sigma = np.arange(MAX_SMOOTH_PX + 1) / 3.0    # cut at 3σ: no ripple from the cut
        k = np.arange(MAX_SMOOTH_PX + 1)
        self._table = np.exp(-0.5 * (k[None, :] / np.maximum(sigma[:, None], 1e-9)) ** 2)
        self._size = None
        self._no_phase = _read_only(np.zeros(0, np.int32))
        self.timings = {}
        self.depth = None               # the smoothed depth of the last draw (internal)
        self.normal = None              # its world normals (rows, columns, 3)

    # --- buffers -------------------------------------------------------------------------
    def _buffers(self, size):
        w, h = size
        inner = (-(-w // self.downscale), -(-h // self.downscale))
        if self._size != inner:
            tw, th = inner
            f = np.float32
            self._raw = np.full((th, tw), k3.EMPTY, f)
            self._thick, self._speed, self._other = (np.zeros((th, tw), f) for _ in range(3))
            self._tmp, self._tmp_t = np.zeros((th, tw), f), np.zeros((th, tw), f)
            self.depth = np.full((th, tw), k3.EMPTY, f)
            self._smooth_t = np.zeros((th, tw), f)
            self._colour = np.zeros((th, tw, 3), f)
            self.normal = np.zeros((th, tw, 3), f)
            self._alpha = np.zeros((th, tw), f)
            self._spans = np.zeros((th, 2), np.int64)
            self._starts = np.zeros(-(-th // BAND) + 1, np.int64)
            self._size = inner
        return self._size

    def _particles(self, n):
        if getattr(self, "_sx", None) is None or len(self._sx) < n:
            cap = max(n, 16) * 5 // 4
            self._sx, self._sy, self._sz, self._sr, self._sv = (np.zeros(cap) for _ in range(5))
        return self._sx[:n], self._sy[:n], self._sz[:n], self._sr[:n], self._sv[:n]

    # --- drawing -------------------------------------------------------------------------
    def draw(self, surface, positions, velocities, camera, spacing, box=None, phase=None):
        """Draw the floor and tank of ``box`` ((lo, hi), or None for neither) and the water
        of ``positions`` and ``velocities`` ((N, 3), read only) into ``surface``; ``phase``
        ((N,) ints, optional): particles of material ≠ 0 take the ``second`` colours."""
        if surface.get_bitsize() != 32:
            canvas = surface.convert(32)
            self.draw(canvas, positions, velocities, camera, spacing, box, phase)
            surface.blit(canvas, (0, 0))
            return
        times = {}
        t0 = time.perf_counter()
        size = surface.get_size()
        tw, th = self._buffers(size)
        d = self.downscale
        eye_above = box is None or camera.eye[1] >= box[0][1]
        if box is not None and eye_above:
            self._floor(surface, camera, box)
        times["floor"] = 1e3 * (time.perf_counter() - t0)
        inner_cam = camera.params(size)             # the window's camera, in texels
        inner_cam[12:15] /= d
        n = len(positions)
        radius = self.radius * spacing
        if n:
            t = time.perf_counter()
            sx, sy, sz, sr, sv = self._particles(n)
            k3.project(positions, velocities, inner_cam, radius, NEAR, sx, sy, sz, sr, sv)
            order = k3.bucket(sx, sy, sr, float(tw), float(BAND), self._starts)
            has_phase = phase is not None and len(phase) == n
            k3.splat(sx, sy, sz, sr, sv, phase if has_phase else self._no_phase, has_phase,
                     radius, BAND, self._starts, order, self._raw, self._thick, self._speed,
                     self._other, numba.get_num_threads())
            times["splat"] = 1e3 * (time.perf_counter() - t)
            t = time.perf_counter()
            reach = self.smoothing * spacing * inner_cam[12]
            src, src_t = self._raw, self._thick
            for _ in range(self.smooth_passes):
                k3.smooth(src, self._tmp, src_t, self._tmp_t, False, reach, 2.0 * radius,
                          self._table)
                k3.smooth(self._tmp, self.depth, self._tmp_t, self._smooth_t, True, reach,
                          2.0 * radius, self._table)
                src, src_t = self.depth, self._smooth_t
            if self.smooth_passes == 0:
                self.depth[:] = self._raw
                self._smooth_t[:] = self._thick
            times["smooth"] = 1e3 * (time.perf_counter() - t)
            t = time.perf_counter()
            shifts = np.array(surface.get_shifts()[:3], np.int64)
            amask = int(surface.get_masks()[3])
            pixels = pygame.surfarray.pixels2d(surface)
            try:
                k3.shade(self.depth, self._smooth_t, self._speed, self._thick, self._other,
                         inner_cam, pixels, float(d), shifts, self.look, self._colour,
                         self._alpha, self.normal)
                times["shade"] = 1e3 * (time.perf_counter() - t)
                t = time.perf_counter()
                k3.composite(self._colour, self._alpha, float(d), pixels, shifts, amask,
                             self._spans)
                times["composite"] = 1e3 * (time.perf_counter() - t)
            finally:
                del pixels
        else:
            self.depth[:] = k3.EMPTY
            self._smooth_t[:] = 0.0
            self._alpha[:] = 0.0
        t = time.perf_counter()
        if box is not None:
            if not eye_above:
                self._floor(surface, camera, box)
            self._lines(surface, camera, box_edges(*box), TANK, 0.3)
        times["lines"] = 1e3 * (time.perf_counter() - t)
        times["total"] = 1e3 * (time.perf_counter() - t0)
        self.timings = times

    def _floor(self, surface, camera, box):
        lo, hi = (np.asarray(v, np.float64) for v in box)
        y = lo[1]
        margin = 0.35 * max(hi[0] - lo[0], hi[2] - lo[2])      # the floor reaches past the tank
        lo = lo - [margin, 0.0, margin]
        hi = hi + [margin, 0.0, margin]
        quad = [np.array(p) for p in ((lo[0], y, lo[2]), (hi[0], y, lo[2]),
                                      (hi[0], y, hi[2]), (lo[0], y, hi[2]))]
        right, up, forward = camera.basis()
        quad = clip_polygon_near(quad, camera.eye, forward)
        size = surface.get_size()
        if len(quad) >= 3:
            pts = camera.project(np.array(quad), size)[:, :2]
            pts = np.clip(pts, -4 * size[0], 5 * size[0])
            pygame.draw.polygon(surface, FLOOR, pts.tolist())
        if self.grid > 0:
            self._lines(surface, camera, floor_grid(lo, hi, self.grid), GRID, 1.0, test=False)

    def _lines(self, surface, camera, segments, colour, through, test=True):
        """Draw the world segments, cut at the near plane, depth-tested against the water."""
        eye, forward = camera.eye, camera.basis()[2]
        kept = [c for c in (clip_near(a, b, eye, forward) for a, b in segments) if c is not None]
        if not kept:
            return
        segs = np.array(kept, np.float64).reshape(-1, 2, 3)
        rgb = np.tile(np.array(colour, np.float64), (len(segs), 1))
        depth = self.depth if test else np.full((1, 1), k3.EMPTY, np.float32)
        cam = camera.params(surface.get_size())
        shifts = np.array(surface.get_shifts()[:3], np.int64)
        pixels = pygame.surfarray.pixels2d(surface)
        try:
            k3.lines(segs, rgb, cam, depth, float(self.downscale) if test else 1e9, pixels,
                     shifts, int(surface.get_masks()[3]), through)
        finally:
            del pixels

    # --- reading back --------------------------------------------------------------------
    thickness = property(lambda self: self._smooth_t,
                         doc="The smoothed thickness (m) of the last draw (internal).")
    coverage = property(lambda self: self._alpha, doc="1 where the last draw had water.")

    def depth_at(self, x, y):
        """The smoothed water depth (view depth, m) under window pixel (x, y) in the last
        draw, or None where there was no water."""
        if self.depth is None:
            return None
        th, tw = self.depth.shape
        i, j = int(y) // self.downscale, int(x) // self.downscale
        if not (0 <= i < th and 0 <= j < tw):
            return None
        z = float(self.depth[i, j])
        return z if z < k3.SOLID else None

    def report(self):
        """The last draw's pass times as one line, e.g. for a HUD."""
        return "  ".join(f"{k} {v:.2f}" for k, v in self.timings.items())


def fit_camera(box, size):
    """An OrbitCamera on the box (lo, hi) from the front, a little to the right and above."""
    return OrbitCamera.fit(box[0], box[1], size)


def stir_point(camera, renderer, x, y, size, depth=None):
    """The world point under window pixel (x, y): at the water's depth there (or ``depth``,
    or the target's depth where there is no water); returns (point, depth used)."""
    if depth is None:
        depth = renderer.depth_at(x, y)
    if depth is None:
        depth = camera.distance
    return camera.point_at(x, y, size, depth), depth


def pixel_size(camera, depth, height):
    """Metres a window pixel spans at view depth ``depth``."""
    return depth / camera.focal(height) if depth > 0 else math.inf
