"""NeighbourGrid: sort particles by cell and build the neighbour lists every substep.

Reordering every per-particle array by cell keeps neighbours close in memory (the passes that
follow read them as nearly contiguous runs). All later passes loop over the lists built here.
"""
import esper
import numpy as np

from systems.core.components import (BoundaryNeighbours, BoundaryParticles, CellGrid, Fluid,
                               FluidNeighbours, Kernel, ParticleArray, Position)
from systems.core.grid import build_neighbour_lists, gather_rows, sort_by_cell


class NeighbourGrid(esper.Processor):
    """Counting sort by cell (cell size h), reorder, then fluid and boundary neighbour lists."""
    name = "neighbour_grid"
    requires = (Fluid, Position, Kernel, CellGrid, FluidNeighbours)

    def process(self, dt):
        for ent, (fluid, pos, kernel, grid, fluid_nbrs) in esper.get_components(*self.requires):
            n = fluid.count
            sort_by_cell(pos.data, n, grid.origin, grid.inv_cell, grid.dims, grid.start,
                         grid.fill, grid.scratch_cell, grid.order)
            grid.sorted_rows = n
            for comp in esper.components_for_entity(ent):
                if isinstance(comp, ParticleArray) and not comp.recomputed:
                    reorder(comp, grid, n)
            h2 = kernel.h * kernel.h
            fill_lists(pos.data, n, pos.data, grid.start, grid, h2, fluid_nbrs)
            boundary = esper.try_component(ent, BoundaryParticles)
            bnd_nbrs = esper.try_component(ent, BoundaryNeighbours)
            if boundary is not None and bnd_nbrs is not None:
                fill_lists(pos.data, n, boundary.position, boundary.start, grid, h2, bnd_nbrs)


def reorder(comp, grid, n):
    """Gather comp.data's rows into a spare array of the same shape, then swap the two."""
    key = (comp.data.dtype, comp.data.shape)
    spare = grid.spares.get(key)
    if spare is None:
        spare = np.empty_like(comp.data)
    gather_rows(comp.data, grid.order, n, spare)
    grid.spares[key] = comp.data
    comp.data = spare


def fill_lists(pos, n, other, other_start, grid, h2, nbrs):
    """Build nbrs for rows 0..n-1; on overflow grow the stride to fit and build again. A stride
    over 1.5 times what the lists need is narrowed, keeping every list: boundary lists start at
    the fluid stride though only particles at a wall have any, and lists are most of the memory
    per particle. The stride is the fullest list plus a quarter plus the list type's headroom."""
    most = build_neighbour_lists(pos, n, other, other_start, grid.origin, grid.inv_cell,
                                 grid.dims, h2, nbrs.index, nbrs.count)
    fit = int(most + most // 4 + nbrs.headroom)
    if most > nbrs.index.shape[1]:
        nbrs.index = np.zeros((nbrs.index.shape[0], fit), np.int32)
        build_neighbour_lists(pos, n, other, other_start, grid.origin, grid.inv_cell,
                              grid.dims, h2, nbrs.index, nbrs.count)
    elif 3 * fit < 2 * nbrs.index.shape[1]:
        nbrs.index = np.ascontiguousarray(nbrs.index[:, :fit])
