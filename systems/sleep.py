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

With ``particles=True`` particles also sleep one by one, beside awake ones (WCSPH and PBF
bodies of one material): a particle whose neighbourhood has had nothing faster than ``speed``
for ``after`` seconds sleeps; its density, forces, solver rows and integration are not computed
and it keeps its last values, while it still serves as a neighbour of the awake ones — the
water above stands on it with its kept pressure. The grid sorts sleeping rows after the awake
ones (``Fluid.awake``, ``CellGrid.layers``), so each system computes a prefix of the rows.
Once a frame, before it (systems/core/sleeping.py), a particle wakes when something within
reach, or in the water above it, moves faster than twice ``speed``: water, or the reach of a
system that is not at rest and says where it acts this frame (``wake_boxes``: a stirrer, an
impulse, a blast, an emitter, a drain, a moving obstacle, a moving body). The water a system
holds awake every frame (``awake_boxes``: around each floating body, which only awake
particles push on) does not sleep, though the drag acts there. Every particle wakes while a
system that may write rows is active without saying it writes only the awake ones
(``sleeping_rows``), or is not at rest without naming its reach (a turning gravity), and when
the gravity changes or walls are added. The drag then acts on each particle with nothing
faster than ``calm`` near it. With every particle asleep, the body sleeps whole.
"""
import math
from dataclasses import dataclass

import esper
import numpy as np

from systems.core import checks
from systems.core.components import (BoundaryParticles, CellGrid, Fluid, Gravity, ListSkin,
                                     Phase, Position, SleepRows, Velocity)
from systems.core.grid import INDEX
from systems.core.sleeping import (ASLEEP, CALM, COLUMNS, MOVING, STILL, WAKE_FACTOR, WAKING,
                                   drag_calm_rows, heat_box, heat_columns, heat_moving_cells,
                                   settle_rows, spread_heat)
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
    # per-particle sleep: the body's solver, the frame's simulated seconds, and what waking
    # every row watches
    solver: str = ""
    last_frame: float = 0.0
    rows_gravity: np.ndarray | None = None
    rows_walls: int = -1
    # per cell: water or a system moves there, there or next to it (systems/core/sleeping.py)
    hot: np.ndarray | None = None
    near: np.ndarray | None = None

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
    sleeping_rows = True     # drags the awake rows only

    @staticmethod
    def attach(sim, speed=0.02, after=1.0, settle=1.0, calm=0.5, particles=False):
        """Let the body fall asleep (module docstring), one particle at a time with
        ``particles``; returns its ``Sleep``."""
        speed = checks.number("speed", speed, positive=True)
        after = checks.number("after", after, non_negative=True)
        if settle is not None:
            settle = checks.number("settle", settle, positive=True)
        calm = checks.number("calm", calm, positive=True)
        particles = checks.boolean("particles", particles)
        if sim.components_of(Sleep) is not None:
            raise ValueError("this body already has the sleep effect (remove_effect('sleep') "
                             "first to change its settings)")
        if particles:
            why = rows_cannot_sleep(sim.solver, sim.components_of)
            if why:
                raise ValueError(f"sleep(particles=True): {why}")
        sleep = Sleep(speed, after, settle, calm, solver=sim.solver)
        sim.attach(sleep)
        if particles:
            grid = sim.component(CellGrid)
            sim.attach(SleepRows(np.zeros((sim.component(Fluid).capacity, COLUMNS),
                                          sim.component(Position).data.dtype)))
            set_layers(grid, sim.component(Fluid), sim.components_of(ListSkin), 2)
            sleep.hot = np.zeros(len(grid.fill) // 2, np.uint8)
            sleep.near = np.zeros_like(sleep.hot)
        return sleep

    @staticmethod
    def detach(sim):
        """The sleep, and per-particle sleep's rows: every particle awake again."""
        if sim.components_of(SleepRows) is not None:
            sim.detach(SleepRows)
            set_layers(sim.component(CellGrid), sim.component(Fluid), sim.components_of(ListSkin), 1)
        sim.detach(Sleep)

    def process(self, dt):
        for ent, (fluid, sleep, vel) in esper.get_components(*self.requires):
            if sleep.settle is None or dt <= 0.0:
                continue
            factor = vel.data.dtype.type(math.exp(-dt / sleep.settle))
            rows = esper.try_component(ent, SleepRows)
            if rows is not None:        # per-particle sleep: the calm rows, wherever they are
                drag_calm_rows(vel.data, fluid.awake, rows.data, factor)
            elif sleep.calm_now:
                rows = vel.data[:fluid.count]
                np.multiply(rows, factor, out=rows)


def rows_cannot_sleep(solver, component) -> str:
    """Why this body's particles cannot sleep one by one ('' where they can)."""
    if solver not in ("wcsph", "pbf"):
        return f"the {solver} solver computes every row (wcsph and pbf sleep rows)"
    if component(Phase) is not None:
        return "a body of several materials computes every row"
    return ""


def set_layers(grid, fluid, skin, layers):
    """The grid's cell starts in ``layers`` layers (2: awake rows, then sleeping ones), and
    every row to be sorted afresh."""
    cells = len(grid.fill) // grid.layers
    grid.layers = layers
    grid.start = np.zeros(layers * cells + 1, INDEX)
    grid.fill = np.zeros(layers * cells, INDEX)
    wake_rows(grid, fluid, skin)


def wake_rows(grid, fluid, skin):
    """The rows no longer sorted sleeping-last: every system computes all of them until the
    grid sorts again (the next substep's first; lasting lists are built anew then)."""
    fluid.asleep = 0
    grid.sorted_rows = -1
    grid.solver_sorted = False
    if skin is not None:
        skin.built_rows = -1


def before_frame(systems):
    """Per-particle sleep, once a frame before it (module docstring): which rows wake, which
    fall asleep. A body whose rows changed re-sorts at the frame's first substep."""
    for ent, (fluid, sleep, pos, vel, gravity) in _bodies():
        rows = esper.try_component(ent, SleepRows)
        if rows is None:
            continue
        grid = esper.component_for_entity(ent, CellGrid)
        skin = esper.try_component(ent, ListSkin)
        boundary = esper.try_component(ent, BoundaryParticles)
        walls = len(boundary.position) if boundary is not None else 0
        n = fluid.count
        everyone = (sleep.rows_gravity is None or walls != sleep.rows_walls
                    or not np.array_equal(gravity.vector, sleep.rows_gravity)
                    or rows_cannot_sleep(sleep.solver, lambda kind, e=ent: esper.try_component(e, kind)))
        boxes, held = [], []
        for system in systems:
            if not getattr(system, "sleeping_rows", False):
                everyone = True
                continue
            holds = getattr(system, "awake_boxes", None)
            if holds is not None:
                held += holds(sleep.last_frame)
            if not at_rest(system, sleep.speed):
                reach = getattr(system, "wake_boxes", None)
                if reach is None:
                    everyone = True
                else:
                    boxes += reach(sleep.last_frame)
        sleep.rows_gravity, sleep.rows_walls = gravity.vector.copy(), walls
        if everyone:                   # and the drag where the whole body is calm
            if fluid.asleep or np.any(rows.data[:n, ASLEEP] != 0.0):
                wake_rows(grid, fluid, skin)
            rows.data[:n, STILL] = rows.data[:n, ASLEEP] = 0.0
            rows.data[:n, CALM] = 1.0 if sleep.calm_now else 0.0
            continue
        hot = sleep.hot
        hot[:] = 0
        # bit k (MOVING, WAKING, FAST) for rows faster than speeds[k]; sleeping rows are slow
        speeds = np.array([sleep.speed, WAKE_FACTOR * sleep.speed, sleep.calm])
        heat_moving_cells(pos.data, vel.data, fluid.awake, speeds, sleep.last_frame, grid.origin,
                          grid.inv_cell, grid.dims, hot)
        for lo, hi in boxes:
            heat_box(lo, hi, grid.origin, grid.inv_cell, grid.dims, hot)
        for lo, hi in held:          # kept awake, not kept from the drag
            heat_box(lo, hi, grid.origin, grid.inv_cell, grid.dims, hot, MOVING | WAKING)
        g = gravity.vector
        if np.any(g != 0.0):
            axis = int(np.argmax(np.abs(g)))
            heat_columns(hot, grid.dims, axis, bool(g[axis] < 0.0))
        near = sleep.near
        spread_heat(hot, grid.dims, near)
        if settle_rows(pos.data, n, near, grid.origin, grid.inv_cell, grid.dims,
                       sleep.last_frame, sleep.after, rows.data):
            wake_rows(grid, fluid, skin)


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
        sleep.last_frame = simulated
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
