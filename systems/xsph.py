"""XSPH: velocity smoothing (Monaghan 1989; PBF's viscosity, Macklin & Müller 2013 eq. 17).

    vᵢ ← vᵢ + c Σⱼ (mⱼ/ρⱼ) (vⱼ − vᵢ) Wᵢⱼ          applied as aᵢ += that / dt

It damps the particle-scale velocity noise that incompressible solvers leave (a still pool
comes to rest) while keeping bulk motion; c ≈ 0.01–0.05. Runs only on bodies with an XSPH
component: DFSPH and PBF bodies get one by default.
"""
from dataclasses import dataclass

import esper
import numba

from systems.core.components import (Acceleration, Density, Fluid, FluidNeighbours, Kernel, Mass,
                               Position, Velocity)
from systems.core.grid import neighbour
from systems.core.kernels import FASTMATH, density_w_between
from systems.core.parallel import parallel_kernel


@dataclass(eq=False)
class XSPH:
    """XSPH strength c (dimensionless; 0 = off)."""
    strength: float = 0.02


class XSPHSmoothing(esper.Processor):
    name = "xsph"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    requires = (Fluid, XSPH, Position, Velocity, Mass, Density, Acceleration, Kernel,
                FluidNeighbours)

    def process(self, dt):
        if dt <= 0.0:
            return
        for _, (fluid, xsph, pos, vel, mass, rho, acc, kernel, nbrs) in \
                esper.get_components(*self.requires):
            xsph_smoothing(pos.data, vel.data, mass.data, rho.data, fluid.awake, nbrs.index,
                           nbrs.count, kernel.h, kernel.density_code, kernel.density_constant,
                           xsph.strength / dt, acc.data)


@parallel_kernel(fastmath=FASTMATH)
def xsph_smoothing(pos, vel, mass, rho, n, index, count, h, code, c_density, rate, acc):
    h2 = h * h
    last = pos.shape[1] - 1
    for i in numba.prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        # no branch in the loop, so that it vectorises (``density_w_between``): the self pair
        # adds w = 0 (its vⱼ − vᵢ is 0 too; the sums are never −0, so the bits hold), and in 2D
        # sz sums y again and is dropped
        for k in range(count[i]):
            j = neighbour(index, i, k)
            w_ij = mass[j] / rho[j] * density_w_between(pos, i, pos, j, code, h, h2)
            w = 0.0 if j == i else w_ij
            sx += w * (vel[j, 0] - vel[i, 0])
            sy += w * (vel[j, 1] - vel[i, 1])
            sz += w * (vel[j, last] - vel[i, last])
        s = rate * c_density
        acc[i, 0] += s * sx
        acc[i, 1] += s * sy
        if last == 2:
            acc[i, 2] += s * sz
