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


def sort_by_cell(pos, n, origin, inv_cell, dims, start, fill, cell, order, sleeping=None):
    """Cells of rows 0..n-1, then the counting sort (``cell`` and ``fill`` are scratch).
    ``sleeping`` (per-particle sleep's (rows, 2) SleepRows: column 1 is 1.0 where a row
    sleeps) sorts the sleeping rows after
    the awake ones, each part by cell, into a ``start`` of two layers of cells; returns how
    many rows sleep."""
    assign_cells(pos, n, origin, inv_cell, dims, cell)
    if sleeping is not None:
        cells = (start.shape[0] - 1) // 2
        layer_cells(sleeping, n, cells, cell)
    counting_sort(n, cell, start, fill, order)
    return 0 if sleeping is None else n - int(start[(start.shape[0] - 1) // 2])


def sort_awake_by_cell(pos, awake, n, origin, inv_cell, dims, start, fill, cell, order):
    """Per-particle sleep, the sleeping rows ``awake``..n−1 in place since the sort that put
    them last (their cells are ``start``'s second layer, still): the awake rows only, by
    cell, into the first layer; the sleeping rows keep their places (order[k] = k)."""
    cells = (start.shape[0] - 1) // 2
    assign_cells(pos, awake, origin, inv_cell, dims, cell)
    counting_sort(awake, cell, start[:cells + 1], fill[:cells], order)
    order[awake:n] = np.arange(awake, n, dtype=order.dtype)


@parallel_kernel()
def layer_cells(sleeping, n, cells, cell):
    """A sleeping row's cell moves to the second layer (c + cells)."""
    for i in numba.prange(n):
        if sleeping[i, 1] != 0.0:
            cell[i] += cells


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


@numba.njit(inline="always", cache=True)
def scan_cells(px, py, pz, ix, iy, iz, reach, layer_start, other, other_start, dims, h2, flat,
               first, stride, k, three_d):
    """Append to row ``first``'s list (k entries so far) the rows of ``other`` within h of
    (px, py, pz) in the cells within ``reach`` of (ix, iy, iz), whose runs start at
    ``other_start[layer_start + cell]``; returns the new k (build_neighbour_lists)."""
    nx = dims[0]
    ny = dims[1]
    x_lo = max(ix - reach, 0)
    x_hi = min(ix + reach, nx - 1)
    z_lo = max(iz - reach, 0) if three_d else 0
    z_hi = min(iz + reach, dims[2] - 1) if three_d else 0
    for zz in range(z_lo, z_hi + 1):
        for yy in range(max(iy - reach, 0), min(iy + reach, ny - 1) + 1):
            row = (zz * ny + yy) * nx + layer_start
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
    return k


@numba.njit(inline="always", cache=True)
def scan_reach(h2, drift, inv_cell):
    """Cells to scan each way: 1 when h is the cell size (the tolerance keeps rounding of
    √(h²)/h from asking for a second ring)."""
    return max(int(math.ceil((math.sqrt(h2) + drift) * inv_cell - 1e-9)), 1)


@parallel_kernel()
def build_neighbour_lists(pos, n, other, other_start, origin, inv_cell, dims, h2, index, count,
                          drift=0.0):
    """For each of the n rows of ``pos``, the rows j of ``other`` (sorted by cell, cells given by
    ``other_start``) with |x_i − x_j|² < h², in cell order. ``h2`` may exceed the cell size
    squared: the scan then reaches ⌈h/cell⌉ cells each way, ⌈(h + drift)/cell⌉ where rows may
    have left the cells they were sorted into by up to ``drift``. Returns the largest count:
    when it exceeds the stride of ``index`` the lists are truncated and the caller must grow
    and rerun. A ``start`` of two layers of cells (per-particle sleep) takes
    ``build_layered_lists``."""
    stride = index.shape[1]
    flat = index.reshape(-1)      # row i is flat[i·stride:]: a flat store, LLVM's bounds known
    three_d = pos.shape[1] == 3
    reach = scan_reach(h2, drift, inv_cell)
    most = 0
    for i in numba.prange(n):
        ix, iy, iz = cell_coords(pos, i, origin, inv_cell, dims)
        first = numba.uint64(i) * numba.uint64(stride)
        # the position read once: the stores into the lists cannot change it (z: y in 2D)
        k = scan_cells(pos[i, 0], pos[i, 1], pos[i, pos.shape[1] - 1], ix, iy, iz, reach, 0,
                       other, other_start, dims, h2, flat, first, stride, 0, three_d)
        count[i] = min(k, stride)
        most = max(most, k)
    return most


@parallel_kernel()
def build_layered_lists(pos, n, other, other_start, origin, inv_cell, dims, h2, index, count,
                        drift=0.0):
    """``build_neighbour_lists`` over a ``start`` of two layers of cells (per-particle sleep:
    the awake rows' cells, then the sleeping rows'): each row scans its cells in both."""
    stride = index.shape[1]
    flat = index.reshape(-1)
    three_d = pos.shape[1] == 3
    reach = scan_reach(h2, drift, inv_cell)
    cells = dims[0] * dims[1] * dims[2]
    most = 0
    for i in numba.prange(n):
        ix, iy, iz = cell_coords(pos, i, origin, inv_cell, dims)
        first = numba.uint64(i) * numba.uint64(stride)
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, pos.shape[1] - 1]
        k = scan_cells(px, py, pz, ix, iy, iz, reach, 0, other, other_start, dims, h2, flat,
                       first, stride, 0, three_d)
        k = scan_cells(px, py, pz, ix, iy, iz, reach, cells, other, other_start, dims, h2, flat,
                       first, stride, k, three_d)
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
