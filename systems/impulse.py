"""Impulse: a game's kick to the water in a region (the ``impulse`` effect).

``sim.apply_impulse(region, delta_v)`` (or ``sim.add_effect("impulse", region=...,
delta_v=...)``) queues one impulse; at the start of the next substep (the SOURCES stage,
before the neighbour grid) every fluid particle whose centre lies in ``region`` (a Box,
Circle or Sphere of systems.core.regions, boundary included) gets

    vᵢ ← vᵢ + Δv        (Δv = ``delta_v``, m/s, one component per axis)

— a change of momentum Σ mᵢ·Δv over the particles inside. Velocities change, positions do
not: the substep then integrates the new velocities as if they had always been there.

Why a queue on an entity of its own: ``sim.attach`` replaces a component of the same type, so
one component on the fluid entity would hold one impulse per frame. The impulses wait in an
``ImpulseQueue`` on an entity of the body's own esper world (the world the body's systems run
in, embedded or not), created by the first impulse and appended to by the next ones; the
system applies every queued impulse, in the order they were given, and deletes the entity
(immediately). A frame without impulses pays nothing: no entity has an ``ImpulseQueue``, so
the schedule does not call this system. In the frame with them, the substeps after the first
find the queue gone and return at once.

All queued impulses are applied in one parallel pass over the particles; each particle adds
its Δv's in queue order, so the result is bit-identical to applying them one at a time. A
paused frame (``step(0)``) or one shorter than ``StepControl.min_dt`` runs no substep: the
queue then waits for the next substep that runs. The substep that applies a kick was sized
(engine.schedule.substep_limit) for the speeds before it; the ones after it are sized for the
new speeds. Across kinds, a substep applies the impulses before the blasts (systems/blast.py):
registration order in systems/registry.py.
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.components import Fluid, Position, StepControl, Velocity
from systems.core.kernels import FASTMATH
from systems.core.regions import inside, packed_bounds, region as checked_region
from systems.core.stages import SOURCES
from systems.core.parallel import parallel_kernel


@dataclass(eq=False)
class Impulse:
    """One queued impulse: its region as the kernels read it (systems.core.regions: kind, a,
    b) and ``delta_v`` (m/s), float64."""
    kind: int
    a: np.ndarray
    b: np.ndarray
    delta_v: np.ndarray


@dataclass(eq=False)
class ImpulseQueue:
    """The impulses waiting for the next substep, in order, on an entity of their own."""
    items: list = field(default_factory=list)


def enqueue(sim, queue_type, item, speed):
    """Append ``item`` to the ``queue_type`` queue in ``sim``'s own world (creating its entity
    if this is the first of the frame); returns ``item``. ``speed`` (m/s), the most it adds
    to a particle, is counted in the next substep's CFL (StepControl.kick_speed). Shared
    with systems/blast.py."""
    sim.component(StepControl).kick_speed += speed
    with sim._body.in_world():
        found = esper.get_component(queue_type)
        if found:
            found[0][1].items.append(item)
        else:
            esper.create_entity(queue_type([item]))
    return item


def drain_queue(queue_type, apply):
    """Call ``apply(fluid, pos, vel, items)`` on every fluid body of the current world for each
    ``queue_type`` entity, then delete the entity. Without one it costs one esper look-up."""
    queued = list(esper.get_component(queue_type))
    for ent, queue in queued:
        for _, (fluid, pos, vel, control) in esper.get_components(Fluid, Position, Velocity,
                                                                   StepControl):
            if queue.items and fluid.count:
                apply(fluid, pos, vel, queue.items)
            control.kick_speed = 0.0      # applied: the speeds they gave are max_speed's now
        esper.delete_entity(ent, immediate=True)


class ApplyImpulses(esper.Processor):
    name = "impulse"
    effect = "impulse"
    one_shot = True     # a kick, not something the body goes on simulating: not in sim.effects
    sleeping_rows = True     # kicks the awake rows, its regions woken first (systems/sleep.py)
    stage = SOURCES
    requires = (ImpulseQueue,)

    def wake_boxes(self, frame_dt):
        """The queued impulses' regions: the particles in them wake before the kick."""
        return [packed_bounds(it.kind, it.a, it.b)
                for _, queue in esper.get_component(ImpulseQueue) for it in queue.items]

    @staticmethod
    def attach(sim, region, delta_v):
        """Queue Δv = ``delta_v`` (m/s) for every particle in ``region`` (a Box, Circle or
        Sphere) at the start of the next substep; returns the queued ``Impulse``."""
        kind, a, b = checked_region("region", region, sim.dim)
        dv = checks.vector("delta_v", delta_v, sim.dim)
        return enqueue(sim, ImpulseQueue, Impulse(int(kind), a, b, dv), float(np.sqrt(dv @ dv)))

    def process(self, dt):
        drain_queue(ImpulseQueue, _apply)


def _apply(fluid, pos, vel, items):
    dim = pos.data.shape[1]
    kinds = np.array([it.kind for it in items], np.int64)
    a = np.ascontiguousarray(np.array([it.a for it in items], np.float64).reshape(-1, dim))
    b = np.ascontiguousarray(np.array([it.b for it in items], np.float64).reshape(-1, dim))
    dv = np.ascontiguousarray(np.array([it.delta_v for it in items], np.float64).reshape(-1, dim))
    add_impulses(pos.data, vel.data, fluid.awake, kinds, a, b, dv)


@parallel_kernel(fastmath=FASTMATH)
def add_impulses(pos, vel, n, kinds, a, b, delta_v):
    """vᵢ += Δv_k for each queued impulse k whose region holds xᵢ, k in queue order."""
    dim = pos.shape[1]
    m = kinds.shape[0]
    for i in numba.prange(n):
        for k in range(m):
            if inside(pos, i, kinds[k], a[k], b[k]):
                for d in range(dim):
                    vel[i, d] += delta_v[k, d]
