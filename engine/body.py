"""The fluid body: one esper entity, in a world of its own, whose components hold every
particle row (struct of arrays) and the body's fixed data (kernel, domain, grid, walls).

``FluidBody`` builds those components from the resolved settings and owns the particle rows:
appending, reserving, removing and copying them out. It knows nothing of materials, effects
or time stepping; ``Simulation`` combines it with the parts that do.
"""
import itertools
import math

import esper
import numpy as np

from systems.core import boundary, particles
from systems.core.components import (Acceleration, BoundaryNeighbours, CellGrid, Density,
                                     Domain, Fluid, FluidNeighbours, Gravity, Kernel, Mass,
                                     Material, ParticleArray, ParticleId, Position, Pressure, StepControl,
                                     Velocity, Walls)
from systems.core.grid import INDEX, grid_shape
from systems.core.kernels import constants, density_constant
from systems.core.lattice import lattice_kernel_sum, spiky_gradient_normalisation

from .settings import Settings
from .world import WorldSwitch

_world_ids = itertools.count()


class FluidBody:
    """The entity, its world and its components (see systems.core.components)."""

    def __init__(self, s: Settings):
        dim, h, spacing = s.dim, s.h, s.spacing
        self.world = f"flot-{next(_world_ids)}"
        self.entity: int | None = None
        self.mirrors: list[tuple[str, int]] = []    # (game world, entity) where it is embedded
        k = constants(h, dim)
        self.lattice = s.lattice
        gamma = spiky_gradient_normalisation(spacing, h, dim, s.density_code, s.lattice)
        self.kernel = Kernel(h, spacing, s.density_code, density_constant(s.density_code, h, dim),
                             k.spiky_grad / gamma, k.viscosity_laplacian, gamma, dim)
        self.fluid = Fluid(dim=dim)
        self.domain = Domain(np.zeros(dim), s.box)
        self.gravity = Gravity(s.gravity)
        self.control = StepControl(cfl=s.cfl, max_substeps=s.max_substeps, max_dt=s.max_dt,
                                   min_dt=s.min_dt)
        # m = ρ0 × the rest lattice's volume 1/ΣW, so every material is at its ρ0 at rest
        self.lattice_sum = lattice_kernel_sum(spacing, h, dim, s.density_code)
        self.dtype = s.dtype
        f = s.dtype
        self.arrays: dict[str, ParticleArray] = dict(
            position=Position(np.zeros((0, dim), f)), velocity=Velocity(np.zeros((0, dim), f)),
            mass=Mass(np.zeros(0, f)), ids=ParticleId(np.zeros(0, np.int64)),
            density=Density(np.zeros(0, f)), pressure=Pressure(np.zeros(0, f)),
            acceleration=Acceleration(np.zeros((0, dim), f)))
        origin, dims = grid_shape(self.domain.lo, self.domain.hi, h)
        cells = int(np.prod(dims))
        self.grid = CellGrid(origin, 1.0 / h, dims, np.zeros(cells + 1, INDEX),
                             np.zeros(cells, INDEX), np.zeros(0, INDEX), np.zeros(0, INDEX))
        # neighbours at rest, plus room for some compression (lists grow when they must)
        stride = int(1.2 * (math.pi * (h / spacing) ** 2 if dim == 2
                            else 4.0 / 3.0 * math.pi * (h / spacing) ** 3)) + 4
        self.neighbours = FluidNeighbours(np.zeros((0, stride), np.int32), np.zeros(0, np.int32))
        self.boundary_neighbours = BoundaryNeighbours(np.zeros((0, stride), np.int32),
                                                      np.zeros(0, np.int32))
        self.boundary = boundary.walls(self.domain, spacing, h, s.density_code, s.dtype, self.grid,
                                       s.lattice)
        self.components = [self.fluid, self.kernel, Material(s.material.name, s.material.rest_density),
                           self.domain, Walls(s.restitution, s.friction), self.gravity,
                           self.control, self.grid, self.neighbours, self.boundary,
                           self.boundary_neighbours, *self.arrays.values()]

    def create(self, extra, processor):
        """Create the entity with the body's components and ``extra``, and register the
        entry ``processor`` in the body's world."""
        processor.world = self.world
        with self.in_world():
            self.entity = esper.create_entity(*self.components, *extra)
            esper.add_processor(processor)

    def in_world(self) -> WorldSwitch:
        return WorldSwitch(self.world)

    # --- components ---------------------------------------------------------------------
    def _everywhere(self):
        """(world, entity) of the body itself and of each copy embedded in a game's world."""
        return [(self.world, self.entity), *self.mirrors]

    def attach(self, component):
        for world, entity in self._everywhere():
            with WorldSwitch(world):
                esper.add_component(entity, component)
        return component

    def detach(self, kind):
        for world, entity in self._everywhere():
            with WorldSwitch(world):
                if esper.has_component(entity, kind):
                    esper.remove_component(entity, kind)

    def try_component(self, kind):
        with self.in_world():
            return esper.try_component(self.entity, kind)

    def component(self, kind):
        if not isinstance(kind, type):
            raise TypeError(f"component takes a component class, got {kind!r}")
        with self.in_world():
            if not esper.has_component(self.entity, kind):
                raise ValueError(f"this fluid has no {kind.__name__} component")
            return esper.component_for_entity(self.entity, kind)

    def all_components(self):
        with self.in_world():
            return esper.components_for_entity(self.entity)

    # --- particle rows ------------------------------------------------------------------
    @property
    def count(self) -> int:
        return self.fluid.count

    def rows(self, key):
        """A copy of the live rows of the array ``key`` ("position", "velocity", ...)."""
        return self.arrays[key].data[: self.fluid.count].copy()

    def live(self, key):
        """The live rows of the array ``key`` themselves (no copy: read only)."""
        return self.arrays[key].data[: self.fluid.count]

    def append(self, points, velocities, mass, phase=0):
        return particles.append(self.all_components(), points, velocities, mass, phase)

    def reserve(self, needed):
        """Grow every per-particle array to hold ``needed`` rows (same objects, same dtypes)."""
        particles.reserve(self.all_components(), needed)

    def remove(self, keep):
        """Keep the rows where ``keep`` is True; returns how many went."""
        return particles.remove(self.all_components(), keep)

    def add_boundary(self, positions, owner=-1):
        """Add boundary particles (on the fluid's rest lattice, so their Akinci volume is the
        lattice's, as for the walls) and re-sort them by cell."""
        b = self.boundary
        pos = np.concatenate([b.position, np.asarray(positions, self.dtype)])
        vol = np.concatenate([b.volume, np.full(len(positions), b.volume[0], self.dtype)])
        own = np.concatenate([b.owner, np.full(len(positions), owner, np.int64)])
        if b.moving:
            b.velocity = np.concatenate([b.velocity, np.zeros((len(positions), b.velocity.shape[1]),
                                                              b.velocity.dtype)])
        b.position, b.volume, b.owner = pos, vol, own
        boundary.resort(b, self.grid)

    def keep_boundary(self, keep):
        """Keep only the boundary particles where ``keep`` (a boolean per row) and re-sort."""
        b = self.boundary
        if b.moving:
            b.velocity = np.ascontiguousarray(b.velocity[keep])
        b.position = np.ascontiguousarray(b.position[keep])
        b.volume, b.owner = b.volume[keep], b.owner[keep]
        boundary.resort(b, self.grid)

    def embed_in_current_world(self, processor, priority):
        """Give the caller's current world an entity holding the body's own component objects
        (so the game's processors see the fluid) and ``processor`` at ``priority``. The body
        keeps its own world, where its systems run: see engine.schedule.FluidProcessor."""
        target = esper.current_world
        if any(world == target for world, _ in self.mirrors):
            raise ValueError(f"the simulation is already embedded in the world {target!r}")
        entity = esper.create_entity(*self.all_components())
        esper.add_processor(processor, priority)
        self.mirrors.append((target, entity))

    def close(self, processor):
        """Delete the body's world, its copies in game worlds and ``processor`` there."""
        for world, entity in self.mirrors:
            if world in esper.list_worlds():
                with WorldSwitch(world):
                    esper.delete_entity(entity, immediate=True)
                    # by instance: esper.remove_processor goes by type, and every
                    # simulation's entry processor has the same type
                    if processor in esper._processors:
                        esper._processors.remove(processor)
        self.mirrors = []
        if self.world in esper.list_worlds() and esper.current_world != self.world:
            esper.delete_world(self.world)
