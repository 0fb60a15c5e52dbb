"""Collision: keep every particle inside the domain box.

A particle found beyond a wall is put back on it; the normal velocity, if it points out, is
reflected with the walls' restitution e (1 = elastic, as in the original design; 0 = the water
stops at the wall), and the tangential velocity loses up to ``friction × Δv_normal`` (Coulomb),
never reversing. The boundary particles' pressure keeps particles off the walls in normal flow;
this is the guarantee that none ever leaves.
"""
import math

import esper
import numba

from systems.core.components import Domain, Fluid, Position, Velocity, Walls
from systems.core.kernels import FASTMATH
from systems.core.parallel import parallel_kernel


class Collision(esper.Processor):
    name = "collision"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    requires = (Fluid, Position, Velocity, Domain, Walls)

    def process(self, dt):
        for _, (fluid, pos, vel, domain, walls) in esper.get_components(*self.requires):
            lo, hi = domain.inner(pos.data.dtype)
            collide_with_box(pos.data, vel.data, fluid.awake, lo, hi, walls.restitution,
                             walls.friction)


@parallel_kernel(fastmath=FASTMATH)
def collide_with_box(pos, vel, n, lo, hi, restitution, friction):
    dim = pos.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            x = pos[i, d]
            outward = 0.0
            if x < lo[d]:
                pos[i, d] = lo[d]
                outward = -1.0
            elif x > hi[d]:
                pos[i, d] = hi[d]
                outward = 1.0
            if outward != 0.0:
                vn = vel[i, d] * outward
                if vn > 0.0:
                    dvn = (1.0 + restitution) * vn
                    vel[i, d] = -restitution * vn * outward
                    if friction > 0.0:
                        vt2 = 0.0
                        for e in range(dim):
                            if e != d:
                                vt2 += vel[i, e] * vel[i, e]
                        if vt2 > 0.0:
                            vt = math.sqrt(vt2)
                            scale = max(vt - friction * dvn, 0.0) / vt
                            for e in range(dim):
                                if e != d:
                                    vel[i, e] *= scale
