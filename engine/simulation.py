"""Simulation: one body of fluid in a box, in an esper world of its own.

The fluid is one esper entity whose components (systems.core.components) hold all particle data;
``step`` runs the schedule (engine.schedule) in that world and switches back to the caller's
world afterwards. ``engine.embed`` (engine/embedding.py) moves the fluid into the caller's world instead, so a game drives
it with its own ``esper.process``.
"""
import itertools
import math

import esper
import numpy as np

from systems.core import boundary, checks, materials, particles
from systems.core.lattice import lattice_kernel_sum, spiky_gradient_normalisation
from systems.core.components import (WCSPH, Acceleration, BoundaryNeighbours, CellGrid, Density, Domain,
                         Fluid, FluidNeighbours, Gravity, Kernel, Mass, Material, ParticleId,
                         Phase, Position, Pressure, StepControl, Stirrer, Velocity, Walls)
from systems.core.grid import INDEX, build_neighbour_lists, grid_shape, sort_by_cell
from systems.core.kernels import DENSITY_KERNELS, constants, density_constant
from systems.core.materials import material as resolve_material
from systems.registry import EFFECTS, REGISTRY
from systems.stir import MODES
from systems.viscosity_force import VISCOSITY_SOLVERS, attach_viscosity, viscosity_components
from systems.xsph import XSPH

from .presets import PRESETS, SOLVER_DEFAULTS
from .world import WorldSwitch
from .schedule import SOLVERS, FluidProcessor, StepInfo, solver_settings_class

STANDARD_GRAVITY = 9.81
STATE_EQUATIONS = {"linear": 1.0, "tait": 7.0}

_world_ids = itertools.count()


class Simulation:
    """A box of SPH fluid (SI units: m, s, kg/m³, Pa·s).

    Parameters
    ----------
    dim : 2 or 3.
    domain : box size per axis (metres), from the origin. Axis 1 (y) is up.
    spacing : particle spacing of blocks (m). The kernel support h defaults to 2 × spacing.
    solver : pressure solver, a key of ``engine.schedule.SOLVERS``: "wcsph" (default),
        "dfsph" or "pbf".
    preset : "fast", "balanced" or "accurate" (engine.presets): a solver with its settings;
        any of solver, cfl, max_substeps, max_dt, solver_options given too overrides it.
    material : the body's own fluid, a name of ``systems.core.materials.MATERIALS`` or a
        FluidMaterial: what blocks are made of unless ``add_block(material=...)`` names another
        (several materials share the body, its neighbour grid and its solver, and interact).
    gravity : vector (m/s²); default 9.81 down axis 1.
    cfl : λ in dt ≤ λ h / (c + |v|max), with h the support radius (c = 0 for DFSPH and PBF).
        Defaults: WCSPH 0.15 (stable to about 0.2), DFSPH 0.4, PBF 0.5.
    max_substeps : cap on substeps per frame (WCSPH 500: a 1/60 s frame at h = 0.02 m needs
        about 350 WCSPH substeps; DFSPH 100; PBF 8). Frames that need more run in slow motion.
    max_dt : largest substep (s); DFSPH and PBF default to 1/120.
    solver_options : the solver's own settings, e.g. {"tolerance": 0.1} for DFSPH (percent
        mean density error; see systems/dfsph.py) or {"iterations": 4} for PBF.
    state_equation : "linear" (p = c²(ρ − ρ0)) or "tait" (γ = 7).
    sound_speed : WCSPH sound speed c (m/s). Default: 10·√(2 g H) with H the height of the
        highest fluid above the floor (Monaghan's c ≥ 10 v_max for the fastest a fall from H
        can produce, so density errors stay near 1 %), updated as blocks are added; a
        material's fixed stiffness k gives c = √k instead.
    artificial_viscosity : Monaghan's α for WCSPH (default 0.02) — damps acoustic jitter.
    restitution, friction : wall collision response (see systems.collision).
    density_kernel : "spiky" (default, consistent with the spiky pressure gradient) or "poly6"
        (Müller et al. 2003's choice; measured unstable in confined water, see systems.core.kernels).
    xsph : XSPH velocity smoothing strength c (systems/xsph.py); default 0.02 for DFSPH and
        PBF, 0 (off: WCSPH has artificial viscosity) for WCSPH.
    viscosity : simulate the materials' viscosity (default True; scene files turn it on with
        an ``[effects.viscosity]`` table, see engine.scene_file).
    viscosity_solver : "auto" (default), "explicit" or "implicit". Explicit viscosity
        (systems/viscosity_force.py) is cheap but stable only for dt ≤ 0.125 h² ρ0/μ, a limit
        the substeps then obey; implicit (systems/viscosity_implicit.py, Weiler et al. 2018)
        costs a CG solve per substep and has no limit. "auto" picks explicit when its limit is
        no shorter than the substep the scene takes anyway (see engine.viscosity); with several
        materials, for the most viscous.
    dtype : "float64" (default) or "float32" for positions, velocities, masses, densities,
        pressures and accelerations (solver scratch stays float64): half the memory; aggregates agree within the stability
        suite's stated tolerance (tests/test_stability.py).
    capacity : particle rows to reserve up front (they grow as needed anyway).
    """

    def __init__(self, dim=2, domain=(4.0, 3.0), spacing=0.02, solver=None, *, preset=None,
                 h=None, material="water", gravity=None, cfl=None, max_substeps=None,
                 max_dt=None, state_equation="linear", sound_speed=None,
                 artificial_viscosity=0.02, restitution=0.0, friction=0.0,
                 density_kernel="spiky", solver_options=None, xsph=None, capacity=0,
                 viscosity_solver="auto", dtype="float64", viscosity=True):
        if dim not in (2, 3) or isinstance(dim, bool):
            raise ValueError(f"dim must be 2 or 3, got {dim!r}")
        box = checks.vector("domain", domain, dim)
        if np.any(box <= 0):
            raise ValueError(f"domain sizes must be > 0 m, got {box.tolist()}")
        spacing = checks.number("spacing", spacing, positive=True)
        h = 2.0 * spacing if h is None else checks.number("h", h, positive=True)
        if h < spacing:
            raise ValueError(f"h ({h} m) must be at least the spacing ({spacing} m)")
        if np.any(box < 2.0 * spacing):
            raise ValueError(f"domain {box.tolist()} is smaller than two spacings ({spacing} m)")
        chosen = {}
        if preset is not None:
            chosen = dict(PRESETS[checks.choice("preset", preset, PRESETS)])
        solver = solver if solver is not None else chosen.get("solver", "wcsph")
        checks.choice("solver", solver, SOLVERS)
        if chosen.get("solver", solver) != solver:   # another solver: the preset's knobs don't apply
            chosen = {}
        defaults = dict(SOLVER_DEFAULTS[solver], **{k: v for k, v in chosen.items() if k != "solver"})
        cfl = defaults["cfl"] if cfl is None else cfl
        max_substeps = defaults["max_substeps"] if max_substeps is None else max_substeps
        max_dt = defaults["max_dt"] if max_dt is None else checks.number("max_dt", max_dt, positive=True)
        options = dict(defaults.get("solver_options", {}))
        if solver_options is not None:
            if not isinstance(solver_options, dict):
                raise TypeError(f"solver_options must be a dict, got {type(solver_options).__name__}")
            options.update(solver_options)
        settings = None
        if solver != "wcsph":       # WCSPH's settings are this constructor's own arguments
            settings = solver_settings_class(solver).from_options(**options)
        elif options:
            raise ValueError(f"wcsph takes no solver_options (got {sorted(options)}); its "
                             "settings are sound_speed, state_equation, artificial_viscosity")
        body = resolve_material(material)
        g = np.zeros(dim)
        g[1] = -STANDARD_GRAVITY
        if gravity is not None:
            g = checks.vector("gravity", gravity, dim)
        cfl = checks.number("cfl", cfl, positive=True, maximum=1.0)
        max_substeps = checks.integer("max_substeps", max_substeps, minimum=1)
        checks.choice("state_equation", state_equation, STATE_EQUATIONS)
        if sound_speed is not None:
            sound_speed = checks.number("sound_speed", sound_speed, positive=True)
        alpha = checks.number("artificial_viscosity", artificial_viscosity, non_negative=True)
        restitution = checks.number("restitution", restitution, non_negative=True, maximum=1.0)
        friction = checks.number("friction", friction, non_negative=True)
        capacity = checks.integer("capacity", capacity, minimum=0)
        density_code = DENSITY_KERNELS[checks.choice("density_kernel", density_kernel, DENSITY_KERNELS)]
        checks.choice("viscosity_solver", viscosity_solver, VISCOSITY_SOLVERS)
        float_type = checks.float_type("dtype", dtype)

        self.dim = dim
        self.spacing = spacing
        self.h = h
        self.solver = solver
        self.preset = preset
        self._world = f"flot-{next(_world_ids)}"
        self._stirrer = self._stirrer_entity = None
        self._processor = FluidProcessor(solver)

        k = constants(h, dim)
        gamma = spiky_gradient_normalisation(spacing, h, dim, density_code)
        self._kernel = Kernel(h, spacing, density_code, density_constant(density_code, h, dim),
                              k.spiky_grad / gamma, k.viscosity_laplacian, gamma, dim)
        self._material = body
        self._materials = [body]           # index k: Phase k (0 the body's own)
        self._phase = None                 # the Phase component, once a second material comes
        self._fluid = Fluid(dim=dim)
        self._domain = Domain(np.zeros(dim), box)
        self._gravity = Gravity(g)
        self._control = StepControl(cfl=cfl, max_substeps=max_substeps, max_dt=max_dt,
                                    min_dt=min(defaults["min_dt"], max_dt))
        # m = ρ0 × the rest lattice's volume 1/ΣW, so every material is at its ρ0 at rest
        self._lattice_sum = lattice_kernel_sum(spacing, h, dim, density_code)
        self._rest_mass = body.rest_density / self._lattice_sum
        self._masses = [self._rest_mass]
        self.dtype = float_type
        f = float_type
        self._arrays = dict(
            position=Position(np.zeros((0, dim), f)), velocity=Velocity(np.zeros((0, dim), f)),
            mass=Mass(np.zeros(0, f)), ids=ParticleId(np.zeros(0, np.int64)),
            density=Density(np.zeros(0, f)), pressure=Pressure(np.zeros(0, f)),
            acceleration=Acceleration(np.zeros((0, dim), f)))
        origin, dims = grid_shape(self._domain.lo, self._domain.hi, h)
        cells = int(np.prod(dims))
        self._grid = CellGrid(origin, 1.0 / h, dims, np.zeros(cells + 1, INDEX),
                              np.zeros(cells, INDEX), np.zeros(0, INDEX), np.zeros(0, INDEX))
        # neighbours at rest, plus room for some compression (lists grow when they must)
        stride = int(1.2 * (math.pi * (h / spacing) ** 2 if dim == 2
                            else 4.0 / 3.0 * math.pi * (h / spacing) ** 3)) + 4
        self._neighbours = FluidNeighbours(np.zeros((0, stride), np.int32), np.zeros(0, np.int32))
        self._boundary_neighbours = BoundaryNeighbours(np.zeros((0, stride), np.int32),
                                                       np.zeros(0, np.int32))
        self._boundary = boundary.walls(self._domain, spacing, h, density_code, self.dtype, self._grid)
        components = [self._fluid, self._kernel, Material(body.name, body.rest_density),
                      self._domain, Walls(restitution, friction), self._gravity, self._control,
                      self._grid, self._neighbours, self._boundary, self._boundary_neighbours,
                      *self._arrays.values()]
        if not isinstance(viscosity, bool):
            raise TypeError(f"viscosity must be True or False, got {viscosity!r}")
        self._sound_speed_given = sound_speed
        self._planned_height = 0.0
        self._effects = []
        self._viscosity_choice = viscosity_solver if viscosity else None
        if viscosity and body.viscosity > 0:
            components.extend(viscosity_components(self, viscosity_solver))
            self._effects.append("viscosity")
        if solver == "wcsph":
            self._eos = WCSPH(sound_speed or 1.0, STATE_EQUATIONS[state_equation], alpha,
                              auto_sound_speed=sound_speed is None and body.stiffness is None)
            if body.stiffness is not None:
                self._eos.sound_speed = math.sqrt(body.stiffness)
            components.append(self._eos)
        if settings is not None:
            components.append(settings)
            components.extend(getattr(settings, "particle_arrays", lambda d: [])(dim))
        if xsph is None:
            xsph = 0.0 if solver == "wcsph" else 0.02
        xsph = checks.number("xsph", xsph, non_negative=True)
        if xsph > 0.0:
            components.append(XSPH(xsph))
        self._settings = settings if settings is not None else getattr(self, "_eos", None)
        with self._in_world():
            self._entity = esper.create_entity(*components)
            esper.add_processor(self._processor)
        self._update_sound_speed()
        if capacity:
            self._reserve(capacity)

    # --- building ------------------------------------------------------------------------
    def add_block(self, lo, hi, material=None, velocity=None, hydrostatic=False):
        """Fill the box [lo, hi] with a cell-centred lattice of particles; returns their count.

        A block partly outside the domain is clipped to it; one wholly outside (or empty after
        clipping) raises. ``hydrostatic=True`` compresses the rows with depth below the block's
        top as the state equation needs to hold p = ρ0·g·depth, so a pool starts at rest
        instead of settling with a pressure wave (each block for its own depth: the weight of
        fluid laid above it is not counted — measured on honey under water, counting it
        changed nothing in how the tank settles).

        ``material`` (default: the body's own) may be another: a name of
        ``systems.core.materials.MATERIALS`` or a FluidMaterial. Its particles share the body's
        neighbour grid and solver and interact with the others (pressure and viscosity between
        them); a block of one material that overlaps particles of another raises.
        """
        lo = checks.vector("lo", lo, self.dim)
        hi = checks.vector("hi", hi, self.dim)
        if np.any(hi <= lo):
            raise ValueError(f"block hi {hi.tolist()} must exceed lo {lo.tolist()} on every axis")
        vel = np.zeros(self.dim) if velocity is None else checks.vector("velocity", velocity, self.dim)
        if not isinstance(hydrostatic, bool):
            raise TypeError(f"hydrostatic must be True or False, got {hydrostatic!r}")
        fluid = self._resolve_material(material)
        clipped_lo = np.maximum(lo, self._domain.lo)
        clipped_hi = np.minimum(hi, self._domain.hi)
        if np.any(clipped_hi <= clipped_lo):
            raise ValueError(f"block [{lo.tolist()}, {hi.tolist()}] lies outside the domain "
                             f"[{self._domain.lo.tolist()}, {self._domain.hi.tolist()}]")
        s = self.spacing
        axes = [clipped_lo[d] + (np.arange(int(math.floor((clipped_hi[d] - clipped_lo[d]) / s + 1e-9))) + 0.5) * s
                for d in range(self.dim)]
        if any(len(a) == 0 for a in axes):
            raise ValueError(f"block [{lo.tolist()}, {hi.tolist()}] is thinner than one spacing ({s} m)")
        grids = np.meshgrid(*axes, indexing="ij")
        points = np.stack([g.ravel() for g in grids], axis=1)
        self._refuse_overlap_box(fluid, clipped_lo, clipped_hi, lo, hi)
        if hydrostatic:
            points[:, 1] = self._hydrostatic_heights(points[:, 1], clipped_hi[1])
        return self._append(points, np.broadcast_to(vel, points.shape), self.add_material(fluid))

    def add_particles(self, positions, velocities=None, material=None):
        """Add particles at given positions (N, dim), optional velocities; returns N.
        Every position must lie inside the domain; ``material`` as in ``add_block`` (none may
        come within half a spacing of a particle of another material)."""
        pos = checks.rows("positions", positions, self.dim)
        vel = (np.zeros_like(pos) if velocities is None
               else checks.rows("velocities", velocities, self.dim, count=len(pos)))
        fluid = self._resolve_material(material)
        outside = np.any((pos < self._domain.lo) | (pos > self._domain.hi), axis=1)
        if np.any(outside):
            k = int(np.argmax(outside))
            raise ValueError(f"positions: {int(outside.sum())} particle(s) outside the domain "
                             f"[{self._domain.lo.tolist()}, {self._domain.hi.tolist()}], "
                             f"first row {k} at {pos[k].tolist()}")
        self._refuse_overlap_points(fluid, pos)
        return self._append(pos, vel, self.add_material(fluid))

    # --- running -------------------------------------------------------------------------
    def step(self, frame_dt=1.0 / 60.0) -> StepInfo:
        """Advance one frame of ``frame_dt`` seconds in CFL-limited substeps (see
        engine.schedule); returns what was done. ``time`` grows by ``info.simulated``."""
        frame_dt = checks.number("frame_dt", frame_dt, positive=True)
        with self._in_world():
            return self._processor.process(frame_dt)

    def add_effect(self, name, **params):
        """Attach the effect ``name`` (a key of systems.EFFECTS: "viscosity", "emitter",
        "drain", "gravity", "stir", ...) with its parameters; returns what it attached. A
        body without an effect never runs its system."""
        checks.choice("effect", name, EFFECTS)
        try:
            attached = EFFECTS[name].attach(self, **params)
        except TypeError as error:
            raise TypeError(f"effect {name!r}: {error}") from None
        self._effects.append(name)
        return attached

    effects = property(lambda self: list(self._effects), doc="Names of the effects added.")

    def detach(self, kind):
        """Take the component of type ``kind`` off the fluid's entity, if it has one."""
        with self._in_world():
            if esper.has_component(self._entity, kind):
                esper.remove_component(self._entity, kind)

    def attach(self, component):
        """Put ``component`` on the fluid's entity (for effects' ``attach``); replaces one of
        the same type."""
        with self._in_world():
            esper.add_component(self._entity, component)
        return component

    def components_of(self, kind):
        """The fluid entity's component of type ``kind``, or None."""
        with self._in_world():
            return esper.try_component(self._entity, kind)

    def set_gravity(self, vector):
        """Change the body's gravity (m/s²) in place."""
        self._gravity.vector[:] = checks.vector("gravity", vector, self.dim)
        self._update_sound_speed()

    def plan_height(self, height):
        """Tell the body that fluid will reach ``height`` m above the floor (an emitter):
        sound speed and time steps are set for it now."""
        self._planned_height = max(self._planned_height, checks.number("height", height, non_negative=True))
        self._update_sound_speed()

    particle_mass = property(lambda self: self._rest_mass,
                             doc="Mass of a new particle of the body's own material (kg).")

    def mass_of(self, index):
        """Mass (kg) of a new particle of material ``self.materials[index]``: its ρ0 times the
        rest lattice's volume."""
        return self._masses[checks.integer("index", index, minimum=0)]

    def add_material(self, material):
        """The index of ``material`` (a name of systems.core.materials.MATERIALS or a FluidMaterial)
        in ``self.materials``, adding it to the body if it is new: the body then carries a
        ``Phase`` (each particle's material) and its systems run their several-materials
        kernels; viscosity is chosen again for the most viscous material."""
        fluid = self._resolve_material(material)
        if fluid in self._materials:
            return self._materials.index(fluid)
        self._materials.append(fluid)
        self._masses.append(fluid.rest_density / self._lattice_sum)
        if self._phase is None:
            self._phase = Phase(np.zeros(self._fluid.capacity, np.int32))
            self._arrays["phase"] = self._phase
            self.attach(self._phase)
        self._phase.materials = tuple(self._materials)
        self._phase.rest_density, self._phase.viscosity, self._phase.pair_viscosity = \
            materials.tables(self._materials)
        if self._viscosity_choice is not None and max(m.viscosity for m in self._materials) > 0:
            attach_viscosity(self, self._viscosity_choice)
            if "viscosity" not in self._effects:
                self._effects.append("viscosity")
        return len(self._materials) - 1

    def stir(self, position, velocity=None, radius=0.25, strength=30.0, mode="push"):
        """Put a stirrer (the mouse's hand) in the water, or move the one there: ``push``
        drags water within ``radius`` m towards ``velocity`` (m/s); ``attract`` pulls it to
        ``position``. It stays until ``stop_stirring()``; while none exists, stirring costs
        nothing."""
        pos = checks.vector("position", position, self.dim)
        vel = np.zeros(self.dim) if velocity is None else checks.vector("velocity", velocity, self.dim)
        radius = checks.number("radius", radius, positive=True)
        strength = checks.number("strength", strength, positive=True)
        checks.choice("mode", mode, MODES)
        if self._stirrer is None:
            self._stirrer = Stirrer(pos, vel, radius, strength, mode)
            with self._in_world():
                self._stirrer_entity = esper.create_entity(self._stirrer)
        else:
            st = self._stirrer
            st.position[:], st.velocity[:] = pos, vel
            st.radius, st.strength, st.mode = radius, strength, mode
        return self._stirrer

    def stop_stirring(self):
        """Take the stirrer out of the water (its entity is deleted)."""
        if self._stirrer is not None:
            with self._in_world():
                esper.delete_entity(self._stirrer_entity, immediate=True)
            self._stirrer = self._stirrer_entity = None

    stirrer = property(lambda self: self._stirrer, doc="The active Stirrer, or None.")

    def tick(self, name, dt=0.0):
        """Run the one system ``name`` (a key of systems.REGISTRY) once, in this simulation's
        world: for headless tests and tools that drive systems one at a time."""
        checks.choice("system", name, REGISTRY)
        dt = checks.number("dt", dt, non_negative=True)
        with self._in_world():
            REGISTRY[name]().process(dt)

    def component(self, kind):
        """The fluid entity's component of type ``kind`` (systems.core.components)."""
        if not isinstance(kind, type):
            raise TypeError(f"component takes a component class, got {kind!r}")
        with self._in_world():
            if not esper.has_component(self._entity, kind):
                raise ValueError(f"this fluid has no {kind.__name__} component")
            return esper.component_for_entity(self._entity, kind)

    def close(self):
        """Delete this simulation's esper world (it is unusable afterwards)."""
        if self._world in esper.list_worlds() and esper.current_world != self._world:
            esper.delete_world(self._world)

    # --- reading -------------------------------------------------------------------------
    time = property(lambda self: self._processor.time, doc="Simulated seconds so far.")
    timings = property(lambda self: dict(self._processor.timings),
                       doc="{system name: ms spent in it during the last step()}.")
    last_step = property(lambda self: self._processor.last_step, doc="StepInfo of the last step().")
    count = property(lambda self: self._fluid.count, doc="Number of particles.")
    positions = property(lambda self: self._rows("position"), doc="(N, dim) m, a copy.")
    velocities = property(lambda self: self._rows("velocity"), doc="(N, dim) m/s, a copy.")
    densities = property(lambda self: self._rows("density"), doc="(N,) kg/m³, a copy.")
    pressures = property(lambda self: self._rows("pressure"), doc="(N,) Pa, a copy.")
    masses = property(lambda self: self._rows("mass"), doc="(N,) kg, a copy.")
    ids = property(lambda self: self._rows("ids"), doc="(N,) stable particle ids, a copy.")
    domain = property(lambda self: (self._domain.lo.copy(), self._domain.hi.copy()))
    gravity = property(lambda self: self._gravity.vector.copy())
    rest_density = property(lambda self: self._material.rest_density,
                            doc="ρ0 of the body's own material (kg/m³).")
    material = property(lambda self: self._material, doc="The body's own FluidMaterial.")
    materials = property(lambda self: tuple(self._materials),
                         doc="The body's materials (FluidMaterial), by index; 0 is its own.")

    @property
    def material_ids(self):
        """(N,) int32: each particle's index into ``materials``, a copy."""
        if self._phase is None:
            return np.zeros(self._fluid.count, np.int32)
        return self._rows("phase")

    @property
    def rest_densities(self):
        """(N,) kg/m³: each particle's material's ρ0, a copy."""
        rest = np.array([m.rest_density for m in self._materials])
        return rest[self.material_ids]
    sound_speed = property(lambda self: self._eos.sound_speed if self.solver == "wcsph" else 0.0)
    processor = property(lambda self: self._processor, doc="The esper entry processor.")
    solver_settings = property(lambda self: self._settings,
                               doc="The solver's settings component (WCSPH, DFSPH or PBF).")
    cfl = property(lambda self: self._control.cfl)
    max_substeps = property(lambda self: self._control.max_substeps)
    max_dt = property(lambda self: self._control.max_dt)

    @property
    def components(self):
        """The fluid entity's components (for systems and tools that work on them directly)."""
        with self._in_world():
            return esper.components_for_entity(self._entity)

    def __repr__(self):
        return (f"Simulation(dim={self.dim}, particles={self.count}, solver={self.solver!r}, "
                f"h={self.h:g} m, time={self.time:.4f} s)")

    # --- internals -----------------------------------------------------------------------
    def _rows(self, key):
        return self._arrays[key].data[: self._fluid.count].copy()

    def _in_world(self):
        return WorldSwitch(self._world)

    def _resolve_material(self, material):
        """The FluidMaterial ``material`` names (None: the body's own), refused with a
        ValueError if it cannot join this body; changes nothing."""
        if material is None:
            return self._material
        fluid = resolve_material(material)
        if fluid in self._materials:
            return fluid
        same_name = [m for m in self._materials if m.name == fluid.name]
        if same_name:
            raise ValueError(f"material {fluid.name!r} differs from the body's material of the "
                             f"same name ({same_name[0]}); give it another name")
        if self.solver == "wcsph":
            fixed = [m.name for m in self._materials + [fluid] if m.stiffness is not None]
            if fixed:
                raise ValueError(f"material {fluid.name!r} cannot join this wcsph body: its "
                                 "materials share one sound speed, and "
                                 f"{', '.join(map(repr, fixed))} fixes its own stiffness")
        return fluid

    def _others(self, fluid):
        """(positions, material indices) of the live particles whose material is not
        ``fluid``."""
        index = self._materials.index(fluid) if fluid in self._materials else -1
        ids = self.material_ids
        other = ids != index
        return self._arrays["position"].data[:self._fluid.count][other], ids[other]

    def _refuse_overlap_box(self, fluid, clipped_lo, clipped_hi, lo, hi):
        """ValueError if particles of another material lie inside the block (a quarter
        spacing in from its faces, so a block laid against another is fine)."""
        others, ids = self._others(fluid)
        q = 0.25 * self.spacing
        inside = np.all((others > clipped_lo + q) & (others < clipped_hi - q), axis=1)
        if np.any(inside):
            names = ", ".join(repr(self._materials[k].name) for k in np.unique(ids[inside]))
            raise ValueError(f"block [{lo.tolist()}, {hi.tolist()}] of {fluid.name!r} overlaps "
                             f"{int(inside.sum())} particle(s) of {names} already there: "
                             "blocks of different materials must not overlap")

    def _refuse_overlap_points(self, fluid, points):
        """ValueError if any of ``points`` comes within half a spacing of a particle of
        another material."""
        others, _ = self._others(fluid)
        if len(others) == 0 or len(points) == 0:
            return
        others = np.ascontiguousarray(others, np.float64)
        points = np.ascontiguousarray(points, np.float64)
        grid = self._grid
        start = np.zeros_like(grid.start)
        order = np.zeros(len(others), INDEX)
        sort_by_cell(others, len(others), grid.origin, grid.inv_cell, grid.dims, start,
                     np.zeros_like(grid.fill), np.zeros(len(others), INDEX), order)
        others = np.ascontiguousarray(others[order])
        count = np.zeros(len(points), np.int32)
        build_neighbour_lists(points, len(points), others, start, grid.origin, grid.inv_cell,
                              grid.dims, (0.5 * self.spacing) ** 2, np.zeros((len(points), 1), np.int32),
                              count)
        if np.any(count > 0):
            k = int(np.argmax(count > 0))
            raise ValueError(f"positions: {int((count > 0).sum())} particle(s) of {fluid.name!r} "
                             "within half a spacing of particles of another material, first row "
                             f"{k} at {points[k].tolist()}: materials must not overlap")

    def _append(self, points, velocities, phase=0):
        with self._in_world():
            comps = esper.components_for_entity(self._entity)
        k = particles.append(comps, points, velocities, self._masses[phase], phase)
        self._update_sound_speed()
        return k

    def _reserve(self, needed):
        """Grow every per-particle array to hold ``needed`` rows (same objects, same dtypes)."""
        with self._in_world():
            particles.reserve(esper.components_for_entity(self._entity), needed)

    def add_boundary(self, positions, owner=-1):
        """Add boundary particles (an obstacle's, sampled on the fluid's rest lattice so their
        Akinci volume is the lattice's, as for the walls; ``owner`` its index) and re-sort
        them by cell."""
        b = self._boundary
        pos = np.concatenate([b.position, np.asarray(positions, self.dtype)])
        vol = np.concatenate([b.volume, np.full(len(positions), b.volume[0], self.dtype)])
        own = np.concatenate([b.owner, np.full(len(positions), owner, np.int64)])
        b.position, b.volume, b.owner = pos, vol, own
        boundary.resort(b, self._grid)

    def remove_particles(self, where):
        """Remove the particles for which ``where(positions)`` (a boolean per row) is True;
        returns how many."""
        with self._in_world():
            comps = esper.components_for_entity(self._entity)
        n = self._fluid.count
        return particles.remove(comps, ~np.asarray(where(self._arrays["position"].data[:n]), bool))

    def _fluid_height(self):
        n = self._fluid.count
        if n == 0 and self._planned_height == 0.0:
            return float(self._domain.hi[1] - self._domain.lo[1])
        top = float(self._arrays["position"].data[:n, 1].max() - self._domain.lo[1]) if n else 0.0
        return max(top + 0.5 * self.spacing, self._planned_height)

    def _update_sound_speed(self):
        """c = 10·√(2 g H) for the current fluid height H (unless c was fixed); the step
        control's signal speed √(2 g H) for the incompressible solvers."""
        self._control.correction_speed = self._auto_sound_speed(self._fluid_height())
        if getattr(self._settings, "signal_speed_limited", False):
            self._control.signal_speed = self._control.correction_speed / 10.0
        if self.solver != "wcsph" or not self._eos.auto_sound_speed:
            return
        self._eos.sound_speed = self._auto_sound_speed(self._fluid_height())

    def _auto_sound_speed(self, height):
        g = float(np.linalg.norm(self._gravity.vector)) or STANDARD_GRAVITY
        return 10.0 * math.sqrt(2.0 * g * height)

    def _hydrostatic_heights(self, y, top):
        """Heights of lattice rows compressed as the state equation needs for p = ρ0 g d:
        to first order ρ/ρ0 = 1 + g d / c² for both state equations, so a row at uncompressed
        depth D sits at depth D − g D² / (2 c²) (for any material: ρ0 cancels)."""
        if self.solver != "wcsph":
            return y
        g = abs(float(self._gravity.vector[1]))
        c = self._eos.sound_speed
        if self._eos.auto_sound_speed:   # c as it will be once this block is in
            c = self._auto_sound_speed(max(self._fluid_height(), float(top - self._domain.lo[1])))
        c2 = c * c
        depth = top - y
        return top - (depth - g * depth * depth / (2.0 * c2))
