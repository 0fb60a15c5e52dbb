"""GravityTurn: gravity that changes while the scene runs (the ``gravity`` effect).

``Simulation.add_effect("gravity", vector=..., turn=ω)`` sets the body's gravity and, with
ω ≠ 0 (rad/s), turns it about the z axis at that rate — a tank being tilted, the classic
game mechanic. Only a turning gravity needs this system; a fixed new vector costs nothing.
"""
import math
from dataclasses import dataclass

import esper

from systems.core import checks
from systems.core.components import Fluid, Gravity
from systems.core.stages import SOURCES


@dataclass(eq=False)
class GravityTurnRate:
    rate: float          # rad/s, counter-clockwise in the x-y plane


class GravityTurn(esper.Processor):
    name = "gravity_turn"
    effect = "gravity"
    # touches no rows; while it turns, with no wake_boxes, every particle wakes (systems/sleep.py)
    sleeping_rows = True
    stage = SOURCES
    requires = (Fluid, Gravity, GravityTurnRate)

    @staticmethod
    def attach(sim, vector=None, turn=0.0):
        if vector is not None:
            sim.set_gravity(vector)
        turn = checks.number("turn", turn)
        if turn != 0.0:
            sim.attach(GravityTurnRate(turn))

    def at_rest(self, speed):
        """Gravity does not turn (systems/sleep.py)."""
        return all(t.rate == 0.0 for _, (_, _, t) in esper.get_components(*self.requires))

    def process(self, dt):
        for _, (_, gravity, turning) in esper.get_components(*self.requires):
            c, s = math.cos(turning.rate * dt), math.sin(turning.rate * dt)
            gx, gy = gravity.vector[0], gravity.vector[1]
            gravity.vector[0] = c * gx - s * gy
            gravity.vector[1] = s * gx + c * gy
