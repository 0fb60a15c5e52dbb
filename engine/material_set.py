"""The materials of one fluid body: which may join it, each one's particle mass, and the
``Phase`` component (each particle's material) a body of several carries.

A body of one material has no Phase and its systems run their single-material kernels; the
second material to join adds the Phase, and the several-materials kernels take over.
"""
import numpy as np

from systems.core import materials
from systems.core.components import Phase
from systems.core.grid import INDEX, build_neighbour_lists, sort_by_cell
from systems.core.materials import FluidMaterial
from systems.core.materials import material as resolve_material

from .body import FluidBody


class MaterialSet:
    """The body's materials by index (0: its own) and their particle masses (kg)."""

    def __init__(self, body: FluidBody, own: FluidMaterial, solver: str, spacing: float):
        self.body = body
        self.own = own
        self.solver = solver
        self.spacing = spacing
        self.list = [own]                   # index k: Phase k
        self.masses = [own.rest_density / body.lattice_sum]
        self.phase: Phase | None = None     # the Phase component, once a second material comes

    def resolve(self, material) -> FluidMaterial:
        """The FluidMaterial ``material`` names (None: the body's own), refused with a
        ValueError if it cannot join this body; changes nothing."""
        if material is None:
            return self.own
        fluid = resolve_material(material)
        if fluid in self.list:
            return fluid
        same_name = [m for m in self.list if m.name == fluid.name]
        if same_name:
            raise ValueError(f"material {fluid.name!r} differs from the body's material of the "
                             f"same name ({same_name[0]}); give it another name")
        if self.solver == "wcsph":
            fixed = [m.name for m in self.list + [fluid] if m.stiffness is not None]
            if fixed:
                raise ValueError(f"material {fluid.name!r} cannot join this wcsph body: its "
                                 "materials share one sound speed, and "
                                 f"{', '.join(map(repr, fixed))} fixes its own stiffness")
        return fluid

    def add(self, fluid: FluidMaterial) -> tuple[int, bool]:
        """(index of ``fluid``, whether it is new), adding it and the Phase where needed."""
        if fluid in self.list:
            return self.list.index(fluid), False
        self.list.append(fluid)
        self.masses.append(fluid.rest_density / self.body.lattice_sum)
        phase = self.phase
        if phase is None:
            phase = self.phase = Phase(np.zeros(self.body.fluid.capacity, np.int32))
            self.body.arrays["phase"] = phase
            self.body.attach(phase)
        phase.materials = tuple(self.list)
        phase.rest_density, phase.viscosity, phase.pair_viscosity = materials.tables(self.list)
        return len(self.list) - 1, True

    def ids(self):
        """(N,) int32: each particle's index into the list, a copy."""
        if self.phase is None:
            return np.zeros(self.body.count, np.int32)
        return self.body.rows("phase")

    # --- refusing overlaps --------------------------------------------------------------
    def _others(self, fluid):
        """(positions, material indices) of the live particles whose material is not
        ``fluid``."""
        index = self.list.index(fluid) if fluid in self.list else -1
        ids = self.ids()
        other = ids != index
        return self.body.live("position")[other], ids[other]

    def refuse_overlap_box(self, fluid, clipped_lo, clipped_hi, lo, hi):
        """ValueError if particles of another material lie inside the block (a quarter
        spacing in from its faces, so a block laid against another is fine)."""
        others, ids = self._others(fluid)
        q = 0.25 * self.spacing
        inside = np.all((others > clipped_lo + q) & (others < clipped_hi - q), axis=1)
        if np.any(inside):
            names = ", ".join(repr(self.list[k].name) for k in np.unique(ids[inside]))
            raise ValueError(f"block [{lo.tolist()}, {hi.tolist()}] of {fluid.name!r} overlaps "
                             f"{int(inside.sum())} particle(s) of {names} already there: "
                             "blocks of different materials must not overlap")

    def refuse_overlap_points(self, fluid, points):
        """ValueError if any of ``points`` comes within half a spacing of a particle of
        another material."""
        others, _ = self._others(fluid)
        if len(others) == 0 or len(points) == 0:
            return
        others = np.ascontiguousarray(others, np.float64)
        points = np.ascontiguousarray(points, np.float64)
        grid = self.body.grid
        start = np.zeros_like(grid.start)
        order = np.zeros(len(others), INDEX)
        sort_by_cell(others, len(others), grid.origin, grid.inv_cell, grid.dims, start,
                     np.zeros_like(grid.fill), np.zeros(len(others), INDEX), order)
        others = np.ascontiguousarray(others[order])
        count = np.zeros(len(points), np.int32)
        build_neighbour_lists(points, len(points), others, start, grid.origin, grid.inv_cell,
                              grid.dims, (0.5 * self.spacing) ** 2,
                              np.zeros((len(points), 1), np.int32), count)
        if np.any(count > 0):
            k = int(np.argmax(count > 0))
            raise ValueError(f"positions: {int((count > 0).sum())} particle(s) of {fluid.name!r} "
                             "within half a spacing of particles of another material, first row "
                             f"{k} at {points[k].tolist()}: materials must not overlap")
