"""ViscosityForce: explicit viscosity, aᵢ += (μ/ρᵢ) Σⱼ mⱼ (vⱼ − vᵢ)/ρⱼ ∇²W(rᵢⱼ).

The pair terms are equal and opposite (mᵢ mⱼ/(ρᵢ ρⱼ) is symmetric), so momentum is conserved.
∇²W is the viscosity-kernel Laplacian of systems.core.kernels (2D and 3D). Runs only on bodies that
have a Viscosity component.

A body of several materials (it has a ``Phase``) takes μ per pair of particles,
aᵢ += (1/ρᵢ) Σⱼ μᵢⱼ mⱼ (vⱼ − vᵢ)/ρⱼ ∇²W with μᵢⱼ the harmonic mean of the two materials'
viscosities (systems.core.materials.pair_viscosity): symmetric, so momentum is still conserved.
"""
import math

import esper
import numba
import numpy as np

from systems.core.components import (Acceleration, Density, Fluid, FluidNeighbours, Kernel, Mass,
                               Phase, Position, Velocity, Viscosity)
from systems.core import checks
from systems.core.grid import neighbour
from systems.core.kernels import FASTMATH, separation, viscosity_laplacian
from systems.core.materials import pair_viscosity
from systems.core.parallel import parallel_kernel
from systems.viscosity_implicit import ImplicitViscosity, ViscousCorrection

VISCOSITY_SOLVERS = ("auto", "explicit", "implicit")


class ViscosityForce(esper.Processor):
    name = "viscosity_force"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    effect = "viscosity"

    @staticmethod
    def attach(sim, solver="auto"):
        """The material's viscosity, explicit or implicit (``solver``: "auto", "explicit",
        "implicit"; see Simulation's ``viscosity_solver``)."""
        checks.choice("viscosity solver", solver, VISCOSITY_SOLVERS)
        if max(m.viscosity for m in sim.materials) <= 0:
            names = ", ".join(repr(m.name) for m in sim.materials)
            raise ValueError(f"material {names} has no viscosity to simulate" if len(sim.materials) == 1
                             else f"materials {names} have no viscosity to simulate")
        return attach_viscosity(sim, solver)

    @staticmethod
    def detach(sim):
        """No viscosity, explicit or implicit, and no viscous time-step limit."""
        for kind in (Viscosity, ImplicitViscosity, ViscousCorrection):
            sim.detach(kind)
        sim._control.viscous_dt = float("inf")
    requires = (Fluid, Viscosity, Position, Velocity, Mass, Density, Acceleration, Kernel,
                FluidNeighbours)

    def process(self, dt):
        for ent, (fluid, visc, pos, vel, mass, rho, acc, kernel, nbrs) in \
                esper.get_components(*self.requires):
            phase = esper.try_component(ent, Phase)
            if phase is None:
                explicit_viscosity(pos.data, vel.data, mass.data, rho.data, fluid.awake,
                                   nbrs.index, nbrs.count, kernel.h, kernel.viscosity_laplacian,
                                   visc.dynamic, acc.data)
            else:
                explicit_viscosity_phases(pos.data, vel.data, mass.data, rho.data, fluid.awake,
                                          nbrs.index, nbrs.count, kernel.h,
                                          kernel.viscosity_laplacian, phase.data,
                                          phase.pair_viscosity, acc.data)


@parallel_kernel(fastmath=FASTMATH)
def explicit_viscosity(pos, vel, mass, rho, n, index, count, h, c_lap, mu, acc):
    dim = pos.shape[1]
    for i in numba.prange(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            _, _, _, r2 = separation(pos, i, pos, j)
            w = mass[j] / rho[j] * viscosity_laplacian(math.sqrt(r2), h, c_lap)
            ax += w * (vel[j, 0] - vel[i, 0])
            ay += w * (vel[j, 1] - vel[i, 1])
            if dim == 3:
                az += w * (vel[j, 2] - vel[i, 2])
        s = mu / rho[i]
        acc[i, 0] += s * ax
        acc[i, 1] += s * ay
        if dim == 3:
            acc[i, 2] += s * az


@parallel_kernel(fastmath=FASTMATH)
def explicit_viscosity_phases(pos, vel, mass, rho, n, index, count, h, c_lap, phase, pair_mu,
                              acc):
    """aᵢ += (1/ρᵢ) Σⱼ μᵢⱼ mⱼ (vⱼ − vᵢ)/ρⱼ ∇²W, μᵢⱼ = pair_mu[phase[i], phase[j]]."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        a = phase[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            _, _, _, r2 = separation(pos, i, pos, j)
            w = (pair_mu[a, phase[j]] * mass[j] / rho[j]
                 * viscosity_laplacian(math.sqrt(r2), h, c_lap))
            ax += w * (vel[j, 0] - vel[i, 0])
            ay += w * (vel[j, 1] - vel[i, 1])
            if dim == 3:
                az += w * (vel[j, 2] - vel[i, 2])
        s = 1.0 / rho[i]
        acc[i, 0] += s * ax
        acc[i, 1] += s * ay
        if dim == 3:
            acc[i, 2] += s * az

def kinematic_viscosity(sim):
    """The largest μ/ρ0 (m²/s) a particle of ``sim`` can feel: max over its materials a, b of
    μ_ab/ρ0_a (μ_aa = μ_a; for a single material, μ/ρ0)."""
    mats = sim.materials
    if len(mats) == 1:
        return mats[0].viscosity / mats[0].rest_density
    return max(pair_viscosity(a.viscosity, b.viscosity) / a.rest_density
               for a in mats for b in mats)


def explicit_limit(sim):
    """Explicit viscosity's stability limit 0.125 h² / (μ/ρ0)max (s; inf when inviscid)."""
    nu = kinematic_viscosity(sim)
    if len(sim.materials) == 1:       # the single-material expression, as it always was
        body = sim.materials[0]
        return 0.125 * sim.h ** 2 * body.rest_density / body.viscosity if nu > 0 else float("inf")
    return 0.125 * sim.h ** 2 / nu if nu > 0 else float("inf")


def viscosity_components(sim, choice):
    """[Viscosity] (explicit, with its time-step limit set) or [ImplicitViscosity, its warm
    start array] for ``sim``'s materials, for ``choice`` "auto", "explicit" or "implicit".
    The component's μ is the body's own material's (a body of several materials reads each
    particle's from its Phase)."""
    mu = max(m.viscosity for m in sim.materials) if len(sim.materials) > 1 else sim.material.viscosity
    control = sim._control
    if solver_for(sim, choice) == "implicit":
        control.viscous_dt = float("inf")
        return [ImplicitViscosity(mu),
                ViscousCorrection(np.zeros((sim._fluid.capacity, sim.dim), sim.dtype))]
    control.viscous_dt = explicit_limit(sim)
    return [Viscosity(mu)]


def attach_viscosity(sim, choice):
    """Put ``choice``'s viscosity components on ``sim``'s body, replacing any it had; returns
    the first (Viscosity or ImplicitViscosity)."""
    for kind in (Viscosity, ImplicitViscosity, ViscousCorrection):
        sim.detach(kind)
    sim._viscosity_choice = choice
    return [sim.attach(c) for c in viscosity_components(sim, choice)][0]


def solver_for(sim, choice):
    """"explicit" or "implicit" for ``choice`` ("auto": explicit when its limit 0.125 h² ρ0/μ
    is at least an estimate of the substep the scene takes anyway — the CFL step at rest for
    the domain's height, or max_dt; the force limit and the flow's speed are left out, so
    explicit may still shorten some substeps, which stays stable)."""
    if choice != "auto":
        return choice
    body = sim.material
    c = sim._control
    lo, hi = sim.domain
    height = float(hi[1] - lo[1])
    signal = sim._sound_speed_given or sim._auto_sound_speed(height)
    if sim.solver != "wcsph" or body.stiffness is not None:
        signal = math.sqrt(body.stiffness) if sim.solver == "wcsph" else signal / 10.0
    usual = min(c.max_dt, c.cfl * sim.h / signal)
    return "explicit" if explicit_limit(sim) >= usual else "implicit"
