"""NeighbourGrid: sort particles by cell and build the neighbour lists every substep.

Reordering every per-particle array by cell keeps neighbours close in memory (the passes that
follow read them as nearly contiguous runs). All later passes loop over the lists built here.
A PBF body with ``one_search`` gets its lists from the solver's search on x* the substep before
(systems/pbf.py), and this system then has nothing to do. A body with a ``ListSkin`` keeps
lists that reach h + skin instead and filters each substep's lists from them; it sorts,
reorders and scans the cells again only when some particle has moved half the skin since
(LAMMPS's rule).
"""
import esper
import numba
import numpy as np

from systems.core.components import (BoundaryNeighbours, BoundaryParticles, CellGrid, Density,
                                     Fluid, FluidNeighbours, Kernel, ListSkin, ParticleArray,
                                     Position, Pressure, SleepRows)
from systems.core.grid import (build_layered_lists, build_neighbour_lists, gather_rows, neighbour,
                               sort_awake_by_cell, sort_by_cell, squared_distance)
from systems.core.parallel import parallel_kernel


class NeighbourGrid(esper.Processor):
    """Counting sort by cell (cell size h), reorder, then fluid and boundary neighbour lists."""
    name = "neighbour_grid"
    sleeping_rows = True     # computes only the awake rows' lists (systems/sleep.py)
    requires = (Fluid, Position, Kernel, CellGrid, FluidNeighbours)

    def process(self, dt):
        for ent, (fluid, pos, kernel, grid, fluid_nbrs) in esper.get_components(*self.requires):
            n = fluid.count
            boundary = esper.try_component(ent, BoundaryParticles)
            bnd_nbrs = esper.try_component(ent, BoundaryNeighbours)
            skin = esper.try_component(ent, ListSkin)
            if grid.holds_solver_lists(n):
                continue
            h2 = kernel.h * kernel.h
            if skin is not None and boundary is not None and bnd_nbrs is not None:
                if lists_last(skin, pos.data, n, boundary.position):
                    skin.reuses += 1
                else:                     # reorder swaps each array's data, pos.data too
                    sort_and_reorder(ent, pos, grid, n)
                    build_superset(skin, pos.data, n, fluid.awake, boundary, grid, kernel.h)
                filter_lists(pos.data, fluid.awake, pos.data, h2, skin.fluid, fluid_nbrs)
                filter_lists(pos.data, fluid.awake, boundary.position, h2, skin.walls, bnd_nbrs)
                continue
            sort_and_reorder(ent, pos, grid, n)
            awake = fluid.awake               # sleeping rows get no lists: nothing reads them
            fill_lists(pos.data, awake, pos.data, grid.start, grid, h2, fluid_nbrs)
            if boundary is not None and bnd_nbrs is not None:
                fill_lists(pos.data, awake, boundary.position, boundary.start, grid, h2, bnd_nbrs)


def sort_and_reorder(ent, pos, grid, n):
    """Counting sort of the positions by cell, then every per-particle array in that order.
    With per-particle sleep (``grid.layers`` 2) the sleeping rows go last, and the density
    and pressure move with the rows too: a sleeping row keeps its last ones."""
    fluid = esper.component_for_entity(ent, Fluid)
    moving, layered = n, False
    if fluid.asleep:                  # sleeping rows in place: sort and move the awake ones
        moving = fluid.awake
        sort_awake_by_cell(pos.data, moving, n, grid.origin, grid.inv_cell, grid.dims,
                           grid.start, grid.fill, grid.scratch_cell, grid.order)
    else:
        rows = esper.try_component(ent, SleepRows) if grid.layers == 2 else None
        fluid.asleep = sort_by_cell(pos.data, n, grid.origin, grid.inv_cell, grid.dims,
                                    grid.start, grid.fill, grid.scratch_cell, grid.order,
                                    None if rows is None else rows.data)
        layered = rows is not None    # rows put last take their density and pressure along
    grid.sorted_rows = n
    grid.indirect = False
    grid.solver_sorted = False
    for comp in esper.components_for_entity(ent):
        if isinstance(comp, ParticleArray) and (
                not comp.recomputed or (layered and isinstance(comp, (Density, Pressure)))):
            reorder(comp, grid, n, moving)


def unsorted_drift(skin, n, grid):
    """How far rows may be from the cells the grid sorted them into: half the skin while
    lasting lists hold them unsorted; the solver's corrections since its sort where the
    rows are the solver's (PBF's one_search); else 0 (sorted this substep)."""
    if skin is not None and skin.built_rows == n:
        return 0.5 * skin.skin
    return grid.solver_drift if grid.holds_solver_lists(n) else 0.0


def lists_last(skin, pos, n, wall_pos):
    """Whether the lists of ``skin`` still hold every pair within h: built for these rows, and
    no particle or boundary particle moved more than skin/2 since."""
    if skin.built_rows != n or skin.reference.shape[0] < n or n == 0:
        return False
    if skin.wall_reference.shape != wall_pos.shape:
        return False
    limit = 0.25 * skin.skin * skin.skin
    return (largest_move2(pos, skin.reference, n) <= limit
            and largest_move2(wall_pos, skin.wall_reference, len(wall_pos)) <= limit)


def build_superset(skin, pos, n, awake, boundary, grid, h):
    """Lists within h + skin at the current positions (sorted by cell), kept as the reference;
    the ``awake`` first rows' only (per-particle sleep: the others have none)."""
    reach2 = (h + skin.skin) ** 2
    fill_lists(pos, awake, pos, grid.start, grid, reach2, skin.fluid)
    fill_lists(pos, awake, boundary.position, boundary.start, grid, reach2, skin.walls)
    if skin.reference.shape[0] < pos.shape[0] or skin.reference.dtype != pos.dtype:
        skin.reference = np.zeros_like(pos)
    skin.reference[:n] = pos[:n]
    skin.wall_reference = boundary.position.copy()
    skin.built_rows = n
    skin.builds += 1


@parallel_kernel()
def largest_move2(pos, ref, n):
    """max over rows of |pos − ref|² (a max: the same whatever the thread count)."""
    most = 0.0
    for i in numba.prange(n):
        d2 = 0.0
        for d in range(pos.shape[1]):
            t = pos[i, d] - ref[i, d]
            d2 += t * t
        most = max(most, d2)
    return most


@parallel_kernel()
def filter_within(pos, n, other, h2, s_index, s_count, index, count):
    """Row i's entries of the lists (s_index, s_count) that lie within h now, in their order;
    returns the longest (written as build_neighbour_lists)."""
    stride = index.shape[1]
    flat = index.reshape(-1)
    three_d = pos.shape[1] == 3
    most = 0
    for i in numba.prange(n):
        px = pos[i, 0]
        py = pos[i, 1]
        pz = pos[i, pos.shape[1] - 1]
        first = numba.uint64(i) * numba.uint64(stride)
        k = 0
        for m in range(s_count[i]):
            j = neighbour(s_index, i, m)
            r2 = squared_distance(px, py, pz, other, j, three_d)
            if k < stride:
                flat[first + numba.uint64(k)] = j
            k += r2 < h2
        count[i] = min(k, stride)
        most = max(most, k)
    return most


def filter_lists(pos, n, other, h2, superset, nbrs):
    """nbrs = the pairs of ``superset`` within h; the stride grows (and narrows) as in fill_lists."""
    if nbrs.count.shape[0] < pos.shape[0]:
        nbrs.count = np.zeros(pos.shape[0], np.int32)
    most = filter_within(pos, n, other, h2, superset.index, superset.count, nbrs.index, nbrs.count)
    fit = int(most + most // 4 + nbrs.headroom)
    if most > nbrs.index.shape[1]:
        nbrs.index = np.zeros((nbrs.index.shape[0], fit), np.int32)
        filter_within(pos, n, other, h2, superset.index, superset.count, nbrs.index, nbrs.count)
    elif 3 * fit < 2 * nbrs.index.shape[1]:
        nbrs.index = np.ascontiguousarray(nbrs.index[:, :fit])


def reorder(comp, grid, n, moving=None):
    """Gather comp.data's rows into a spare array of the same shape, then swap the two; only
    the ``moving`` first where the rest keep their places (per-particle sleep: copied)."""
    key = (comp.data.dtype, comp.data.shape)
    spare = grid.spares.get(key)
    if spare is None:
        spare = np.empty_like(comp.data)
    moving = n if moving is None else moving
    gather_rows(comp.data, grid.order, moving, spare)
    if moving < n:
        spare[moving:n] = comp.data[moving:n]
    grid.spares[key] = comp.data
    comp.data = spare


def fill_lists(pos, n, other, other_start, grid, h2, nbrs, drift=0.0):
    """Build nbrs for rows 0..n-1; on overflow grow the stride to fit and build again. A stride
    over 1.5 times what the lists need is narrowed, keeping every list: boundary lists start at
    the fluid stride though only particles at a wall have any, and lists are most of the memory
    per particle. The stride is the fullest list plus a quarter plus the list type's headroom.
    ``drift``: how far rows may have moved since the sort (build_neighbour_lists)."""
    if nbrs.count.shape[0] < pos.shape[0]:
        nbrs.count = np.zeros(pos.shape[0], np.int32)
    if nbrs.index.shape[0] < pos.shape[0]:
        nbrs.index = np.zeros((pos.shape[0], nbrs.index.shape[1]), np.int32)
    # a start in two layers of cells (per-particle sleep's): both scanned
    layered = other_start.shape[0] > int(grid.dims[0] * grid.dims[1] * grid.dims[2]) + 1
    build = build_layered_lists if layered else build_neighbour_lists
    most = build(pos, n, other, other_start, grid.origin, grid.inv_cell, grid.dims, h2,
                 nbrs.index, nbrs.count, drift)
    fit = int(most + most // 4 + nbrs.headroom)
    if most > nbrs.index.shape[1]:
        nbrs.index = np.zeros((nbrs.index.shape[0], fit), np.int32)
        build(pos, n, other, other_start, grid.origin, grid.inv_cell, grid.dims, h2,
              nbrs.index, nbrs.count, drift)
    elif 3 * fit < 2 * nbrs.index.shape[1]:
        nbrs.index = np.ascontiguousarray(nbrs.index[:, :fit])
