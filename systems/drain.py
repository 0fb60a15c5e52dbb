"""Drain: a box that removes the particles that enter it (the ``drain`` effect).

Each substep, before the neighbour grid, the live rows inside [lo, hi] are dropped and the
rest compacted in order (systems.core.particles.remove); ``removed`` counts them. The arrays keep
their capacity, so an emitter refills the rows without reallocating.
"""
from dataclasses import dataclass

import esper
import numpy as np

from systems.core import checks, particles
from systems.core.components import Fluid, Position
from systems.core.stages import SOURCES


@dataclass(eq=False)
class Drain:
    lo: np.ndarray
    hi: np.ndarray
    removed: int = 0


class DrainParticles(esper.Processor):
    name = "drain"
    effect = "drain"
    sleeping_rows = True     # removes rows from its box, which wakes first (systems/sleep.py)
    stage = SOURCES
    requires = (Fluid, Drain, Position)

    @staticmethod
    def attach(sim, lo, hi):
        """Put a drain box on the body (Simulation.add_effect("drain", lo=..., hi=...))."""
        lo = checks.vector("lo", lo, sim.dim)
        hi = checks.vector("hi", hi, sim.dim)
        if np.any(hi <= lo):
            raise ValueError(f"drain hi {hi.tolist()} must exceed lo {lo.tolist()} on every axis")
        drain = Drain(lo, hi)
        sim.attach(drain)
        return drain

    def at_rest(self, speed):
        """No water in any drain (systems/sleep.py)."""
        return not any(inside(drain, pos.data[:fluid.count]).any()
                       for _, (fluid, drain, pos) in esper.get_components(*self.requires))

    def wake_boxes(self, frame_dt):
        """The boxes of the drains with water in them: that water, and the water beside it
        that flows in after it, wakes."""
        return [(drain.lo, drain.hi) for _, (fluid, drain, pos) in esper.get_components(*self.requires)
                if inside(drain, pos.data[:fluid.count]).any()]

    def process(self, dt):
        for ent, (fluid, drain, pos) in esper.get_components(*self.requires):
            n = fluid.count
            if n == 0:
                continue
            within = inside(drain, pos.data[:n])
            if within.any():
                drain.removed += particles.remove(esper.components_for_entity(ent), ~within)


def inside(drain, x):
    """Which rows of ``x`` lie in the drain's box (faces included)."""
    return np.all((x >= drain.lo) & (x <= drain.hi), axis=1)
