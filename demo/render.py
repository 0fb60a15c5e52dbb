"""Metaball water for pygame: particles → a smooth, continuous body of water on any Surface.

Pipeline per frame (numba, no Python loop over particles or pixels):
  1. splat every particle into a coarse scalar field (one cell per ``cell`` pixels) with the
     weight (1 − d²/R²)², each thread into a private copy (no races), then sum the copies;
     the speed field is splatted alongside, weighted the same way;
  2. per screen pixel, sample the field bilinearly and threshold it: a crisp, smooth outline;
     within EDGE_BAND of the threshold the field is sampled bicubically (Catmull-Rom) instead,
     so the outline has no kinks at the field's cells when zoomed in;
  3. shade through a colour lookup table: depth below the free surface (the distance to the
     nearest air, a chamfer distance transform on the field's cells seeded with the sub-cell
     distance to the iso-line, so it is continuous along the surface, walls counting as
     solid) tints from light to deep blue, so a thin sheet stays light and a deep pool goes
     dark; the first pixels under an upward-facing surface form a bright rim; fast water
     turns to foam.
Pixels outside the water are left as they were, so the game's background shows.

The renderer only reads positions and velocities (pymunk's pygame_util pattern): it never
touches the simulation. 3D bodies are drawn as a side view (x, y).
"""
import math

import numba
import numpy as np
import pygame

from systems.core.parallel import parallel_kernel

SURFACE = (120, 205, 240)     # colour just under the free surface
DEEP = (12, 48, 118)          # colour at DEPTH_PX below it
RIM = (215, 245, 255)         # the bright line at the surface
FOAM = (240, 248, 255)        # fast water
DEPTH_PX = 160
RIM_PX = 2
FOAM_LEVELS = 32
HONEY = ((246, 190, 70), (150, 82, 10))      # a second material's (surface, deep) colours
EDGE_BAND = 0.25              # bicubic outline where |bilinear field − threshold| < this × threshold


class Camera:
    """World (metres, y up) → screen (pixels, y down): ``screen = offset + scale·(x, −y)``."""

    def __init__(self, scale, offset_x, offset_y):
        self.scale, self.offset_x, self.offset_y = float(scale), float(offset_x), float(offset_y)

    @classmethod
    def fit(cls, lo, hi, size, margin=12, top=0):
        """The camera that shows the box [lo, hi] (first two axes) as large as fits in a
        window of ``size`` pixels, ``margin`` pixels clear on every side and ``top`` pixels
        reserved above it (for a HUD)."""
        w, h = size
        span_x, span_y = float(hi[0] - lo[0]), float(hi[1] - lo[1])
        scale = max(min((w - 2 * margin) / span_x, (h - top - 2 * margin) / span_y), 1e-6)
        offset_x = (w - scale * span_x) / 2 - scale * lo[0]
        offset_y = top + (h - top - scale * span_y) / 2 + scale * hi[1]
        return cls(scale, offset_x, offset_y)

    def to_screen(self, points):
        """(N, ≥2) world points → (N, 2) float pixel coordinates."""
        p = np.asarray(points, np.float64)
        return np.stack([self.offset_x + self.scale * p[:, 0],
                         self.offset_y - self.scale * p[:, 1]], axis=1)

    def to_world(self, x, y):
        return np.array([(x - self.offset_x) / self.scale, (self.offset_y - y) / self.scale])

    def rect(self, lo, hi):
        """The pygame.Rect covering the box [lo, hi] on screen."""
        (x0, y0), (x1, y1) = self.to_screen([[lo[0], hi[1]], [hi[0], lo[1]]])
        return pygame.Rect(round(x0), round(y0), round(x1 - x0), round(y1 - y0))


def _mix(a, b, t):
    return tuple(int(round(a[k] + (b[k] - a[k]) * t)) for k in range(3))


class MetaballRenderer:
    """Draws particles as water into any pygame.Surface.

    ``cell``: pixels per field cell (4: a 320×180 field at 1280×720). ``radius``: splat radius
    in particle spacings (2). ``threshold``: iso level, in units of the field inside resting
    water (0.5). ``foam_speed``: (start, full) speeds in m/s where foam begins and saturates.
    ``colours``: (just under the surface, deep) RGB; water's by default, HONEY for honey.
    """

    def __init__(self, cell=4, radius=2.0, threshold=0.5, foam_speed=(3.5, 8.0),
                 colours=(SURFACE, DEEP)):
        self.cell, self.radius, self.threshold = int(cell), float(radius), float(threshold)
        self.foam_speed = tuple(float(v) for v in foam_speed)
        self.colours = tuple(tuple(int(v) for v in c) for c in colours)
        self._luts = {}
        self._field = self._run = None

    def lut(self, surface):
        """(DEPTH_PX, FOAM_LEVELS) colours mapped to the surface's pixel format."""
        key = (surface.get_bitsize(), surface.get_masks())
        if key not in self._luts:
            table = np.zeros((DEPTH_PX, FOAM_LEVELS), np.int64)
            for d in range(DEPTH_PX):
                top, deep = self.colours
                base = RIM if d < RIM_PX else _mix(top, deep, (d / (DEPTH_PX - 1)) ** 0.8)
                for f in range(FOAM_LEVELS):
                    table[d, f] = surface.map_rgb(_mix(base, FOAM, f / (FOAM_LEVELS - 1)))
            self._luts[key] = table
        return self._luts[key]

    def draw(self, surface, positions, velocities, camera, spacing, container=None):
        """Draw the water; ``spacing`` is the particle spacing in metres. ``container`` (a
        pygame.Rect, e.g. the tank on screen) marks where air can be: outside it counts as
        solid wall for the depth tint."""
        if surface.get_bitsize() != 32:
            canvas = surface.convert(32)
            self.draw(canvas, positions, velocities, camera, spacing, container)
            surface.blit(canvas, (0, 0))
            return
        w, h = surface.get_size()
        nx, ny = w // self.cell + 2, h // self.cell + 2
        threads = numba.get_num_threads()
        if self._field is None or self._field.shape != (threads, 2, ny, nx):
            self._field = np.zeros((threads, 2, ny, nx))
            self._total = np.zeros((2, ny, nx))
            self._active = np.zeros((ny, nx), np.bool_)
            self._depth = np.zeros((2, ny, nx))
            self._run = np.zeros(w, np.int64)
        self._active[:] = False
        if len(positions) == 0:
            return
        pos = np.ascontiguousarray(positions, np.float64)
        vel = np.ascontiguousarray(velocities, np.float64)
        s_px = spacing * camera.scale
        radius = max(self.radius * s_px / self.cell, 1.5)    # in cells
        # normalise so resting water (one particle per s_px²) gives 1: ∫(1−q²)² dA = πR²/3
        weight = (s_px / self.cell) ** 2 / (math.pi * radius * radius / 3.0)
        to_cells = np.array([camera.scale, camera.offset_x, camera.offset_y]) / self.cell
        box = container if container is not None else pygame.Rect(-10**6, -10**6, 2 * 10**6, 2 * 10**6)
        # air can be only inside the container, a spacing clear of its walls (water resting
        # on a wall ends about half a spacing short of it); in cells, samples at (c + 0.5)·cell
        m = max(s_px, self.cell)
        room = np.array([box.left + m, box.right - m, box.top + m, box.bottom - m],
                        np.float64) / self.cell - 0.5
        splat(pos, vel, to_cells, radius, weight, self._field, self._total, self.threshold,
              self._active, self._depth, room)
        foam_lo, foam_hi = self.foam_speed
        pixels = pygame.surfarray.pixels2d(surface)
        try:
            shade(pixels, self._total, self._depth[1], self._active, self.cell, self.threshold, foam_lo,
                  1.0 / max(foam_hi - foam_lo, 1e-9), self.lut(surface), self._run, 4 * threads)
        finally:
            del pixels                                         # unlocks the surface


def warm_up_kernels():
    """Compile the renderer's kernels: one small frame drawn off screen (for engine.warm_up's
    ``also``, in a process that shows nothing)."""
    surface = pygame.Surface((64, 48), depth=32)
    positions = np.random.default_rng(0).random((64, 2))
    camera = Camera.fit((0.0, 0.0), (1.0, 1.0), surface.get_size())
    MetaballRenderer().draw(surface, positions, np.zeros_like(positions), camera, 0.05,
                            surface.get_rect())


@parallel_kernel(fastmath=True)
def splat(pos, vel, to_cells, radius, weight, field, total, threshold, active, depth, room):
    """Each thread splats a slab of particles into its private field[t] (0: density,
    1: speed·density), only over the particles' bounding box; the copies are summed into
    ``total``, ``active`` marks the cells whose corners can reach the threshold, and
    ``depth[1]`` is each water cell's distance to air in cells (``room``: the cell range where
    air can be; beyond it is wall)."""
    threads, _, ny, nx = field.shape
    n = pos.shape[0]
    dim = pos.shape[1]
    scale, ox, oy = to_cells[0], to_cells[1], to_cells[2]
    r2 = radius * radius
    # bounding box of the splats, in cells (sample (cx, cy) sits at pixel (cx + 0.5) cell)
    xmin, xmax, ymin, ymax = 1e30, -1e30, 1e30, -1e30
    for i in range(n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    bx0 = min(max(int(ox + scale * xmin - 0.5 - radius), 0), nx - 1)
    bx1 = min(max(int(ox + scale * xmax - 0.5 + radius) + 1, 0), nx - 1)
    by0 = min(max(int(oy - scale * ymax - 0.5 - radius), 0), ny - 1)
    by1 = min(max(int(oy - scale * ymin - 0.5 + radius) + 1, 0), ny - 1)
    per = (n + threads - 1) // threads
    for t in numba.prange(threads):
        f = field[t]
        for k in range(2):
            for cy in range(by0, by1 + 1):
                for cx in range(bx0, bx1 + 1):
                    f[k, cy, cx] = 0.0
        for i in range(t * per, min(n, (t + 1) * per)):
            px = ox + scale * pos[i, 0] - 0.5
            py = oy - scale * pos[i, 1] - 0.5
            v2 = 0.0
            for d in range(dim):
                v2 += vel[i, d] * vel[i, d]
            speed = math.sqrt(v2)
            x0 = max(int(math.ceil(px - radius)), 0)
            x1 = min(int(px + radius), nx - 1)
            y0 = max(int(math.ceil(py - radius)), 0)
            y1 = min(int(py + radius), ny - 1)
            for cy in range(y0, y1 + 1):
                dy = cy - py
                for cx in range(x0, x1 + 1):
                    dx = cx - px
                    d2 = dx * dx + dy * dy
                    if d2 < r2:
                        q = 1.0 - d2 / r2
                        wq = weight * q * q
                        f[0, cy, cx] += wq
                        f[1, cy, cx] += wq * speed
    # the sum and the mask run serial: as parallel loops they cost 1.3 s of a cold compile
    # and no frame time (tens of µs at 1280x720, about a thread wake-up)
    for cy in range(by0, by1 + 1):
        for cx in range(bx0, bx1 + 1):
            a = 0.0
            b = 0.0
            for t in range(threads):
                a += field[t, 0, cy, cx]
                b += field[t, 1, cy, cx]
            total[0, cy, cx] = a
            total[1, cy, cx] = b
    low = threshold * (1.0 - EDGE_BAND)        # the bicubic outline may reach past the corners
    for cy in range(by0, by1):
        for cx in range(bx0, bx1):
            m = max(max(total[0, cy, cx], total[0, cy, cx + 1]),
                    max(total[0, cy + 1, cx], total[0, cy + 1, cx + 1]))
            active[cy, cx] = m > low
    chamfer_depth(total[0], threshold, by0, by1, bx0, bx1, room, depth[1])


@numba.njit(fastmath=True, cache=True)
def chamfer_depth(f, threshold, y0, y1, x0, x1, room, dist):
    """Two-pass chamfer distance (1, √2) from each water cell to the free surface, over
    rows y0..y1 and columns x0..x1 (the splats' bounding box: air all round it). Cells outside
    ``room`` are wall, never air. A water cell next to an air cell starts at its sub-cell
    distance to the iso-line (linear along the edge between the two samples), so the depth
    is continuous along the surface instead of stepping a whole cell where the surface
    crosses a row. Works in a padded scratch copy so the passes need no bounds checks; the
    result lands in dist[y0:y1+1, x0:x1+1]."""
    big = 1e9
    diag = 1.4142135
    h = y1 - y0 + 3
    w = x1 - x0 + 3
    pad = np.empty((h, w))
    for yy in range(h):
        y = y0 - 1 + yy
        row_in = room[2] <= y < room[3]
        for xx in range(w):
            x = x0 - 1 + xx
            air_allowed = row_in and room[0] <= x < room[1]
            inner = 0 < yy < h - 1 and 0 < xx < w - 1
            air = air_allowed and (not inner or f[y, x] <= threshold)
            pad[yy, xx] = 0.0 if air else big
    for yy in range(1, h - 1):
        for xx in range(1, w - 1):
            if pad[yy, xx] == 0.0:
                continue
            fc = f[y0 - 1 + yy, x0 - 1 + xx]
            seed = big
            for k in range(4):
                ay = yy + (1 if k == 0 else (-1 if k == 1 else 0))
                ax = xx + (1 if k == 2 else (-1 if k == 3 else 0))
                if pad[ay, ax] == 0.0:
                    inner = 0 < ay < h - 1 and 0 < ax < w - 1
                    fa = f[y0 - 1 + ay, x0 - 1 + ax] if inner else 0.0
                    seed = min(seed, (fc - threshold) / max(fc - fa, 1e-12))
            if seed < big:
                pad[yy, xx] = max(seed, 1e-6)
    for yy in range(1, h - 1):
        for xx in range(1, w - 1):
            d = pad[yy, xx]
            if d != 0.0:
                d = min(d, pad[yy - 1, xx] + 1.0, pad[yy, xx - 1] + 1.0)
                d = min(d, pad[yy - 1, xx - 1] + diag, pad[yy - 1, xx + 1] + diag)
                pad[yy, xx] = d
    for yy in range(h - 2, 0, -1):
        for xx in range(w - 2, 0, -1):
            d = pad[yy, xx]
            if d != 0.0:
                d = min(d, pad[yy + 1, xx] + 1.0, pad[yy, xx + 1] + 1.0)
                d = min(d, pad[yy + 1, xx + 1] + diag, pad[yy + 1, xx - 1] + diag)
                pad[yy, xx] = d
    for yy in range(1, h - 1):
        for xx in range(1, w - 1):
            dist[y0 - 1 + yy, x0 - 1 + xx] = pad[yy, xx]


@numba.njit(inline="always", cache=True)
def pixel_start(c, cell):
    """First pixel x whose bilinear cell floor((x + 0.5)/cell − 0.5) is c (cell 0 also takes
    the pixels left of the first sample)."""
    return 0 if c == 0 else (2 * c + 1) * cell // 2


@numba.njit(inline="always", cache=True)
def _catmull_rom(t):
    t2 = t * t
    t3 = t2 * t
    return (0.5 * (-t3 + 2.0 * t2 - t), 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
            0.5 * (-3.0 * t3 + 4.0 * t2 + t), 0.5 * (t3 - t2))


@numba.njit(fastmath=True, cache=True)
def bicubic(f, cy, cx, ty, tx):
    """Catmull-Rom interpolation of the field f (rows, columns) in the cell (cy, cx) at
    (ty, tx), samples beyond the field clamped to its edge."""
    ny, nx = f.shape
    wy0, wy1, wy2, wy3 = _catmull_rom(ty)
    wx0, wx1, wx2, wx3 = _catmull_rom(tx)
    xa = max(cx - 1, 0)
    xb = min(cx + 2, nx - 1)
    acc = 0.0
    for j in range(4):
        y = min(max(cy - 1 + j, 0), ny - 1)
        row = (wx0 * f[y, xa] + wx1 * f[y, cx] + wx2 * f[y, min(cx + 1, nx - 1)]
               + wx3 * f[y, xb])
        acc += (wy0 if j == 0 else (wy1 if j == 1 else (wy2 if j == 2 else wy3))) * row
    return acc


@parallel_kernel(fastmath=True)
def shade(pixels, total, depth, active, cell, threshold, foam_lo, foam_scale, lut, run, strips):
    """Bilinear field → threshold → colour LUT, written into pixels[x, y]. Each thread takes
    vertical strips of whole field cells, rows top to bottom; ``run`` counts the water pixels
    just above in each column (the rim), ``depth`` (cells) sets the tint below it."""
    w, h = pixels.shape
    ncx = int((w - 0.5) / cell - 0.5) + 1      # bilinear cells that pixels fall in
    depth_max = lut.shape[0] - 1
    foam_max = lut.shape[1] - 1
    rim = RIM_PX
    band = EDGE_BAND * threshold
    field = total[0]
    inv = 1.0 / cell
    per = (ncx + strips - 1) // strips
    for s in numba.prange(strips):
        ca = s * per
        cb = min(ncx, ca + per)
        for x in range(pixel_start(ca, cell), pixel_start(cb, cell) if cb < ncx else w):
            run[x] = 0
        for y in range(h):
            fy = (y + 0.5) * inv - 0.5
            cy = max(int(math.floor(fy)), 0)
            ty = fy - cy
            for c in range(ca, cb):
                xa = pixel_start(c, cell)
                xb = pixel_start(c + 1, cell) if c + 1 < ncx else w
                if not active[cy, c]:
                    for x in range(xa, xb):
                        run[x] = 0
                    continue
                t00 = total[0, cy, c]
                t01 = total[0, cy, c + 1]
                t10 = total[0, cy + 1, c]
                t11 = total[0, cy + 1, c + 1]
                s00 = total[1, cy, c]
                s01 = total[1, cy, c + 1]
                s10 = total[1, cy + 1, c]
                s11 = total[1, cy + 1, c + 1]
                d00 = depth[cy, c]
                d01 = depth[cy, c + 1]
                d10 = depth[cy + 1, c]
                d11 = depth[cy + 1, c + 1]
                for x in range(xa, xb):
                    tx = (x + 0.5) * inv - 0.5 - c
                    a = t00 + tx * (t01 - t00)
                    b = t10 + tx * (t11 - t10)
                    f = a + ty * (b - a)
                    inside = f
                    if abs(f - threshold) < band:          # near the outline: bicubic
                        inside = bicubic(field, cy, c, ty, tx)
                    if inside <= threshold or f <= 0.0:
                        run[x] = 0
                        continue
                    sa = s00 + tx * (s01 - s00)
                    sb = s10 + tx * (s11 - s10)
                    v = (sa + ty * (sb - sa)) / f
                    foam = int(min(max((v - foam_lo) * foam_scale, 0.0), 1.0) * foam_max)
                    if run[x] < rim:
                        level = run[x]
                    else:
                        da = d00 + tx * (d01 - d00)
                        db = d10 + tx * (d11 - d10)
                        level = max(int((da + ty * (db - da)) * cell), rim)
                    pixels[x, y] = lut[min(level, depth_max), foam]
                    run[x] += 1
