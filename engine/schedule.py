"""The schedule: what one substep runs, in order, and how a frame is cut into substeps.

One tick, read top to bottom::

    FluidProcessor.process(frame_dt)          # once per game frame (esper.process or sim.step)
      in the body's own world:
        with a frame budget, the solver settings of the frame (engine/frame_budget.py)
        for each substep (CFL-sized, see below):
          for name in SUBSTEP (the solver's pressure systems in place of PRESSURE):
            REGISTRY[name].process(dt)        # systems/<name>.py → its @njit kernel
        if the frame simulated, for each system with stage = FRAME (triggers, splashes):
          REGISTRY[name].process(simulated)   # reads the water once a frame, queues events
      back in the caller's world (the game's):
        esper.dispatch_event(name, *args)     # each event queued in the body's Outbox

A system whose components no entity has is skipped, so a scene pays nothing for what it lacks:
without triggers or splashes no FRAME system runs and no Outbox exists, so none is dispatched.
With the sleep effect, water that has come to rest skips the substeps and the FRAME systems of
a frame until something can move it (systems/sleep.py: ``stays_asleep`` before the substeps,
``after_frame`` after them).

Frame → substeps. Each substep's dt is ``λ h / (c + |v|max)`` (λ = ``StepControl.cfl``, h the
kernel support, c the WCSPH sound speed — for incompressible solvers √(2 g H), the speed a fall
from the fluid's height H reaches, so water at rest does not take steps it cannot survive when
it starts to move — and |v|max the largest speed after the previous substep). What is left of
the frame is cut into equal substeps, as few as that limit allows (recomputed each substep), so
the frame ends exactly on time: no short last step, whose DFSPH solve stops with less pressure
than a full one's (docs/stability.md).
At most ``StepControl.max_substeps`` substeps run per frame: a frame that would need more is
simulated in slow motion — its last substeps are not run, ``time`` advances only by what was
integrated, and ``last_step.slow_motion`` says so. A hitch never means a bigger dt, and costs
at most ``max_substeps`` substeps of work (bounded catch-up, then slow motion). A frame shorter
than ``StepControl.min_dt`` (DFSPH and PBF: 1 ms) is not simulated but carried into the next
one: an incompressible solver must remove a density error within its step, and over a
microsecond that means absurd speeds.
"""
import math
import time
from typing import NamedTuple

import esper
import numpy as np

from systems.core import checks
from systems.core.components import (WCSPH, Fluid, Gravity, Kernel, Material, Outbox, StepControl,
                                     Stirrer, Velocity)
from systems.core.stages import CONSTRAINTS, DIVERGENCE, FORCES, FRAME, PRESSURE, SLOTS, SOURCES
from systems import sleep
from systems.integrate import max_speed
from systems.rigid_body import RigidBodies
from systems.registry import REGISTRY

from .frame_budget import FrameBudget
from .world import WorldSwitch

SUBSTEP = (
    SOURCES,             # effects that add or remove particles (emitters, drains, ...)
    "neighbour_grid",    # sort by cell, reorder, neighbour lists
    "density",           # summation density, walls included
    DIVERGENCE,          # the solver's velocity-divergence systems, if any (SOLVERS below)
    "viscosity_force",   # explicit viscosity (bodies with a Viscosity component)
    "viscosity_implicit",  # implicit viscosity (bodies with an ImplicitViscosity component)
    "xsph",              # velocity smoothing (bodies with an XSPH component)
    "stir",              # the mouse's push/pull, only while a Stirrer entity exists
    FORCES,              # effects' non-pressure forces (surface tension, ...)
    PRESSURE,            # the solver's pressure systems: they see the other forces
    "integrate",         # symplectic Euler + gravity
    CONSTRAINTS,         # effects that keep particles out of places (obstacles): right after
                         # the drift, while x − dt·v is still where each particle came from
    "collision",         # walls: nobody leaves the box
)

# solver name -> {slot: the systems that take the slot's place in SUBSTEP}
SOLVERS = {
    "wcsph": {PRESSURE: ("pressure_force",)},
    "dfsph": {DIVERGENCE: ("dfsph_divergence",), PRESSURE: ("dfsph_pressure",)},
    "pbf": {PRESSURE: ("pbf_constraints",)},
}


class StepInfo(NamedTuple):
    """What one ``step(frame_dt)`` did."""
    frame_dt: float        # the time asked for
    # the time integrated: < frame_dt in slow motion; 0 for a frame shorter than min_dt,
    # whose time the next frame integrates too (then > frame_dt)
    simulated: float
    substeps: int
    slow_motion: bool
    # the frame budget's quality level (engine/frame_budget.py): 0 is the configured settings
    quality: int = 0
    # the solver's mean density error after the frame's last substep (%); NaN for WCSPH
    density_error: float = math.nan
    # the water slept through the frame (systems/sleep.py): time passed, nothing was computed
    asleep: bool = False


class FluidProcessor(esper.Processor):
    """The fluid's one entry in an esper world: runs the schedule's systems for each substep.

    Registered once per world (by ``Simulation`` in its own world, or by ``engine.embed`` in a
    game's), so that one ``esper.process(frame_dt)`` per frame runs the game's processors once
    and the fluid's substeps inside this one. ``frame_dt`` is the first positional argument of
    ``esper.process``; without one the processor uses its ``frame_dt`` attribute.

    It always runs its systems inside its own body's world (``world``), whichever world called
    it: several simulations embedded in one game world each step only their own body, once per
    frame, exactly as they would alone. A frame of zero length (a paused game) advances
    nothing; a negative, NaN or infinite one raises a ValueError. The events its systems
    queued during the frame are dispatched after it, in the world that called it.
    """

    def __init__(self, solver: str, frame_dt: float = 1.0 / 60.0, world: str | None = None):
        self.solver = solver
        self.world = world          # the body's own world; None: whichever is current
        self.frame_dt = frame_dt
        self.systems = [REGISTRY[name]() for name in substep_names(solver)]
        self.frame_systems = [REGISTRY[name]() for name in frame_names()]
        self.max_speed = max_speed
        self.time = 0.0
        self.carried = 0.0          # frame time too short to simulate, added to the next frame
        self.timings: dict[str, float] = {}
        self.last_step = StepInfo(0.0, 0.0, 0, False)
        self.budget = FrameBudget()

    def process(self, frame_dt=None, *args, **kwargs):
        if not isinstance(frame_dt, (int, float)) or isinstance(frame_dt, bool):
            frame_dt = self.frame_dt
        return self.run(frame_dt)

    def run(self, frame_dt, quality: int | None = None, max_substeps: int | None = None):
        """One frame; ``quality`` and ``max_substeps`` force the level and the substep cap
        that the frame budget would otherwise choose (a replay repeats its decisions so)."""
        frame_dt = float(frame_dt)
        if quality is not None:
            quality = checks.integer("quality", quality, minimum=0)
        if max_substeps is not None:
            max_substeps = checks.integer("max_substeps", max_substeps, minimum=1)
        if not math.isfinite(frame_dt) or frame_dt < 0.0:
            raise ValueError(f"frame_dt must be a finite number of seconds ≥ 0, got {frame_dt!r}")
        if frame_dt == 0.0:                 # paused: nothing advances, nothing is carried
            self.timings = {}
            self.last_step = StepInfo(0.0, 0.0, 0, False)
            return self.last_step
        if self.world is None or esper.current_world == self.world:
            info, events = self._advance(frame_dt, quality, max_substeps), take_events()
        else:
            with WorldSwitch(self.world):
                info, events = self._advance(frame_dt, quality, max_substeps), take_events()
        for name, event_args in events:       # in the caller's world: its handlers
            esper.dispatch_event(name, *event_args)
        return info

    def substep_length(self) -> float:
        """The substep the next frame would start with: ``substep_limit`` now, in the body's
        world (it sets each fluid's ``max_speed``, as a frame's start does)."""
        def plan():
            bodies = esper.get_components(Fluid, Kernel, StepControl, Velocity)
            for _, (fluid, _, control, vel) in bodies:
                control.max_speed = self.max_speed(vel.data, fluid.count)
            return substep_limit(bodies)
        if self.world is None or esper.current_world == self.world:
            return plan()
        with WorldSwitch(self.world):
            return plan()

    def decisions(self) -> dict:
        """What the last frame chose from the clock, as ``run``'s keywords: the frame
        budget's quality level ({} without a budget)."""
        return {} if self.budget.budget_ms is None else {"quality": self.last_step.quality}

    def _settings(self):
        """The body's solver settings component (PBF, DFSPH), or None."""
        cls = solver_settings_class(self.solver)
        found = esper.get_component(cls) if cls is not None else []
        return found[0][1] if found else None

    def _decide(self, bodies, remaining, cap, quality, max_substeps):
        """(level, substep cap) of this frame: its level forced or planned by the budget (0
        without either), and the cap, ``max_substeps`` where that is lower."""
        if max_substeps is not None:
            cap = min(cap, max_substeps)
        budget = self.budget
        if budget.budget_ms is None and quality is None:
            return 0, cap
        ladder = budget.levels(self._settings())
        if quality is None:
            return budget.plan(substeps_for(remaining, substep_limit(bodies)), cap), cap
        return min(quality, len(ladder) - 1), cap

    def _advance(self, frame_dt, quality=None, max_substeps=None):
        active = [s for s in self.systems if esper.get_components(*s.requires)]
        if sleep.stays_asleep(active):        # water at rest, untouched: time passes
            simulated, self.carried = float(frame_dt) + self.carried, 0.0
            self.time += simulated
            self.timings = {}
            error = getattr(self._settings(), "density_error_pct", math.nan)
            self.last_step = StepInfo(float(frame_dt), simulated, 0, False, 0, float(error),
                                      asleep=True)
            return self.last_step
        # which particles sleep this frame (per-particle sleep), seen by every system that runs
        sleep.before_frame(active + [s for s in self.frame_systems
                                     if esper.get_components(*s.requires)])
        bodies = esper.get_components(Fluid, Kernel, StepControl, Velocity)
        for _, (fluid, _, control, vel) in bodies:
            control.max_speed = self.max_speed(vel.data, fluid.count)
        totals = {s.name: 0.0 for s in active}
        remaining = float(frame_dt) + self.carried
        min_dt = max((c.min_dt for _, (_, _, c, _) in bodies), default=0.0)
        if remaining < min_dt:
            self.carried = remaining
            self.timings = {}
            self.last_step = StepInfo(float(frame_dt), 0.0, 0, False)
            return self.last_step
        self.carried = 0.0
        simulated = 0.0
        substeps = 0
        full_cap = min((c.max_substeps for _, (_, _, c, _) in bodies), default=1)
        level, cap = self._decide(bodies, remaining, full_cap, quality, max_substeps)
        settings = self._settings() if level else None
        if settings is not None:
            self.budget.apply(settings, level)
        start = time.perf_counter()
        try:
            while remaining > 0.0 and substeps < cap:
                dt_max = substep_limit(bodies)
                needed = substeps_for(remaining, dt_max)
                if needed > cap - substeps:
                    dt = dt_max               # slow motion: the frame will not end, full steps
                else:
                    dt = remaining / needed   # equal steps: a short one solves less (DFSPH)
                for system in active:
                    t0 = time.perf_counter()
                    system.process(dt)
                    totals[system.name] += time.perf_counter() - t0
                remaining = 0.0 if dt == remaining else remaining - dt
                simulated += dt
                substeps += 1
        finally:
            if settings is not None:          # the configured settings again (level 0)
                self.budget.apply(settings, 0)
        if self.budget.budget_ms is not None and quality is None:
            self.budget.learn(level, 1e3 * (time.perf_counter() - start), substeps)
        self.time += simulated
        for system in self.frame_systems:     # once a frame, after the substeps
            if substeps and esper.get_components(*system.requires):
                t0 = time.perf_counter()
                system.process(simulated)
                totals[system.name] = time.perf_counter() - t0
        if substeps:
            sleep.after_frame(active, simulated)
        self.timings = {name: 1e3 * s for name, s in totals.items()}
        error = getattr(self._settings(), "density_error_pct", math.nan)
        self.last_step = StepInfo(float(frame_dt), simulated, substeps, remaining > 0.0, level,
                                  float(error))
        return self.last_step


def substep_names(solver: str) -> list[str]:
    """The systems of one substep for ``solver``, in order. The SOURCES and FORCES slots take
    every registered system whose class says ``stage = SOURCES`` (FORCES, CONSTRAINTS), in registration
    order: an effect is one file and one line in systems/registry.py, nothing here."""
    slots = dict(SOLVERS[solver])
    for stage in (SOURCES, FORCES, CONSTRAINTS):
        slots[stage] = tuple(n for n, cls in REGISTRY.items() if getattr(cls, "stage", None) == stage)
    names: list[str] = []
    for name in SUBSTEP:
        names.extend(slots.get(name, ()) if name in SLOTS else (name,))
    return names


def frame_names() -> list[str]:
    """The systems that run once at the end of a frame (``stage = FRAME``), in registration
    order."""
    return [n for n, cls in REGISTRY.items() if getattr(cls, "stage", None) == FRAME]


def take_events() -> list:
    """The events queued in the current world's Outbox (systems.core.components), emptied:
    one cached esper lookup, an empty list where no trigger or splash ever made one."""
    return [event for _, outbox in esper.get_component(Outbox) for event in outbox.take()]


def solver_settings_class(solver: str):
    """The settings component of ``solver``: the ``settings`` class attribute of the first of
    its systems that names one (each solver's file defines its own)."""
    for names in SOLVERS[solver].values():
        for name in names:
            settings = getattr(REGISTRY[name], "settings", None)
            if settings is not None:
                return settings
    return None


def rigid_limit(rigid, kernel, ent) -> float:
    """The bodies' boundary friction's explicit limit 0.125 h² ρ0 / μ (inf without friction)."""
    mu = float(np.max(rigid.drag))
    material = esper.try_component(ent, Material)
    if mu <= 0.0 or material is None:
        return float("inf")
    return 0.125 * kernel.h ** 2 * material.rest_density / mu


def substeps_for(time_left: float, dt_max: float) -> int:
    """Substeps a frame of ``time_left`` s takes at substeps of at most ``dt_max`` (a
    rounding's worth over a whole number of them is not one more)."""
    ratio = time_left / dt_max
    return max(1, math.ceil(ratio * (1.0 - 1e-12))) if math.isfinite(ratio) else 1


def substep_limit(bodies) -> float:
    """Largest stable dt over all fluid bodies, the smallest of:

    * λ h / (c + |v|max) — CFL on the signal speed (sound speed or √(2 g H)) plus the flow;
    * λ √(h / a) with a = max(|g|, |a|max of the last substep) — the force limit (Monaghan
      1992): a particle must not be accelerated across a fraction of h in one step;
    * 0.125 h² ρ0 / μ when viscosity is explicit (``StepControl.viscous_dt``; implicit
      viscosity has no such limit, see systems/viscosity_implicit.py);
    * ``max_dt``; and dt ≤ 0.5 / s for a stirrer relaxing velocities at rate s.

    A fluid with floating bodies (systems/rigid_body.py) counts their fastest surface speed
    |v| + |ω| R in |v|max, and their boundary friction's 0.125 h² ρ0 / μ_drag."""
    limit = float("inf")
    for _, stirrer in esper.get_component(Stirrer):
        limit = min(limit, 0.5 / stirrer.strength)
    for ent, (_, kernel, control, _) in bodies:
        limit = min(limit, control.max_dt, control.viscous_dt)
        eos = esper.try_component(ent, WCSPH)
        flow = control.max_speed
        rigid = esper.try_component(ent, RigidBodies)
        if rigid is not None and rigid.count:
            flow = max(flow, rigid.max_speed)
            limit = min(limit, rigid_limit(rigid, kernel, ent))
        signal = ((eos.sound_speed if eos is not None else control.signal_speed)
                  + max(flow + control.kick_speed, control.source_speed))
        if signal > 0.0:
            limit = min(limit, control.cfl * kernel.h / signal)
        gravity = esper.try_component(ent, Gravity)
        g = float(np.sqrt(gravity.vector @ gravity.vector)) if gravity is not None else 0.0
        a = max(g, control.max_acceleration)
        if a > 0.0:
            limit = min(limit, control.cfl * math.sqrt(kernel.h / a))
    return limit
