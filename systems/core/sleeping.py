"""Per-particle sleep's two passes (systems/sleep.py): where the water moves, and who sleeps.

Which rows sleep is decided once a frame, on the grid of cell h, without neighbour lists (a
sleeping row has none): a row faster than the sleep speed makes its cell "moving", and the
cells it can reach within the last frame's time; a row with a moving cell in the block of
cells around its own (everything within h, and more) is not still. A still row counts its
still seconds and sleeps after ``after`` of them. A sleeping row wakes where a cell around it
is "waking": the same, at twice the sleep speed (a hysteresis, so that the slow motion awake
water keeps does not wake its sleeping neighbours over and over). A row faster than ``calm``
makes cells "fast" the same way; a row without a fast cell around it is calm, and the sleep
effect's drag acts on it.
"""
import math

import numba
import numpy as np

from .grid import cell_coords
from .parallel import parallel_kernel

# SleepRows columns: seconds still, 1.0 where the row sleeps, 1.0 where it is calm
STILL, ASLEEP, CALM = 0, 1, 2
COLUMNS = 3
# bits of a cell's heat: something faster than the sleep speed, twice that, calm
MOVING, WAKING, FAST = 1, 2, 4
WAKE_FACTOR = 2.0        # what wakes a sleeping row: motion over twice the sleep speed
MOTION_REACH = 2         # cells a fast row heats each way, at most, besides its own


@numba.njit(cache=True)
def heat_moving_cells(pos, vel, n, speeds, frame_dt, origin, inv_cell, dims, hot):
    """hot[c] |= bit k for each cell a row faster than ``speeds[k]`` is in, and the cells it
    reaches within ``frame_dt`` at its speed (a scatter: serial, so no two rows race for a
    cell; most rows are slow and cost a comparison)."""
    dim = pos.shape[1]
    nx = dims[0]
    ny = dims[1]
    slowest = speeds.min() ** 2
    for i in range(n):
        v2 = 0.0
        for d in range(dim):
            v2 += vel[i, d] * vel[i, d]
        if not v2 >= slowest:
            continue
        bits = 0
        for k in range(speeds.shape[0]):
            if v2 >= speeds[k] * speeds[k]:
                bits |= 1 << k
        reach = min(int(math.ceil(math.sqrt(v2) * frame_dt * inv_cell)), MOTION_REACH)
        ix, iy, iz = cell_coords(pos, i, origin, inv_cell, dims)
        z_lo, z_hi = (max(iz - reach, 0), min(iz + reach, dims[2] - 1)) if dim == 3 else (0, 0)
        for zz in range(z_lo, z_hi + 1):
            for yy in range(max(iy - reach, 0), min(iy + reach, ny - 1) + 1):
                for xx in range(max(ix - reach, 0), min(ix + reach, nx - 1) + 1):
                    hot[(zz * ny + yy) * nx + xx] |= numba.uint8(bits)


def heat_box(lo, hi, origin, inv_cell, dims, hot, bits=MOVING | FAST | WAKING):
    """``bits`` (all of them: the reach of a system that moves water) for the cells a box
    (lo, hi) overlaps."""
    d = len(lo)
    first = np.clip(((np.asarray(lo) - origin[:d]) * inv_cell).astype(np.int64), 0, dims[:d] - 1)
    last = np.clip(((np.asarray(hi) - origin[:d]) * inv_cell).astype(np.int64), 0, dims[:d] - 1)
    grid = hot.reshape(int(dims[2]), int(dims[1]), int(dims[0]))
    z = slice(first[2], last[2] + 1) if d == 3 else slice(0, 1)
    grid[z, first[1]:last[1] + 1, first[0]:last[0] + 1] |= bits


@numba.njit(cache=True)
def heat_columns(hot, dims, axis, downwards):
    """Motion down the columns of cells along gravity (``axis``, towards lower indices where
    ``downwards``): a cell under moving or waking water is moving or waking too. The pressure
    at depth is the weight of the column above, so water standing still under a sloshing
    surface (a standing wave's node, a pool's bottom corners) is not at rest."""
    carried = numba.uint8(MOVING | WAKING)
    length = dims[axis]
    stride = 1
    for a in range(axis):
        stride *= dims[a]
    cells = dims[0] * dims[1] * dims[2]
    for c in range(cells):
        if (c // stride) % length != 0:
            continue                     # one start a column: its lowest-index cell
        bits = numba.uint8(0)
        for k in range(length):
            cell = c + (length - 1 - k if downwards else k) * stride
            bits |= hot[cell] & carried
            hot[cell] |= bits


@parallel_kernel()
def spread_heat(hot, dims, near):
    """near[c] = the bits of the cells in the block around c (c's own included)."""
    nx = dims[0]
    ny = dims[1]
    nz = dims[2]
    for c in numba.prange(nx * ny * nz):
        ix = c % nx
        iy = (c // nx) % ny
        iz = c // (nx * ny)
        bits = numba.uint8(0)
        for zz in range(max(iz - 1, 0), min(iz + 1, nz - 1) + 1):
            for yy in range(max(iy - 1, 0), min(iy + 1, ny - 1) + 1):
                for xx in range(max(ix - 1, 0), min(ix + 1, nx - 1) + 1):
                    bits |= hot[(zz * ny + yy) * nx + xx]
        near[c] = bits


@parallel_kernel()
def settle_rows(pos, n, near, origin, inv_cell, dims, frame_dt, after, rows):
    """Each row's stillness, sleep and calm (module docstring) from the heat around its cell
    (``spread_heat``); returns how many rows fell asleep or woke (an integer sum: the same
    whatever the thread count)."""
    nx = dims[0]
    ny = dims[1]
    flips = 0
    for i in numba.prange(n):
        ix, iy, iz = cell_coords(pos, i, origin, inv_cell, dims)
        bits = near[(iz * ny + iy) * nx + ix]
        rows[i, CALM] = 0.0 if bits & FAST else 1.0
        if rows[i, ASLEEP] != 0.0:
            if bits & WAKING:
                rows[i, STILL] = 0.0
                rows[i, ASLEEP] = 0.0
                flips += 1
        elif bits & MOVING:
            rows[i, STILL] = 0.0
        else:
            still = rows[i, STILL] + frame_dt
            rows[i, STILL] = still
            if still >= after:
                rows[i, ASLEEP] = 1.0
                flips += 1
    return flips


@parallel_kernel()
def drag_calm_rows(vel, n, rows, factor):
    """v ← factor · v on the calm rows of the first n (the sleep effect's drag)."""
    for i in numba.prange(n):
        if rows[i, CALM] != 0.0:
            for d in range(vel.shape[1]):
                vel[i, d] *= factor
