"""Blast: a radial kick from a point, strongest at the centre, nothing at the radius (the
``blast`` effect).

``sim.blast(centre, radius, strength)`` (or ``sim.add_effect("blast", centre=..., radius=...,
strength=...)``) queues one blast; at the start of the next substep (the SOURCES stage, before
the neighbour grid) every fluid particle at a distance r = |xᵢ − c| < R of the centre c gets

    vᵢ ← vᵢ + s·(1 − r/R)·(xᵢ − c)/r        (s = ``strength``, m/s; R = ``radius``, m)

— an explosion's push, falling linearly to zero at the radius. A particle exactly at the
centre has no direction and is left alone. A negative strength pulls inwards (an implosion).
Velocities change, positions do not.

Why queued: several blasts in one frame must all apply, and ``sim.attach`` would replace one
component by the next. Blasts wait in a ``BlastQueue`` on an entity of the body's own world,
applied in the order given and then deleted, exactly as impulses are (systems/impulse.py:
``enqueue`` and ``drain_queue``); a frame without blasts does not call this system. All queued
blasts are applied in one parallel pass, each particle adding its kicks in queue order, so the
result is bit-identical to applying them one at a time. In a substep, impulses are applied
before blasts (registration order in systems/registry.py).
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.kernels import FASTMATH
from systems.core.stages import SOURCES
from systems.core.parallel import parallel_kernel
from systems.impulse import drain_queue, enqueue


@dataclass(eq=False)
class Blast:
    """One queued blast: ``centre`` (m, float64), ``radius`` (m) and ``strength`` (m/s)."""
    centre: np.ndarray
    radius: float
    strength: float


@dataclass(eq=False)
class BlastQueue:
    """The blasts waiting for the next substep, in order, on an entity of their own."""
    items: list = field(default_factory=list)


class ApplyBlasts(esper.Processor):
    name = "blast"
    effect = "blast"
    one_shot = True     # a kick, not something the body goes on simulating: not in sim.effects
    sleeping_rows = True     # kicks the awake rows, its balls woken first (systems/sleep.py)
    stage = SOURCES
    requires = (BlastQueue,)

    def wake_boxes(self, frame_dt):
        """The queued blasts' reach: the particles in it wake before the kick."""
        return [(it.centre - it.radius, it.centre + it.radius)
                for _, queue in esper.get_component(BlastQueue) for it in queue.items]

    @staticmethod
    def attach(sim, centre, radius, strength):
        """Queue a blast of ``strength`` m/s at ``centre`` reaching ``radius`` m, applied at
        the start of the next substep; returns the queued ``Blast``."""
        c = checks.vector("centre", centre, sim.dim)
        r = checks.number("radius", radius, positive=True)
        s = checks.number("strength", strength)
        return enqueue(sim, BlastQueue, Blast(c, r, s), abs(s))

    def process(self, dt):
        drain_queue(BlastQueue, _apply)


def _apply(fluid, pos, vel, items):
    dim = pos.data.shape[1]
    centres = np.ascontiguousarray(np.array([it.centre for it in items], np.float64).reshape(-1, dim))
    radii = np.array([it.radius for it in items], np.float64)
    strengths = np.array([it.strength for it in items], np.float64)
    add_blasts(pos.data, vel.data, fluid.awake, centres, radii, strengths)


@parallel_kernel(fastmath=FASTMATH)
def add_blasts(pos, vel, n, centres, radii, strengths):
    """vᵢ += s_k (1 − r/R_k) (xᵢ − c_k)/r for each queued blast k with 0 < r < R_k, in order."""
    dim = pos.shape[1]
    m = radii.shape[0]
    for i in numba.prange(n):
        for k in range(m):
            r2 = 0.0
            for d in range(dim):
                e = pos[i, d] - centres[k, d]
                r2 += e * e
            big = radii[k]
            if r2 == 0.0 or r2 >= big * big:
                continue
            r = np.sqrt(r2)
            f = strengths[k] * (1.0 - r / big) / r
            for d in range(dim):
                vel[i, d] += f * (pos[i, d] - centres[k, d])
