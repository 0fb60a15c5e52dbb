"""Wall boundary particles for a box domain (Akinci et al. 2012, "Versatile rigid-fluid
coupling for incompressible SPH", ACM TOG 31(4)).

The walls are sampled with the sites of the fluid's own rest lattice that lie just outside the
box, as many layers as the kernel reaches (``ceil(h/spacing) − 1``; one at h = 2 × spacing;
on a close-packed lattice every site within h of the box, the lattice continued).
Akinci's boundary volume ``V_b = 1 / Σ_k W_bk`` over such a lattice is the same for every site,
the volume of one rest-lattice particle, so a fluid particle next to a wall sees the same
density as one deep inside: a still pool is at ρ0 along its floor and walls too.
"""
import math

import numpy as np

from .components import BoundaryParticles
from .grid import sort_by_cell
from .lattice import lattice_kernel_sum, lattice_points


def wall_particles(lo, hi, spacing: float, h: float, density_code: int = 0, kind: str = "cubic"):
    """(positions (M, dim), volumes (M,)) of the boundary particles around the box [lo, hi]."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    dim = lo.shape[0]
    volume = 1.0 / lattice_kernel_sum(spacing, h, dim, density_code, kind)
    if kind != "cubic":
        # the sites of the fluid's own lattice (anchored at lo) outside the box within h of it:
        # the walls continue the lattice, so a particle next to one sees a whole lattice
        sites = lattice_points(lo - h, hi + h, lo, spacing, h, density_code, kind)
        beyond = np.maximum(np.maximum(lo - sites, sites - hi), 0.0)
        near = np.sqrt((beyond * beyond).sum(axis=1)) < h
        outside = np.any(sites < lo, axis=1) | np.any(sites >= hi, axis=1)    # blocks: [lo, hi)
        positions = np.ascontiguousarray(sites[near & outside])
        return positions, np.full(len(positions), volume)
    layers = max(int(math.ceil(h / spacing - 1e-9)) - 1, 1)
    axes, inside = [], []
    for d in range(dim):
        n = int(math.floor((hi[d] - lo[d]) / spacing + 1e-9))
        left = lo[d] - (np.arange(layers, 0, -1) - 0.5) * spacing
        middle = lo[d] + (np.arange(n) + 0.5) * spacing
        right = hi[d] + (np.arange(1, layers + 1) - 0.5) * spacing
        axes.append(np.concatenate([left, middle, right]))
        inside.append(np.concatenate([np.zeros(layers, bool), np.ones(n, bool), np.zeros(layers, bool)]))
    grids = np.meshgrid(*axes, indexing="ij")
    in_grids = np.meshgrid(*inside, indexing="ij")
    interior = np.logical_and.reduce([g for g in in_grids])
    positions = np.stack([g[~interior] for g in grids], axis=1)
    return np.ascontiguousarray(positions), np.full(len(positions), volume)


def walls(domain, spacing, h, density_code, dtype, grid, kind="cubic"):
    """The BoundaryParticles of the box ``domain`` in the particles' ``dtype``, sorted by the
    cells of ``grid``; every one owned by the walls (owner −1)."""
    pos, vol = wall_particles(domain.lo, domain.hi, spacing, h, density_code, kind)
    particles = BoundaryParticles(pos.astype(dtype), vol.astype(dtype),
                                  np.zeros_like(grid.start), np.full(len(pos), -1, np.int64))
    resort(particles, grid)
    return particles


def resort(boundary, grid):
    """Sort the boundary particles (positions, volumes, owners) by cell again, after some
    were added or moved."""
    grid.solver_sorted = False         # lists to the moved boundary: the grid builds them anew
    pos = boundary.position
    order = np.zeros(len(pos), grid.order.dtype)
    sort_by_cell(pos, len(pos), grid.origin, grid.inv_cell, grid.dims, boundary.start,
                 np.zeros_like(grid.fill), np.zeros(len(pos), grid.order.dtype), order)
    boundary.position = np.ascontiguousarray(pos[order])
    boundary.volume = boundary.volume[order].copy()
    boundary.owner = boundary.owner[order].copy()
    if len(boundary.velocity) == len(pos):
        boundary.velocity = np.ascontiguousarray(boundary.velocity[order])
