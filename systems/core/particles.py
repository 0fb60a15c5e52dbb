"""Adding and removing particle rows of a fluid body, for the API (``Simulation.add_block``)
and for systems that change the particle count while running (emitters, drains).

A body's per-particle data are its ``ParticleArray`` components; rows ``0..Fluid.count-1`` are
live. Adding fills free rows, growing every array (and the grid's and neighbour lists'
per-row scratch) by doubling when full; removing compacts the live rows. Both keep the same
component objects and dtypes, so esper's query cache stays valid and no kernel recompiles.
"""
import numpy as np

from .components import (CellGrid, Domain, Fluid, ListSkin, Mass, NeighbourList,
                         ParticleArray, ParticleId, Phase, Position, Velocity)


def _find(components, kind):
    return [c for c in components if isinstance(c, kind)]


def reserve(components, needed):
    """Grow every per-particle array of the body (its component list) to ``needed`` rows."""
    fluid = _find(components, Fluid)[0]
    cap = fluid.capacity
    if needed <= cap:
        return
    new_cap = max(needed, 2 * cap, 256)
    for comp in _find(components, ParticleArray):
        grown = np.zeros((new_cap,) + comp.data.shape[1:], comp.data.dtype)
        grown[:cap] = comp.data[:cap]
        comp.data = grown
    for grid in _find(components, CellGrid):
        order = np.zeros(new_cap, grid.order.dtype)
        order[:cap] = grid.order[:cap]      # the last sort's, which the queries still read
        grid.order = order
        grid.scratch_cell = np.zeros(new_cap, grid.scratch_cell.dtype)
        grid.spares.clear()
    lasting = [(s.fluid, s.walls) for s in _find(components, ListSkin)]
    for nbrs in _find(components, NeighbourList) + [n for pair in lasting for n in pair]:
        nbrs.index = np.zeros((new_cap, nbrs.index.shape[1]), np.int32)
        nbrs.count = np.zeros(new_cap, np.int32)
    for skin in _find(components, ListSkin):
        skin.reference = np.zeros((new_cap,) + skin.reference.shape[1:], skin.reference.dtype)
        skin.built_rows = -1
    fluid.capacity = new_cap


def append(components, positions, velocities, mass, phase=0):
    """Add rows at ``positions`` (k, dim) with ``velocities`` and per-particle ``mass`` (kg),
    of material ``phase`` (an index into the body's ``Phase.materials``; only 0, the body's
    own, on a body without a Phase); every other per-particle quantity starts at 0.
    Positions are clamped inside the domain as the arrays' dtype holds it. Returns k."""
    fluid = _find(components, Fluid)[0]
    phases = _find(components, Phase)
    if phase != 0 and not phases:
        raise ValueError(f"material index {phase} on a body of one material (no Phase component)")
    n0, k = fluid.count, len(positions)
    reserve(components, n0 + k)
    rows = slice(n0, n0 + k)
    for comp in _find(components, ParticleArray):
        comp.data[rows] = 0
    pos = _find(components, Position)[0].data
    pos[rows] = positions
    domain = _find(components, Domain)
    if domain:
        lo, hi = domain[0].inner(pos.dtype)
        np.clip(pos[rows], lo, hi, out=pos[rows])
    _find(components, Velocity)[0].data[rows] = velocities
    _find(components, Mass)[0].data[rows] = mass
    if phases:
        phases[0].data[rows] = phase
    _find(components, ParticleId)[0].data[rows] = np.arange(fluid.next_id, fluid.next_id + k)
    fluid.count += k
    fluid.next_id += k
    _rows_changed(components)
    return k


def remove(components, keep):
    """Drop the live rows where the boolean ``keep`` (length Fluid.count) is False, keeping
    the order of the others. Returns how many were removed."""
    fluid = _find(components, Fluid)[0]
    n = fluid.count
    kept = int(np.count_nonzero(keep))
    if kept == n:
        return 0
    for comp in _find(components, ParticleArray):
        comp.data[:kept] = comp.data[:n][keep]
    fluid.count = kept
    for grid in _find(components, CellGrid):
        grid.sorted_rows = -1          # the rows moved: the cell starts no longer describe them
    _rows_changed(components)
    return n - kept


def _rows_changed(components):
    """Lasting neighbour lists no longer describe the rows: built anew at the next substep;
    sleeping rows are no longer all at the end: every row computes until the grid sorts."""
    for fluid in _find(components, Fluid):
        fluid.asleep = 0
    for skin in _find(components, ListSkin):
        skin.built_rows = -1


__all__ = ["reserve", "append", "remove"]
