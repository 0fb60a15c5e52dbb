"""Stir: the mouse (or a scripted path) pushes or pulls the water near it.

Runs only while a Stirrer entity exists (the demo creates it on mouse-down and deletes it on
mouse-up), so water nobody touches pays nothing. Weight w = (1 − d²/R²)² within the radius R;
push: aᵢ += s·w·(v_stirrer − vᵢ); attract: aᵢ += w·(s²·(x_stirrer − xᵢ) − s·vᵢ).
"""
import esper
import numba
import numpy as np

from systems.core.components import Acceleration, Fluid, Position, Stirrer, Velocity
from systems.core.kernels import FASTMATH
from systems.core.parallel import parallel_kernel

MODES = {"push": 0, "attract": 1}


class Stir(esper.Processor):
    name = "stir"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    effect = "stir"

    @staticmethod
    def attach(sim, position, velocity=None, radius=0.25, strength=30.0, mode="push"):
        """A stirrer held still in the water (Simulation.stir); the demo's mouse moves it."""
        return sim.stir(position, velocity, radius, strength, mode)

    @staticmethod
    def detach(sim):
        sim.stop_stirring()
    requires = (Stirrer,)
    fluid = (Fluid, Position, Velocity, Acceleration)

    def at_rest(self, speed):
        """No water within any stirrer's reach (systems/sleep.py)."""
        for _, stirrer in esper.get_component(Stirrer):
            for _, (fluid, pos, _, _) in esper.get_components(*self.fluid):
                if any_within(pos.data, fluid.count, stirrer.position, stirrer.radius):
                    return False
        return True

    def wake_boxes(self, frame_dt):
        """Where the stirrers may push within a frame: their reach, and as far as they move."""
        boxes = []
        for _, stirrer in esper.get_component(Stirrer):
            reach = stirrer.radius + float(np.linalg.norm(stirrer.velocity)) * frame_dt
            boxes.append((stirrer.position - reach, stirrer.position + reach))
        return boxes

    def process(self, dt):
        for _, stirrer in esper.get_component(Stirrer):
            for _, (fluid, pos, vel, acc) in esper.get_components(*self.fluid):
                stir(pos.data, vel.data, fluid.awake, stirrer.position, stirrer.velocity,
                     stirrer.radius, stirrer.strength, MODES[stirrer.mode], acc.data)


@numba.njit(cache=True)
def any_within(pos, n, centre, radius):
    """Whether any of rows 0..n-1 lies within ``radius`` of ``centre`` (stops at the first)."""
    for i in range(n):
        d2 = 0.0
        for d in range(pos.shape[1]):
            e = pos[i, d] - centre[d]
            d2 += e * e
        if d2 < radius * radius:
            return True
    return False


@parallel_kernel(fastmath=FASTMATH)
def stir(pos, vel, n, centre, velocity, radius, strength, mode, acc):
    dim = pos.shape[1]
    r2max = radius * radius
    for i in numba.prange(n):
        d2 = 0.0
        for d in range(dim):
            e = pos[i, d] - centre[d]
            d2 += e * e
        if d2 >= r2max:
            continue
        q = 1.0 - d2 / r2max
        w = q * q
        for d in range(dim):
            if mode == 0:
                acc[i, d] += strength * w * (velocity[d] - vel[i, d])
            else:
                acc[i, d] += w * (strength * strength * (centre[d] - pos[i, d])
                                  - strength * vel[i, d])
