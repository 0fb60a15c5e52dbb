"""Uniform cell grid: counting sort by cell and fixed-stride neighbour lists.

This is the one neighbour search of Flot. Every other pass loops over the lists it builds
(``for k in range(count[i]): j = index[i, k]``), so the cell logic is written once, here.

Cells have the size of the kernel support h, so all neighbours of a particle lie in the 3×3
(3×3×3) block around its cell; after sorting, the three cells of one grid row are one contiguous
run of rows, so a particle scans 3 runs in 2D and 9 in 3D. A wider radius (surface tension's
lists reach 2h) scans as many cells further out as it needs, on the same grid.
"""
import math

import numba
import numpy as np

from .parallel import parallel_kernel

# dtype of cell starts, sort scratch and sorted order: int32 halves 20 bytes a particle of
# int64, and 2³¹ cells or particles is more than any box this engine can hold in memory
INDEX = np.int32


@numba.njit(inline="always", cache=True)
def neighbour(index, i, k):
    """Entry k of row i's list, unsigned: numba then indexes the arrays with it without its
    negative-index wraparound (a shift, a mask and an add per array read with j). Measured on
    PBF's λ pass, stirred 20k pool: 87 → 78 ns a particle, the same bits."""
    return numba.uint32(index[i, k])


@numba.njit(inline="always", cache=True)
def cell_coords(pos, i, origin, inv_cell, dims):
    """Integer cell (ix, iy, iz) of row i, clamped into the grid."""
    ix = min(max(int((pos[i, 0] - origin[0]) * inv_cell), 0), dims[0] - 1)
    iy = min(max(int((pos[i, 1] - origin[1]) * inv_cell), 0), dims[1] - 1)
    iz = 0
    if pos.shape[1] == 3:
        iz = min(max(int((pos[i, 2] - origin[2]) * inv_cell), 0), dims[2] - 1)
    return ix, iy, iz


@parallel_kernel()
def assign_cells(pos, n, origin, inv_cell, dims, cell):
    """cell[i] = the grid cell of row i (parallel: each row writes only its own entry)."""
    nx = dims[0]
    ny = dims[1]
    for i in numba.prange(n):
        ix, iy, iz = cell_coords(pos, i, origin, inv_cell, dims)
        cell[i] = (iz * ny + iy) * nx + ix


@numba.njit(cache=True)
def counting_sort(n, cell, start, fill, order):
    """Counting sort of rows 0..n-1 by ``cell``: fills ``order`` (sorted row k = old row
    order[k]) and ``start`` (cell c holds sorted rows start[c]:start[c+1]). Stable, hence
    deterministic; ``fill`` is scratch."""
    start[:] = 0
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(start.shape[0] - 1):
        start[c + 1] += start[c]
        fill[c] = start[c]
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1


def sort_by_cell(pos, n, origin, inv_cell, dims, start, fill, cell, order):
    """Cells of rows 0..n-1, then the counting sort (``cell`` and ``fill`` are scratch)."""
    assign_cells(pos, n, origin, inv_cell, dims, cell)
    counting_sort(n, cell, start, fill, order)


def words(a):
    """``a`` (C-contiguous, any dtype whose rows are whole 32-bit words) as (rows, words)
    uint32: the same memory, so a copy of words is a copy of the values, bit for bit."""
    width = 1
    for size in a.shape[1:]:
        width *= size
    return a.reshape(a.shape[0], width).view(np.uint32)


def gather_rows(src, order, n, dst):
    """dst[k] = src[order[k]] for k < n (a gather: each row written once, no races). Copied as
    32-bit words, so one compiled kernel serves every per-particle array (positions,
    masses, ids, ...): a kernel per dtype and shape cost about half a second each of a cold
    start."""
    _gather_words(words(src), order, n, words(dst))


def scatter_rows(src, order, n, dst):
    """dst[order[k]] = src[k] for k < n: undoes gather_rows (a permutation, so every row is
    written exactly once: no races)."""
    _scatter_words(words(src), order, n, words(dst))


@parallel_kernel()
def _gather_words(a, order, n, b):
    """Element by element: a row assignment would compile numba's shape checks and their
    error strings, seconds of a cold start."""
    width = a.shape[1]
    for k in numba.prange(n):
        i = numba.uint32(order[k])       # unsigned: no wraparound (``neighbour``)
        for d in range(width):
            b[k, d] = a[i, d]


@parallel_kernel()
def _scatter_words(a, order, n, b):
    width = a.shape[1]
    for k in numba.prange(n):
        i = numba.uint32(order[k])
        for d in range(width):
            b[i, d] = a[k, d]


@numba.njit(inline="always", cache=True)
def squared_distance(px, py, pz, other, j, three_d):
    """|(px, py, pz) − otherⱼ|², ``separation``'s r² to the bit (plain IEEE, z in float64), as a
    scalar: a helper returning a tuple makes numba drop its no-alias promise for the whole
    loop (docs/performance.md, "Vector lanes")."""
    dx = px - other[j, 0]
    dy = py - other[j, 1]
    dz = 0.0
    if three_d:
        dz = float(pz - other[j, 2])
    return dx * dx + dy * dy + dz * dz


@parallel_kernel()
def build_neighbour_lists(pos, n, other, other_start, origin, inv_cell, dims, h2, index, count,
                          drift=0.0):
    """For each of the n rows of ``pos``, the rows j of ``other`` (sorted by cell, cells given by
    ``other_start``) with |x_i − x_j|² < h², in cell order. ``h2`` may exceed the cell size
    squared: the scan then reaches ⌈h/cell⌉ cells each way, ⌈(h + drift)/cell⌉ where rows may
    have left the cells they were sorted into by up to ``drift``. Returns the largest count:
    when it exceeds the stride of ``index`` the lists are truncated and the caller must grow
    and rerun."""
    stride = index.shape[1]
    flat = index.reshape(-1)      # row i is flat[i·stride:]: a flat store, LLVM's bounds known
    nx = dims[0]
    ny = dims[1]
    three_d = pos.shape[1] == 3
    # cells to scan each way: 1 when h is the cell size (the tolerance keeps rounding of
    # √(h²)/h from asking for a second ring)
    reach = max(int(math.ceil((math.sqrt(h2) + drift) * inv_cell - 1e-9)), 1)
    most = 0
    for i in numba.prange(n):
        ix, iy, iz = cell_coords(pos, i, origin, inv_cell, dims)
        x_lo = max(ix - reach, 0)
        x_hi = min(ix + reach, nx - 1)
        z_lo = max(iz - reach, 0) if three_d else 0
        z_hi = min(iz + reach, dims[2] - 1) if three_d else 0
        px = pos[i, 0]            # read once: the stores into the lists cannot change them
        py = pos[i, 1]
        pz = pos[i, pos.shape[1] - 1]      # (y again in 2D, unused there)
        first = numba.uint64(i) * numba.uint64(stride)
        k = 0
        for zz in range(z_lo, z_hi + 1):
            for yy in range(max(iy - reach, 0), min(iy + reach, ny - 1) + 1):
                row = (zz * ny + yy) * nx
                for candidate in range(other_start[row + x_lo], other_start[row + x_hi + 1]):
                    j = numba.uint32(candidate)     # unsigned: no wraparound (``neighbour``)
                    r2 = squared_distance(px, py, pz, other, j, three_d)
                    # no branch on the distance: every candidate is written to the next free
                    # slot and kept only if within h. Where the water is stirred that test's
                    # outcome is random and a branch on it mispredicts: measured on the pool
                    # of 10,000 after 1 s of stirring, 129 → 70 ns a particle (1 thread); on
                    # still water, where the branch is predictable, 50 → 70
                    if k < stride:          # predictable: false only in an overflowing list
                        flat[first + numba.uint64(k)] = j
                    k += r2 < h2
        count[i] = min(k, stride)
        most = max(most, k)
    return most


def grid_shape(lo, hi, h):
    """(origin, dims) of a grid of cell h covering the box [lo, hi] padded by one cell."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    origin = np.zeros(3)
    dims = np.ones(3, np.int64)
    d = lo.shape[0]
    origin[:d] = lo - h
    dims[:d] = np.ceil((hi - lo) / h).astype(np.int64) + 2
    if int(np.prod(dims)) >= np.iinfo(INDEX).max:
        raise ValueError(f"the box {lo.tolist()}–{hi.tolist()} m at smoothing radius h = {h} m "
                         f"needs {int(np.prod(dims))} grid cells, more than {np.iinfo(INDEX).max}: "
                         "use a smaller box or a larger spacing")
    return origin, dims
