"""The pressure's reaction on floating bodies (systems/body_coupling.py): WCSPH's and DFSPH's
wall term given back, +mᵢ ρ0 V_b (pᵢ/ρᵢ²) ∇W, and PBF's −Σᵢ mᵢ Δxᵢ⁽ᵇ⁾/dt². It runs as the first
constraint of the substep, before the bodies move (systems/rigid_body.py), so the force it
sums is the one of the positions the solver saw.
"""
import esper
import numpy as np

from systems.body_coupling import COUPLED, give, per_body, reaction
from systems.core.components import Pressure
from systems.core.stages import CONSTRAINTS
from systems.pbf import PBF


class BodyReaction(esper.Processor):
    """The pressure solver's push on the bodies (systems/body_coupling.py's docstring), first
    of the constraints: Integrate has drifted the water, so the positions the solver used are
    x − dt·v (PBF's own sorted buffers are untouched)."""
    name = "body_forces"
    sleeping_rows = True     # the awake rows only: those near a body (systems/sleep.py)
    stage = CONSTRAINTS
    requires = COUPLED + (Pressure,)

    at_rest = True      # whether the bodies move is body_integrate's to say (systems/sleep.py)

    def process(self, dt):
        for ent, (fluid, bodies, pos, vel, mass, rho, kernel, material, boundary, bnbrs,
                  p) in esper.get_components(*self.requires):
            n = fluid.awake
            if bodies.count == 0 or n == 0 or dt <= 0.0:
                continue
            out = per_body(bodies)
            pbf = esper.try_component(ent, PBF)
            if pbf is None:
                coef = (mass.data[:n] * material.rest_density * p.data[:n]
                        / (rho.data[:n] * rho.data[:n])).astype(np.float64)
                before = pos.data[:n] - dt * vel.data[:n]
                reaction(before, n, coef, bnbrs.index, bnbrs.count, boundary.position,
                         boundary.volume, boundary.owner, bodies.position, kernel.h,
                         kernel.spiky_grad, out)
            else:
                # PBF's lists, λ and sorted_mass are in the order it solved in (its sort of x*,
                # or the rows' own with lasting lists); its Jacobi buffers swap each iteration,
                # so the corrected x* in that order is sorted_x after an even count (with
                # lasting lists both buffers hold it)
                x = pbf.sorted_x if pbf.iterations % 2 == 0 else pbf.moved_x
                coef = -pbf.sorted_mass[:n] * pbf.lam_sum[:n] / (dt * dt)
                reaction(x, n, coef.astype(np.float64), bnbrs.index, bnbrs.count,
                         boundary.position, boundary.volume, boundary.owner, bodies.position,
                         kernel.h, kernel.spiky_grad, out)
            give(bodies, out, kernel)
