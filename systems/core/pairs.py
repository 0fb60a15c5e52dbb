"""Per-pair data: what one pass over the neighbour lists works out and a later pass at the same
positions reads back instead of computing again (distances, square roots, kernel gradients).

Row i's pairs are the slots ``start[i]:start[i + 1]``, in the order of its neighbour list, so
``slot = start[i] + k`` belongs to ``index[i, k]``. The slots are packed (a prefix sum of the
list counts), not the lists' fixed stride: the stride carries a quarter spare plus headroom, and
pair data is the bulk of the memory it costs. Values are stored in the body's float type, one
row of ``columns`` values per pair, so a pass reads each pair's values from one cache line.
"""
from dataclasses import dataclass, field

import numba
import numpy as np

from .grid import INDEX
from .kernels import FASTMATH, as_type_of, spiky_gradient_in


@dataclass(eq=False)
class PairData:
    """Packed per-pair values of one set of neighbour lists (fluid or boundary)."""
    start: np.ndarray = field(default_factory=lambda: np.zeros(1, INDEX))
    values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def fit(self, count, n, columns, dtype):
        """Slots for rows 0..n-1 of lists with ``count[i]`` entries each. Storage only grows
        (by a quarter over what is needed), so a steady substep allocates nothing."""
        if self.start.shape[0] < n + 1:
            self.start = np.zeros(count.shape[0] + 1, INDEX)
        total = packed_starts(count, n, self.start)
        if total > np.iinfo(INDEX).max:
            raise MemoryError(f"{total} neighbour pairs: more than pair data can index "
                              "(solver_options=dict(pair_data=False) computes without it)")
        values = self.values
        if values.shape[0] < total or values.shape[1] != columns or values.dtype != dtype:
            self.values = np.zeros((total + total // 4 + 1, columns), dtype)

    @property
    def nbytes(self):
        return self.start.nbytes + self.values.nbytes


@numba.njit(cache=True)
def packed_starts(count, n, start):
    """start[i] = Σ_{k<i} count[k] for i ≤ n (serial: a fixed order, and n additions only);
    returns the total, summed in int64 (``start`` is int32: the caller checks it fits)."""
    total = 0
    for i in range(n):
        start[i] = total
        total += count[i]
    start[n] = total
    return total


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def keep(values, slot, dim, ux, uy, uz):
    """values[slot, :dim] = (ux, uy[, uz])."""
    slot = numba.uint64(slot)          # unsigned: no negative-index wraparound (grid.neighbour)
    values[slot, 0] = ux
    values[slot, 1] = uy
    if dim == 3:
        values[slot, 2] = uz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def kept_as_stored(values, slot, dim):
    """The (ux, uy, uz) ``keep`` stored (uz = 0 in 2D), in the stored type: float32 pair data
    reads as float32 (the solvers compute in the body's type)."""
    slot = numba.uint64(slot)
    uz = as_type_of(0.0, values[slot, 0])
    if dim == 3:
        uz = values[slot, 2]
    return values[slot, 0], values[slot, 1], uz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def gradient_kept(pos, i, other, j, h, c_grad, stored, values, slot, dim):
    """∇ᵢW_spiky of the pair (xᵢ, otherⱼ) in ``dim`` dimensions, computed, and kept in
    values[slot] when ``stored``."""
    gx, gy, gz = spiky_gradient_in(pos, i, other, j, h, c_grad, dim)
    if stored:
        keep(values, slot, dim, gx, gy, gz)
    return gx, gy, gz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def gradient_again(pos, i, other, j, h, c_grad, stored, values, slot, dim):
    """The same gradient in a later pass at the same positions: read back when ``stored``."""
    if stored:
        return kept_as_stored(values, slot, dim)
    return spiky_gradient_in(pos, i, other, j, h, c_grad, dim)
