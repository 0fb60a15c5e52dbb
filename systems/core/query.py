"""Kernels of the game queries (engine/queries.py): SPH sums at arbitrary points, free-surface
search down columns, and the particles inside a region — all through a cell grid.

Every kernel reads particle rows through a cell grid given as ``start`` (cell c holds sorted
slots start[c]:start[c+1]) and an optional ``order``: with ``indirect`` false slot k is row k
(the simulation's own grid, whose rows were reordered by cell), otherwise row order[k] (a
private counting sort of rows that were not reordered, or PBF's sort of its predicted
positions). Rows ``n_sorted..n-1`` are in no cell
and are checked one by one. ``reach`` is how many cells each way a point scans: 1 when the grid
describes the current positions, more when particles may have drifted since it was sorted.

Points are float64; particle arrays are float32 or float64 (one compiled version each). Sums
are float64. Nothing here writes to a particle array.
"""
import functools

import numba
import numpy as np

from .kernels import FASTMATH, constants, density_w
from .lattice import lattice_kernel_sum
from .regions import inside
from .parallel import parallel_kernel


@functools.lru_cache(maxsize=64)
def cell_volume_per_rest_volume(spacing: float, h: float, dim: int, code: int) -> float:
    """spacing^dim / (m/ρ0): the volume a particle fills at rest (its cell of the rest lattice)
    over its SPH rest volume m/ρ0 = 1/ΣW on that lattice (systems.core.lattice). With the
    spiky kernel at h = 2 spacings m/ρ0 is 0.79 spacing² in 2D: Σ m/ρ0 of a block reads 21 %
    less than the block's volume, Σ (m/ρ0) × this reads the block's volume."""
    return spacing ** dim * lattice_kernel_sum(spacing, h, dim, code)


def wetness_scale(spacing: float, h: float, dim: int, code: int) -> float:
    """The factor that turns Σ (m/ρ0)(h² − r²)³ into the wetness: poly6's normalisation times
    ``cell_volume_per_rest_volume``, so each particle at rest counts its lattice cell."""
    return constants(h, dim).poly6 * cell_volume_per_rest_volume(spacing, h, dim, code)


@numba.njit(inline="always", cache=True)
def cell_index(x, origin, inv_cell, cells):
    """The cell along one axis of the coordinate x, clamped into 0..cells-1 (in floating point
    first, so a point far outside cannot overflow the integer)."""
    t = (x - origin) * inv_cell
    if t <= 0.0:
        return 0
    if t >= cells - 1:
        return cells - 1
    return int(t)


@numba.njit(inline="always", cache=True)
def scan_box(qx, qy, qz, origin, inv_cell, dims, reach, three_d):
    """(x_lo, x_hi, y_lo, y_hi, z_lo, z_hi): the cells within ``reach`` of the point's cell."""
    ix = cell_index(qx, origin[0], inv_cell, dims[0])
    iy = cell_index(qy, origin[1], inv_cell, dims[1])
    iz = cell_index(qz, origin[2], inv_cell, dims[2]) if three_d else 0
    z_lo = max(iz - reach, 0) if three_d else 0
    z_hi = min(iz + reach, dims[2] - 1) if three_d else 0
    return (max(ix - reach, 0), min(ix + reach, dims[0] - 1), max(iy - reach, 0),
            min(iy + reach, dims[1] - 1), z_lo, z_hi)


@numba.njit(inline="always", cache=True)
def segment(s, box, dims, start, indirect, n_sorted, n):
    """(first, last, via_order) of the s-th run of slots a scan over ``box`` (from scan_box)
    visits: one run per (z, y) row of cells, then one of the unsorted rows n_sorted..n-1."""
    x_lo, x_hi, y_lo, y_hi, z_lo, z_hi = box
    rows_y = y_hi - y_lo + 1
    if s == rows_y * (z_hi - z_lo + 1):
        return n_sorted, n, False
    row = ((z_lo + s // rows_y) * dims[1] + y_lo + s % rows_y) * dims[0]
    return start[row + x_lo], start[row + x_hi + 1], indirect


@numba.njit(inline="always", cache=True)
def segments(box):
    """How many runs ``segment`` numbers for ``box``."""
    return (box[3] - box[2] + 1) * (box[5] - box[4] + 1) + 1


@numba.njit(inline="always", cache=True)
def squared_distance(qx, qy, qz, pos, j):
    """|q − x_j|² in float64, dx² + dy² (+ dz²) in that order, plain IEEE arithmetic."""
    dx = qx - pos[j, 0]
    dy = qy - pos[j, 1]
    r2 = dx * dx + dy * dy
    if pos.shape[1] == 3:
        dz = qz - pos[j, 2]
        r2 += dz * dz
    return r2


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def fluid_sums(qx, qy, qz, pos, mass, rho, vel, prs, phase, rest, start, order, indirect,
               n_sorted, n, origin, inv_cell, dims, reach, code, h):
    """Un-normalised kernel sums of the fluid particles within h of q: (Σ V W, Σ m W,
    Σ V p W, Σ V v W (three components), Σ (m/ρ0) W6) with W the density kernel, W6 poly6 and
    V = m/ρ (ρ0 of the particle's material where ρ is not yet computed, ≤ 0)."""
    h2 = h * h
    three_d = pos.shape[1] == 3
    s_vol = 0.0
    s_mass = 0.0
    s_p = 0.0
    vx = 0.0
    vy = 0.0
    vz = 0.0
    s_wet = 0.0
    box = scan_box(qx, qy, qz, origin, inv_cell, dims, reach, three_d)
    for s in range(segments(box)):
        first, last, via = segment(s, box, dims, start, indirect, n_sorted, n)
        for k in range(first, last):
            j = order[k] if via else k
            r2 = squared_distance(qx, qy, qz, pos, j)
            if r2 >= h2:
                continue
            w = density_w(code, r2, h, h2)
            r0 = rest[phase[j]] if phase.shape[0] > 0 else rest[0]
            rj = rho[j] if rho[j] > 0.0 else r0
            m = mass[j]
            vw = m / rj * w
            s_vol += vw
            s_mass += m * w
            s_p += vw * prs[j]
            vx += vw * vel[j, 0]
            vy += vw * vel[j, 1]
            if three_d:
                vz += vw * vel[j, 2]
            t = h2 - r2
            s_wet += m / r0 * (t * t * t)
    return s_vol, s_mass, s_p, vx, vy, vz, s_wet


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def wet_sum(qx, qy, qz, pos, mass, phase, rest, start, order, indirect, n_sorted, n, origin,
            inv_cell, dims, reach, h):
    """Σ (m/ρ0) W6 over the fluid particles within h of q (un-normalised poly6)."""
    h2 = h * h
    box = scan_box(qx, qy, qz, origin, inv_cell, dims, reach, pos.shape[1] == 3)
    total = 0.0
    for s in range(segments(box)):
        first, last, via = segment(s, box, dims, start, indirect, n_sorted, n)
        for k in range(first, last):
            j = order[k] if via else k
            r2 = squared_distance(qx, qy, qz, pos, j)
            if r2 < h2:
                t = h2 - r2
                total += mass[j] / (rest[phase[j]] if phase.shape[0] > 0 else rest[0]) * (t * t * t)
    return total


@numba.njit(inline="always", cache=True)
def mirrored(x, axis, option, lo, hi, h):
    """Option 0: x itself; 1: its mirror image across the wall at lo[axis], 2: across the one
    at hi[axis]; NaN where that wall is h or more away (no image needed)."""
    if option == 0:
        return x
    if option == 1:
        return 2.0 * lo[axis] - x if x - lo[axis] < h else np.nan
    return 2.0 * hi[axis] - x if hi[axis] - x < h else np.nan


@numba.njit(inline="always", cache=True)
def in_domain(qx, qy, qz, dim, lo, hi, slack):
    """Whether q lies in the box [lo − slack, hi + slack] (slack: a rounding error's worth)."""
    if qx < lo[0] - slack or qx > hi[0] + slack or qy < lo[1] - slack or qy > hi[1] + slack:
        return False
    return dim == 2 or (lo[2] - slack <= qz <= hi[2] + slack)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def wetness_at(qx, qy, qz, own, pos, mass, phase, rest, start, order, indirect, n_sorted, n,
               origin, inv_cell, dims, reach, h, lo, hi, wet_scale):
    """The wetness at q, given ``own`` = its own ``wet_sum``: that plus the sums of q's mirror
    images across the domain walls within h (each image's particles stand for the water's
    continuation beyond the wall), times ``wet_scale``, clamped to [0, 1]; 0 outside the
    domain (in its walls) by more than 1e-9 h."""
    dim = pos.shape[1]
    if not in_domain(qx, qy, qz, dim, lo, hi, 1e-9 * h):
        return 0.0
    total = own
    for ox in range(3):
        mx = mirrored(qx, 0, ox, lo, hi, h)
        for oy in range(3):
            my = mirrored(qy, 1, oy, lo, hi, h)
            for oz in range(3 if dim == 3 else 1):
                mz = mirrored(qz, 2, oz, lo, hi, h) if dim == 3 else 0.0
                if ox + oy + oz == 0 or mx != mx or my != my or mz != mz:
                    continue
                total += wet_sum(mx, my, mz, pos, mass, phase, rest, start, order, indirect,
                                 n_sorted, n, origin, inv_cell, dims, reach, h)
    return min(max(wet_scale * total, 0.0), 1.0)


@parallel_kernel(fastmath=FASTMATH)
def sample_points(points, pos, mass, rho, vel, prs, phase, rest, start, order, indirect,
                  n_sorted, n, origin, inv_cell, dims, reach, code, h, lo, hi, wet_scale,
                  density, velocity, pressure, wetness):
    """Shepard-normalised density, velocity and pressure and the wetness at each point (a
    gather: point i writes only row i of the outputs)."""
    dim = points.shape[1]
    for i in numba.prange(points.shape[0]):
        qx = points[i, 0]
        qy = points[i, 1]
        qz = points[i, 2] if dim == 3 else 0.0
        s_vol, s_mass, s_p, vx, vy, vz, s_wet = fluid_sums(
            qx, qy, qz, pos, mass, rho, vel, prs, phase, rest, start, order, indirect,
            n_sorted, n, origin, inv_cell, dims, reach, code, h)
        for d in range(dim):
            velocity[i, d] = 0.0
        density[i] = 0.0
        pressure[i] = 0.0
        wetness[i] = 0.0
        if s_vol > 0.0:
            density[i] = s_mass / s_vol
            pressure[i] = s_p / s_vol
            velocity[i, 0] = vx / s_vol
            velocity[i, 1] = vy / s_vol
            if dim == 3:
                velocity[i, 2] = vz / s_vol
            wetness[i] = wetness_at(qx, qy, qz, s_wet, pos, mass, phase, rest, start, order,
                                    indirect, n_sorted, n, origin, inv_cell, dims, reach, h,
                                    lo, hi, wet_scale)


@numba.njit(inline="always", cache=True)
def column_extent(qx, qz, pos, start, order, indirect, n_sorted, n, origin, inv_cell, dims,
                  reach, h):
    """(lowest, highest) height of the particles within h horizontally of the column at
    (qx, qz) (z ignored in 2D); (inf, −inf) where there are none."""
    three_d = pos.shape[1] == 3
    h2 = h * h
    lo = np.inf
    hi = -np.inf
    ix = cell_index(qx, origin[0], inv_cell, dims[0])
    iz = cell_index(qz, origin[2], inv_cell, dims[2]) if three_d else 0
    box = (max(ix - reach, 0), min(ix + reach, dims[0] - 1), 0, dims[1] - 1,
           max(iz - reach, 0) if three_d else 0, min(iz + reach, dims[2] - 1) if three_d else 0)
    for s in range(segments(box)):
        first, last, via = segment(s, box, dims, start, indirect, n_sorted, n)
        for k in range(first, last):
            j = order[k] if via else k
            dx = qx - pos[j, 0]
            r2 = dx * dx
            if three_d:
                dz = qz - pos[j, 2]
                r2 += dz * dz
            if r2 < h2:
                y = float(pos[j, 1])
                lo = min(lo, y)
                hi = max(hi, y)
    return lo, hi


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def column_wetness(qx, y, qz, pos, mass, phase, rest, start, order, indirect, n_sorted, n,
                   origin, inv_cell, dims, reach, h, lo, hi, wet_scale):
    own = wet_sum(qx, y, qz, pos, mass, phase, rest, start, order, indirect, n_sorted, n,
                  origin, inv_cell, dims, reach, h)
    return wetness_at(qx, y, qz, own, pos, mass, phase, rest, start, order, indirect, n_sorted,
                      n, origin, inv_cell, dims, reach, h, lo, hi, wet_scale)


@parallel_kernel(fastmath=FASTMATH)
def surface_columns(columns, pos, mass, phase, rest, start, order, indirect, n_sorted, n,
                    origin, inv_cell, dims, reach, h, lo, hi, wet_scale, step, tolerance,
                    height):
    """Height of the highest level where the wetness crosses ½ in each column ((M, 1) x in
    2D, (M, 2) (x, z) in 3D), NaN where it never does: from h above the column's highest
    particle down in steps of ``step`` to h below its lowest, then bisection of the crossing
    to ``tolerance``."""
    for m in numba.prange(columns.shape[0]):
        qx = columns[m, 0]
        qz = columns[m, 1] if columns.shape[1] == 2 else 0.0
        y_lo, y_hi = column_extent(qx, qz, pos, start, order, indirect, n_sorted, n, origin,
                                   inv_cell, dims, reach, h)
        height[m] = np.nan
        if y_hi < y_lo:
            continue
        above = y_hi + h           # no particle within h: dry
        bottom = y_lo - h
        below = above
        found = False
        while below > bottom:
            below = above - step
            if column_wetness(qx, below, qz, pos, mass, phase, rest, start, order, indirect,
                              n_sorted, n, origin, inv_cell, dims, reach, h, lo, hi,
                              wet_scale) >= 0.5:
                found = True
                break
            above = below
        if not found:
            continue
        while above - below > tolerance:
            mid = 0.5 * (above + below)
            if column_wetness(qx, mid, qz, pos, mass, phase, rest, start, order, indirect,
                              n_sorted, n, origin, inv_cell, dims, reach, h, lo, hi,
                              wet_scale) >= 0.5:
                below = mid
            else:
                above = mid
        height[m] = 0.5 * (above + below)


@numba.njit(cache=True)
def amount_in_cells(pos, mass, vel, phase, rest, start, order, indirect, n_sorted, n, lo, hi,
                    dims, kind, a, b, momentum):
    """(count, mass, Σ m/ρ0) of the particles whose centres lie in the region (kind, a, b)
    among those of cells lo..hi (per axis, inclusive) and the unsorted rows; puts Σ m v in
    ``momentum``. Serial, in cell order: the same sum whatever the thread count."""
    dim = pos.shape[1]
    count = 0
    total_mass = 0.0
    volume = 0.0
    for d in range(dim):
        momentum[d] = 0.0
    box = (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
    for s in range(segments(box)):
        first, last, via = segment(s, box, dims, start, indirect, n_sorted, n)
        for k in range(first, last):
            j = order[k] if via else k
            if inside(pos, j, kind, a, b):
                m = float(mass[j])
                count += 1
                total_mass += m
                volume += m / (rest[phase[j]] if phase.shape[0] > 0 else rest[0])
                for d in range(dim):
                    momentum[d] += m * vel[j, d]
    return count, total_mass, volume
