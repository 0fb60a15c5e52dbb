"""Sleep: water that has come to rest stops costing anything (the ``sleep`` effect).

``Simulation.add_effect("sleep")`` lets a body of water fall asleep, as a rigid-body engine's
island does (Box2D, Bullet): after ``after`` seconds in which 99 % of its particles are slower
than ``speed`` and nothing acts on it, the schedule (engine/schedule.py) stops running its
substeps. Time goes on; positions, velocities, densities and pressures keep their last values,
so the pool keeps its surface and its volume exactly, and whatever reads the water (queries,
the renderer, triggers) reads the same water. A frame asleep costs a comparison of the rows
with the copies taken when it fell asleep.

It wakes at the start of the first frame in which something can move it, and simulates that
frame: particles added or removed, any row written (a restored snapshot, an impulse, a blast),
gravity changed, a wall added, and any active system that says it is not at rest — a stirrer
with water in reach, an emitter that is on, a drain with water in it, a turning gravity, a
moving obstacle, a body that moves, is driven or is pushed (``at_rest`` below). The body wakes
as a whole and goes on from exactly the state it stopped in: no seam, no jump.

Water rarely stops by itself: a stirred 20k pool still sloshes at 0.1 m/s 40 s later (its
seiche), and a solver's residual corrections keep a few mm/s. So, while the water is calm (every
particle slower than ``calm``), a drag relaxes velocities to zero with time constant ``settle``
(v ← v e^(−dt/settle) each substep, exact for any dt), which a game's still pond wants anyway;
``settle=None`` leaves the motion alone (then water sleeps only if it gets still on its own).
The drag acts only on calm water: a splash, a falling blob or a stirred pool is not calm (one
fast particle is enough).
Slow flows (honey creeping down a slope) are calm too: give such a scene ``settle=None``.

Sleep is the whole body's: one stirred corner keeps the whole pool awake. Particles that sleep
one by one beside awake ones are not built (docs/performance.md, "Sleeping water").
"""
import math
from dataclasses import dataclass

import esper
import numpy as np

from systems.core import checks
from systems.core.components import BoundaryParticles, Fluid, Gravity, Position, Velocity
from systems.core.stages import CONSTRAINTS, FORCES, SOURCES

STILL_SHARE = 0.01      # the share of particles that may be faster than ``speed``


@dataclass(eq=False)
class Sleep:
    """A body's sleep settings and state (module docstring)."""
    speed: float = 0.02          # m/s: still when 99 % of the particles are slower
    after: float = 1.0           # s of stillness before it sleeps
    settle: float | None = 1.0   # s: the calm water's drag time constant; None: no drag
    calm: float = 0.5            # m/s: the drag acts while every particle is slower
    still: float = 0.0           # s the water has been still and nothing acted on it
    calm_now: bool = False       # the last frame ended calm: the drag acts this frame
    asleep: bool = False
    # what it was when it fell asleep: any difference wakes it
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    gravity: np.ndarray | None = None
    walls: int = 0

    def freeze(self, fluid, pos, vel, gravity, boundary):
        n = fluid.count
        self.positions, self.velocities = pos.data[:n].copy(), vel.data[:n].copy()
        self.gravity = gravity.vector.copy()
        self.walls = len(boundary.position) if boundary is not None else 0
        self.asleep = True

    def wake(self):
        self.asleep, self.still = False, 0.0
        self.positions = self.velocities = self.gravity = None

    def unchanged(self, fluid, pos, vel, gravity, boundary) -> bool:
        n = fluid.count
        return (self.positions is not None and n == len(self.positions)
                and (len(boundary.position) if boundary is not None else 0) == self.walls
                and np.array_equal(gravity.vector, self.gravity)
                and np.array_equal(pos.data[:n], self.positions)
                and np.array_equal(vel.data[:n], self.velocities))


class SettleWater(esper.Processor):
    """The drag on calm water (module docstring); the sleeping itself is the schedule's."""
    name = "sleep"
    effect = "sleep"
    stage = FORCES
    requires = (Fluid, Sleep, Velocity)

    @staticmethod
    def attach(sim, speed=0.02, after=1.0, settle=1.0, calm=0.5):
        """Let the body fall asleep (module docstring); returns its ``Sleep``."""
        speed = checks.number("speed", speed, positive=True)
        after = checks.number("after", after, non_negative=True)
        if settle is not None:
            settle = checks.number("settle", settle, positive=True)
        calm = checks.number("calm", calm, positive=True)
        if sim.components_of(Sleep) is not None:
            raise ValueError("this body already has the sleep effect (remove_effect('sleep') "
                             "first to change its settings)")
        sleep = Sleep(speed, after, settle, calm)
        sim.attach(sleep)
        return sleep

    def process(self, dt):
        for _, (fluid, sleep, vel) in esper.get_components(*self.requires):
            if sleep.settle is not None and sleep.calm_now and dt > 0.0:
                rows = vel.data[:fluid.count]
                np.multiply(rows, rows.dtype.type(math.exp(-dt / sleep.settle)), out=rows)


def at_rest(system, speed: float) -> bool:
    """Would ``system``, run now, leave water slower than ``speed`` m/s alone? A system says
    so with an ``at_rest(speed)`` method, or ``at_rest = True`` when it never moves water at
    rest; without either, the water's own dynamics and the
    forces (no stage, FORCES) and what runs once a frame (FRAME) are at rest, and whatever
    adds, removes, moves or pushes (SOURCES, CONSTRAINTS) is not: a new effect keeps the water
    awake until it says otherwise."""
    check = getattr(system, "at_rest", None)
    if check is not None:
        return bool(check(speed) if callable(check) else check)
    return getattr(system, "stage", None) not in (SOURCES, CONSTRAINTS)


def _bodies():
    return esper.get_components(Fluid, Sleep, Position, Velocity, Gravity)


def stays_asleep(systems) -> bool:
    """True when this frame need not simulate: every fluid body of the current world has the
    sleep effect and sleeps, nothing changed it since, and every one of ``systems`` (the
    schedule's active ones) is at rest. Otherwise every body wakes and False. Without the
    effect, one esper look-up."""
    found = _bodies()
    if not found or len(found) != len(esper.get_component(Fluid)):
        return False
    if not all(sleep.asleep for _, (_, sleep, *_rest) in found):
        return False
    for ent, (fluid, sleep, pos, vel, gravity) in found:
        boundary = esper.try_component(ent, BoundaryParticles)
        if (not sleep.unchanged(fluid, pos, vel, gravity, boundary)
                or not all(at_rest(s, sleep.speed) for s in systems)):
            for _, (_, other, *_rest) in found:
                other.wake()
            return False
    return True


def after_frame(systems, simulated: float):
    """After a frame that simulated: is each body's water calm, and still? A body still for
    ``after`` seconds, with every one of ``systems`` at rest, falls asleep."""
    for ent, (fluid, sleep, pos, vel, gravity) in _bodies():
        n = fluid.count
        v = vel.data[:n]
        speed2 = np.einsum("ij,ij->i", v, v)
        allowed = STILL_SHARE * n
        sleep.calm_now = bool(np.max(speed2, initial=0.0) < sleep.calm ** 2)
        still = (np.count_nonzero(speed2 > sleep.speed ** 2) <= allowed
                 and all(at_rest(s, sleep.speed) for s in systems))
        sleep.still = sleep.still + simulated if still else 0.0
        if still and sleep.still >= sleep.after:
            sleep.freeze(fluid, pos, vel, gravity, esper.try_component(ent, BoundaryParticles))
