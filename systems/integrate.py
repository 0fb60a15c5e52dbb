"""Integrate: symplectic Euler, v ← v + dt (a + g), then x ← x + dt v.

Gravity is applied here rather than by a system of its own: it is uniform, so adding it in the
kick costs nothing, where a separate GravityForce pass would cost a parallel region and a sweep
over the accelerations each substep. Integrate also clears the accelerations it consumed (the
force systems of the next substep add into them) and reports the largest speed, which sets the
next substep's CFL time step, and the largest acceleration, which sets its force limit.
"""
import math

import esper
import numba

from systems.core.components import Acceleration, Fluid, Gravity, Position, StepControl, Velocity
from systems.core.kernels import FASTMATH
from systems.core.parallel import parallel_kernel


class Integrate(esper.Processor):
    name = "integrate"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    requires = (Fluid, Position, Velocity, Acceleration, Gravity, StepControl)

    def process(self, dt):
        for _, (fluid, pos, vel, acc, gravity, control) in esper.get_components(*self.requires):
            control.max_speed, control.max_acceleration = symplectic_euler(
                pos.data, vel.data, acc.data, fluid.awake, gravity.vector, dt)


@parallel_kernel(fastmath=FASTMATH)
def symplectic_euler(pos, vel, acc, n, gravity, dt):
    dim = pos.shape[1]
    fastest2 = 0.0
    hardest2 = 0.0
    for i in numba.prange(n):
        v2 = 0.0
        a2 = 0.0
        for d in range(dim):
            a = acc[i, d] + gravity[d]
            v = vel[i, d] + dt * a
            vel[i, d] = v
            pos[i, d] += dt * v
            acc[i, d] = 0.0
            v2 += v * v
            a2 += a * a
        fastest2 = max(fastest2, v2)
        hardest2 = max(hardest2, a2)
    return math.sqrt(fastest2), math.sqrt(hardest2)


@parallel_kernel(fastmath=FASTMATH)
def predict_velocity(vel, acc, gravity, n, dt, v_star):
    """v* = v + dt (a + g): the velocity Integrate would give now, for solvers that correct it
    first (DFSPH's pressure solve, implicit viscosity)."""
    dim = vel.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            v_star[i, d] = vel[i, d] + dt * (acc[i, d] + gravity[d])


@parallel_kernel(fastmath=FASTMATH)
def max_speed(vel, n):
    """Largest |v| over rows 0..n-1 (a max: exact whatever the thread count)."""
    dim = vel.shape[1]
    fastest2 = 0.0
    for i in numba.prange(n):
        v2 = 0.0
        for d in range(dim):
            v2 += vel[i, d] * vel[i, d]
        fastest2 = max(fastest2, v2)
    return math.sqrt(fastest2)
