"""Simulation: one body of fluid in a box, in an esper world of its own — the façade.

It owns no algorithm. Its parts each own one concern:

* ``engine.settings`` — the constructor's arguments checked and resolved (preset, defaults);
* ``engine.body`` — the fluid entity, its components and particle rows;
* ``engine.material_set`` — which materials the body holds, their masses, the Phase;
* ``engine.effects`` — the effects attached, and the stirrer;
* ``engine.signal_speed`` — the sound and signal speeds the substeps are sized by;
* ``engine.schedule`` — time stepping: the systems of one substep, a frame cut into substeps.

``step`` runs the schedule in the body's world and switches back to the caller's world
afterwards. ``engine.embed`` (engine/embedding.py) moves the fluid into the caller's world
instead, so a game drives it with its own ``esper.process``.
"""
import math
from collections.abc import Callable

import numpy as np

from systems.core import checks
from systems.core.components import WCSPH, BoundaryParticles, ListSkin, Stirrer
from systems.core.lattice import block_points
from systems.core.query import cell_volume_per_rest_volume
from systems.registry import REGISTRY
from systems.viscosity_force import attach_viscosity, viscosity_components
from systems.xsph import XSPH

from .body import FluidBody
from .effects import Effects
from .game_api import GameAPI
from .material_set import MaterialSet
from .replay import deciding, recorded
from .schedule import FluidProcessor, StepInfo
from .settings import Settings, resolve
from .signal_speed import SignalSpeed


class Simulation(GameAPI):
    """A box of SPH fluid (SI units: m, s, kg/m³, Pa·s).

    Parameters
    ----------
    dim : 2 or 3.
    domain : box size per axis (metres), from the origin. Axis 1 (y) is up.
    spacing : particle spacing of blocks (m). h defaults to 2 × spacing (FCC: 2.15, core/lattice.py).
    solver : pressure solver, a key of ``engine.schedule.SOLVERS``: "wcsph", "dfsph" or
        "pbf", with that solver's own defaults.
    preset : "fast", "balanced" or "accurate" (engine.presets): a solver with its settings;
        any of cfl, max_substeps, max_dt, solver_options given too overrides it. With
        neither solver nor preset: ``engine.presets.DEFAULT_PRESET`` ("fast", game water).
    material : the body's own fluid (a name of systems.core.materials.MATERIALS or a
        FluidMaterial); ``add_block(material=...)`` may add others, which share its solver.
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
    xsph : XSPH smoothing strength c (systems/xsph.py); DFSPH and PBF 0.02, WCSPH 0 (off).
    viscosity : simulate the materials' viscosity (default True; engine.scene_file for files).
    viscosity_solver : "auto" (default), "explicit" or "implicit". Explicit viscosity
        (systems/viscosity_force.py) is cheap but stable only for dt ≤ 0.125 h² ρ0/μ, a limit
        the substeps then obey; implicit (systems/viscosity_implicit.py, Weiler et al. 2018)
        costs a CG solve per substep and has no limit. "auto" picks explicit when its limit is
        no shorter than the substep the scene takes anyway (systems/viscosity_force.py; with
        several materials, for the most viscous).
    dtype : "float64" (default) or "float32" for the particle arrays: half the memory, the
        same aggregates within the stability suite's tolerance (tests/test_stability.py).
    capacity : particle rows to reserve up front (they grow as needed anyway).
    list_skin : lists within (1 + skin) h kept until a particle moves skin/2 (fraction of h;
        WCSPH 0.2, else 0: rebuilt each substep; systems/neighbour_grid.py).
    budget_ms : ms of simulation a frame may take, or None (engine/frame_budget.py).
    lattice : "cubic" (default), "hex" (2D) or "fcc" (3D): the lattice of blocks and walls (core/lattice.py).
    """

    def __init__(self, dim=2, domain=(4.0, 3.0), spacing=0.02, solver=None, *, preset=None,
                 h=None, material="water", gravity=None, cfl=None, max_substeps=None,
                 max_dt=None, state_equation="linear", sound_speed=None,
                 artificial_viscosity=0.02, restitution=0.0, friction=0.0,
                 density_kernel="spiky", solver_options=None, xsph=None, capacity=0,
                 viscosity_solver="auto", dtype="float64", viscosity=True,
                 budget_ms=None, list_skin=None, lattice="cubic") -> None:
        s: Settings = resolve(dim, domain, spacing, solver, preset, h, material, gravity, cfl,
                              max_substeps, max_dt, state_equation, sound_speed,
                              artificial_viscosity, restitution, friction, density_kernel,
                              solver_options, xsph, capacity, viscosity_solver, dtype,
                              viscosity, list_skin, lattice)
        self.dim: int = s.dim
        self.spacing: float = s.spacing
        self.h: float = s.h
        self.solver: str = s.solver
        self.preset: str | None = s.preset
        self.dtype: type = s.dtype
        self.lattice: str = s.lattice          # "cubic", "hex", "fcc" (docs/stability.md: stiller)
        self._processor = FluidProcessor(s.solver)
        self._body = FluidBody(s)
        self._materials = MaterialSet(self._body, s.material, s.solver, s.spacing)
        self._effects = Effects(self._body)
        self._eos = None
        body = s.material
        if s.solver == "wcsph":
            self._eos = WCSPH(s.sound_speed or 1.0, s.gamma, s.artificial_viscosity,
                              auto_sound_speed=s.sound_speed is None and body.stiffness is None)
            if body.stiffness is not None:
                self._eos.sound_speed = math.sqrt(body.stiffness)
        self._settings = s.solver_settings if s.solver_settings is not None else self._eos
        self._signal = SignalSpeed(self._body, s.spacing, self._eos, self._settings, s.sound_speed)
        extra = []
        self._viscosity_choice = s.viscosity_solver if s.viscosity else None
        if s.viscosity and body.viscosity > 0:
            extra.extend(viscosity_components(self, s.viscosity_solver))
            self._effects.names.append("viscosity")
        if self._eos is not None:
            extra.append(self._eos)
        if s.solver_settings is not None:
            extra.append(s.solver_settings)
            extra.extend(getattr(s.solver_settings, "particle_arrays", lambda d: [])(s.dim))
        if s.xsph > 0.0:
            extra.append(XSPH(s.xsph))
        if s.list_skin > 0.0:
            extra.append(ListSkin.empty(s.list_skin * s.h, self._body.neighbours,
                                        self._body.boundary_neighbours, s.dim, s.dtype))
        self._body.create(extra, self._processor)
        self._signal.update()
        if s.capacity:
            self._body.reserve(s.capacity)
        self.budget_ms = budget_ms

    # --- building ------------------------------------------------------------------------
    @recorded
    def add_block(self, lo, hi, material=None, velocity=None, hydrostatic: bool = False) -> int:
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
        fluid = self._materials.resolve(material)
        domain = self._body.domain
        clipped_lo = np.maximum(lo, domain.lo)
        clipped_hi = np.minimum(hi, domain.hi)
        if np.any(clipped_hi <= clipped_lo):
            raise ValueError(f"block [{lo.tolist()}, {hi.tolist()}] lies outside the domain "
                             f"[{domain.lo.tolist()}, {domain.hi.tolist()}]")
        points = block_points(clipped_lo, clipped_hi, domain.lo, self.spacing, self.h,
                              self.lattice, self._body.kernel.density_code)
        if len(points) == 0:
            raise ValueError(f"block [{lo.tolist()}, {hi.tolist()}] is thinner than one spacing "
                             f"({self.spacing} m): it holds no site of the {self.lattice} lattice")
        self._materials.refuse_overlap_box(fluid, clipped_lo, clipped_hi, lo, hi)
        if hydrostatic:
            points[:, 1] = self._signal.hydrostatic_heights(points[:, 1], clipped_hi[1])
        return self._append(points, np.broadcast_to(vel, points.shape), self.add_material(fluid))

    @recorded
    def add_particles(self, positions, velocities=None, material=None) -> int:
        """Add particles at given positions (N, dim), optional velocities; returns N.
        Every position must lie inside the domain; ``material`` as in ``add_block`` (none may
        come within half a spacing of a particle of another material)."""
        pos = checks.rows("positions", positions, self.dim)
        vel = (np.zeros_like(pos) if velocities is None
               else checks.rows("velocities", velocities, self.dim, count=len(pos)))
        fluid = self._materials.resolve(material)
        domain = self._body.domain
        outside = np.any((pos < domain.lo) | (pos > domain.hi), axis=1)
        if np.any(outside):
            k = int(np.argmax(outside))
            raise ValueError(f"positions: {int(outside.sum())} particle(s) outside the domain "
                             f"[{domain.lo.tolist()}, {domain.hi.tolist()}], "
                             f"first row {k} at {pos[k].tolist()}")
        self._materials.refuse_overlap_points(fluid, pos)
        return self._append(pos, vel, self.add_material(fluid))

    def remove_particles(self, where: Callable[[np.ndarray], np.ndarray]) -> int:
        """Remove the particles for which ``where(positions)`` (a boolean per row) is True;
        returns how many."""
        return self._body.remove(~np.asarray(where(self._body.live("position")), bool))

    def add_boundary(self, positions, owner: int = -1):
        """Add boundary particles (an obstacle's, sampled on the fluid's rest lattice so their
        Akinci volume is the lattice's, as for the walls; ``owner`` its index) and re-sort
        them by cell."""
        self._body.add_boundary(positions, owner)

    particle_mass = property(lambda self: self._materials.masses[0],
                             doc="Mass of a new particle of the body's own material (kg).")

    def mass_of(self, index: int) -> float:
        """Mass (kg) of a new particle of material ``self.materials[index]``: its ρ0 times the
        rest lattice's volume."""
        return self._materials.masses[checks.integer("index", index, minimum=0)]

    @recorded
    def add_material(self, material) -> int:
        """The index of ``material`` (a name of systems.core.materials.MATERIALS or a FluidMaterial)
        in ``self.materials``, adding it to the body if it is new: the body then carries a
        ``Phase`` (each particle's material) and its systems run their several-materials
        kernels; viscosity is chosen again for the most viscous material."""
        index, added = self._materials.add(self._materials.resolve(material))
        if (added and self._viscosity_choice is not None
                and max(m.viscosity for m in self._materials.list) > 0):
            attach_viscosity(self, self._viscosity_choice)
            if "viscosity" not in self._effects.names:
                self._effects.names.append("viscosity")
        return index

    @recorded
    def set_gravity(self, vector):
        """Change the body's gravity (m/s²) in place."""
        self._body.gravity.vector[:] = checks.vector("gravity", vector, self.dim)
        self._signal.update()

    @recorded
    def plan_height(self, height: float):
        """Tell the body that fluid will reach ``height`` m above the floor (an emitter):
        sound speed and time steps are set for it now."""
        self._signal.plan_height(checks.number("height", height, non_negative=True))

    # --- effects -------------------------------------------------------------------------
    @recorded
    def add_effect(self, name: str, /, **params):
        """Attach the effect ``name`` (a key of systems.EFFECTS: "viscosity", "emitter",
        "drain", "gravity", "stir", ...) with its parameters; returns what it attached. A
        body without an effect never runs its system."""
        return self._effects.add(self, name, params)

    @recorded
    def remove_effect(self, name: str, /):
        """Take the effect ``name`` off (every instance of it): its system stops running and
        costs nothing again; the water keeps its state. Unknown or absent names raise."""
        self._effects.remove(self, name)

    effects = property(lambda self: list(self._effects.names), doc="Names of the effects added.")

    @recorded
    def stir(self, position, velocity=None, radius: float = 0.25, strength: float = 30.0,
             mode: str = "push") -> Stirrer:
        """Put a stirrer (the mouse's hand) in the water, or move the one there: ``push``
        drags water within ``radius`` m towards ``velocity`` (m/s); ``attract`` pulls it to
        ``position``. It stays until ``stop_stirring()``; while none exists, stirring costs
        nothing."""
        return self._effects.stir(position, velocity, radius, strength, mode)

    @recorded
    def stop_stirring(self):
        """Take the stirrer out of the water (its entity is deleted)."""
        self._effects.stop_stirring()

    stirrer = property(lambda self: self._effects.stirrer, doc="The active Stirrer, or None.")

    def remove_boundary(self, owner: int):
        """Take out the boundary particles of ``owner`` (an obstacle's index) and re-sort."""
        self._body.keep_boundary(self.component(BoundaryParticles).owner != owner)

    def detach(self, kind: type):
        """Take the component of type ``kind`` off the fluid's entity, if it has one."""
        self._body.detach(kind)

    def attach(self, component):
        """Put ``component`` on the fluid's entity (replacing one of its type): for effects."""
        return self._body.attach(component)

    def components_of(self, kind: type):
        """The fluid entity's component of type ``kind``, or None."""
        return self._body.try_component(kind)

    def component(self, kind: type):
        """The fluid entity's component of type ``kind`` (systems.core.components)."""
        return self._body.component(kind)

    components = property(lambda self: self._body.all_components(),
                          doc="The fluid entity's components (for tools that work on them).")

    # --- running -------------------------------------------------------------------------
    @deciding(lambda sim: sim._processor.decisions())
    def step(self, frame_dt: float = 1.0 / 60.0, *, quality: int | None = None,
             max_substeps: int | None = None) -> StepInfo:
        """Advance one frame of ``frame_dt`` seconds in CFL-limited substeps (see
        engine.schedule); returns what was done. ``time`` grows by ``info.simulated``.
        ``quality`` (a level of engine/frame_budget.py's ladder) and ``max_substeps`` force
        this frame's, in place of the frame budget's choice and the configured cap."""
        frame_dt = checks.number("frame_dt", frame_dt, non_negative=True)
        return self._processor.run(frame_dt, quality, max_substeps)   # in the body's world

    def tick(self, name: str, dt: float = 0.0):
        """Run the one system ``name`` (a key of systems.REGISTRY) once, in this simulation's
        world: for headless tests and tools that drive systems one at a time."""
        checks.choice("system", name, REGISTRY)
        dt = checks.number("dt", dt, non_negative=True)
        with self._body.in_world():
            REGISTRY[name]().process(dt)

    def close(self):
        """Delete this simulation's esper world (it is unusable afterwards)."""
        self._body.close(self._processor)

    # --- reading -------------------------------------------------------------------------
    time = property(lambda self: self._processor.time, doc="Simulated seconds so far.")
    timings = property(lambda self: dict(self._processor.timings),
                       doc="{system name: ms spent in it during the last step()}.")
    last_step = property(lambda self: self._processor.last_step, doc="StepInfo of the last step().")
    budget_ms = property(lambda self: self._processor.budget.budget_ms,
                         lambda self, ms: self._processor.budget.set(ms),
                         doc="Milliseconds of simulation a frame may take, or None "
                             "(engine/frame_budget.py).")

    @property
    def substep_length(self) -> float:
        """The longest substep (s) the water would take now: its CFL, force and viscous
        limits and ``max_dt`` (engine/schedule.py's ``substep_limit``)."""
        return self._processor.substep_length()
    count = property(lambda self: self._body.count, doc="Number of particles.")
    positions = property(lambda self: self._body.rows("position"), doc="(N, dim) m, a copy.")
    velocities = property(lambda self: self._body.rows("velocity"), doc="(N, dim) m/s, a copy.")
    densities = property(lambda self: self._body.rows("density"), doc="(N,) kg/m³, a copy.")
    pressures = property(lambda self: self._body.rows("pressure"), doc="(N,) Pa, a copy.")
    masses = property(lambda self: self._body.rows("mass"),
                      doc="(N,) the SPH masses m = ρ0/ΣW (kg), a copy: what the density sums weigh.")

    @property
    def water_masses(self) -> np.ndarray:
        """(N,) kg of water each particle stands for, ρ0 spacing^dim (its material's ρ0), a
        copy: ``masses`` times the rest lattice's spacing^dim ΣW (1.27 in 2D at h = 2
        spacings). Floating bodies meet the water in these (systems/body_coupling.py), so the
        momentum of water and bodies is Σ water_masses v + Σ body momenta."""
        k = self._body.kernel
        return self.masses * cell_volume_per_rest_volume(k.spacing, k.h, k.dim, k.density_code)
    ids = property(lambda self: self._body.rows("ids"), doc="(N,) stable particle ids, a copy.")
    domain = property(lambda self: (self._body.domain.lo.copy(), self._body.domain.hi.copy()),
                      doc="(lo, hi) corners of the box (m), copies.")
    gravity = property(lambda self: self._body.gravity.vector.copy(), doc="(dim,) m/s², a copy.")
    rest_density = property(lambda self: self._materials.own.rest_density,
                            doc="ρ0 of the body's own material (kg/m³).")
    material = property(lambda self: self._materials.own, doc="The body's own FluidMaterial.")
    materials = property(lambda self: tuple(self._materials.list),
                         doc="The body's materials (FluidMaterial), by index; 0 is its own.")
    material_ids = property(lambda self: self._materials.ids(),
                            doc="(N,) int32: each particle's index into ``materials``, a copy.")

    @property
    def rest_densities(self) -> np.ndarray:
        """(N,) kg/m³: each particle's material's ρ0, a copy."""
        rest = np.array([m.rest_density for m in self._materials.list])
        return rest[self.material_ids]

    sound_speed = property(lambda self: self._eos.sound_speed if self._eos is not None else 0.0,
                           doc="WCSPH's sound speed c (m/s); 0 for the other solvers.")
    processor = property(lambda self: self._processor, doc="The esper entry processor.")
    solver_settings = property(lambda self: self._settings,
                               doc="The solver's settings component (WCSPH, DFSPH or PBF).")
    cfl = property(lambda self: self._body.control.cfl, doc="λ of the CFL condition.")
    max_substeps = property(lambda self: self._body.control.max_substeps,
                            doc="Most substeps a frame.")
    max_dt = property(lambda self: self._body.control.max_dt, doc="Largest substep (s).")

    def __repr__(self):
        return (f"Simulation(dim={self.dim}, particles={self.count}, solver={self.solver!r}, "
                f"h={self.h:g} m, time={self.time:.4f} s)")

    # --- for the parts and systems/viscosity_force.py ------------------------------------
    _control = property(lambda self: self._body.control)
    _fluid = property(lambda self: self._body.fluid)
    _world = property(lambda self: self._body.world)
    _entity = property(lambda self: self._body.entity)
    _sound_speed_given = property(lambda self: self._signal.given)

    def _auto_sound_speed(self, height: float) -> float:
        return self._signal.auto_sound_speed(height)

    def _append(self, points, velocities, phase=0):
        k = self._body.append(points, velocities, self._materials.masses[phase], phase)
        self._signal.update()
        return k
