"""PressureForce: the WCSPH solver's state equation and symmetric pressure acceleration.

    pᵢ = max(k (ρᵢ − ρ0), 0),  k = c²          (or Tait, γ = 7: B((ρ/ρ0)^γ − 1), B = ρ0 c²/γ)
    aᵢ = −Σⱼ mⱼ (pᵢ/ρᵢ² + pⱼ/ρⱼ² + Πᵢⱼ) ∇W(xᵢⱼ)  −  Σ_b ρ0 V_b pᵢ/ρᵢ² ∇W(xᵢ_b)

The fluid sum is the symmetric form (Monaghan 1992), so each pair's forces are equal and
opposite: momentum is conserved. Πᵢⱼ is Monaghan's artificial viscosity (α, off at α = 0).
The wall term is Akinci et al. 2012's (eq. 10): the gradient of the walls' share of ρᵢ times
pᵢ/ρᵢ², the force that conserves energy. (Mirroring pᵢ into the symmetric formula instead
doubles it; measured here, that pumps energy into a resting pool until it boils.) Negative
pressure is clamped to 0, so a free surface does not pull
particles into clumps (tensile instability). Kernel gradient: spiky (systems.core.kernels).

A body of several materials (it has a ``Phase``; systems/density.py) uses each particle's own
rest density ρ0ᵢ in the state equation (pᵢ = c²(ρᵢ − ρ0ᵢ), one sound speed for all) and in
its wall term, and Solenthaler & Pajarola's (2008) pressure force, in which the particle
volumes 1/δᵢ = mᵢ/ρᵢ take the place of the masses:

    mᵢ aᵢ = −Σⱼ (pᵢ/δᵢ² + pⱼ/δⱼ²) ∇W(xᵢⱼ) − Σⱼ mᵢ mⱼ Πᵢⱼ ∇W(xᵢⱼ) − mᵢ ρ0ᵢ pᵢ/ρᵢ² Σ_b V_b ∇W(xᵢ_b)

Still equal and opposite pair by pair (momentum is conserved), and equal to the form above when
all masses are equal. Where the mass form weighs a honey neighbour's pressure by its larger
mass, pushing water away from honey under a uniform pressure, this one sees only the pressure:
a uniform pressure pushes nowhere, so a still interface stays still.
"""
import math

import esper
import numba
import numpy as np

from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, Density,
                               Fluid, FluidNeighbours, Kernel, Mass, Material, Phase, Position,
                               Pressure, Velocity, WCSPH)
from systems.core.grid import neighbour
from systems.core.kernels import COINCIDENT, FASTMATH, coincident_direction, separation, spiky_grad_factor
from systems.core.parallel import parallel_kernel


class PressureForce(esper.Processor):
    name = "pressure_force"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    requires = (Fluid, WCSPH, Position, Velocity, Mass, Density, Pressure, Acceleration, Kernel,
                Material, FluidNeighbours, BoundaryParticles, BoundaryNeighbours)

    def process(self, dt):
        for ent, (fluid, eos, pos, vel, mass, rho, p, acc, kernel, material, nbrs, boundary,
                bnbrs) in esper.get_components(*self.requires):
            if eos.scratch.shape[0] < fluid.capacity:
                eos.scratch = np.zeros(fluid.capacity)
            phase = esper.try_component(ent, Phase)
            if phase is None:
                wcsph_pressure_force(pos.data, vel.data, mass.data, rho.data, fluid.count,
                                     fluid.awake, nbrs.index, nbrs.count, boundary.position, boundary.volume,
                                     bnbrs.index, bnbrs.count, kernel.h, kernel.spiky_grad,
                                     material.rest_density, eos.sound_speed, eos.gamma,
                                     eos.artificial_viscosity, p.data, eos.scratch, acc.data)
            else:
                wcsph_pressure_force_phases(
                    pos.data, vel.data, mass.data, rho.data, fluid.count, fluid.awake, nbrs.index,
                    nbrs.count, boundary.position, boundary.volume, bnbrs.index, bnbrs.count, kernel.h,
                    kernel.spiky_grad, phase.data, phase.rest_density, eos.sound_speed,
                    eos.gamma, eos.artificial_viscosity, p.data, eos.scratch, acc.data)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def state_equation(rho, rest_density, sound_speed, gamma):
    """Clamped pressure; gamma == 1 is the linear p = c² (ρ − ρ0)."""
    if gamma == 1.0:
        p = sound_speed * sound_speed * (rho - rest_density)
    else:
        p = rest_density * sound_speed * sound_speed / gamma * ((rho / rest_density) ** gamma - 1.0)
    return max(p, 0.0)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_constants(h, alpha, sound_speed):
    """(0.01 h_s², the coincidence radius, −2 α c h_s) for Monaghan's
    Πᵢⱼ = −α c h_s (vᵢⱼ·xᵢⱼ) / ((r² + 0.01 h_s²) ρ̄ᵢⱼ), applied when approaching (ρ̄ the mean;
    his h_s is half the support)."""
    h_smooth = 0.5 * h
    eps2 = 0.01 * h_smooth * h_smooth
    r_min = COINCIDENT * h
    return eps2, r_min, -2.0 * alpha * sound_speed * h_smooth


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_separation(pos, i, j, r_min):
    """xᵢ − xⱼ and r² of a fluid pair i ≠ j; coincident particles are pushed apart, oppositely
    for the two of a pair (``coincident_direction``), as if r_min apart."""
    dx, dy, dz, r2 = separation(pos, i, pos, j)
    if r2 < r_min * r_min:
        ux, uy, uz = coincident_direction(i, j, pos.shape[1])
        dx = ux * r_min
        dy = uy * r_min
        dz = uz * r_min
        r2 = r_min * r_min
    return dx, dy, dz, r2


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def approach(vel, i, j, dx, dy, dz, alpha):
    """vᵢⱼ·xᵢⱼ where artificial viscosity is on (α > 0), else 0."""
    vr = 0.0
    if alpha > 0.0:
        vr = (vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
        if vel.shape[1] == 3:
            vr += (vel[i, 2] - vel[j, 2]) * dz
    return vr


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def wall_gradient(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad, r_min):
    """Σ_b V_b ∇W(xᵢ_b), r clamped at r_min: the walls' share of ∇ρᵢ per unit of rest density."""
    bx = 0.0
    by = 0.0
    bz = 0.0
    for k in range(b_count[i]):
        b = neighbour(b_index, i, k)
        dx, dy, dz, r2 = separation(pos, i, b_pos, b)
        r = max(math.sqrt(r2), r_min)
        g = b_volume[b] * spiky_grad_factor(r, h, c_grad)
        bx += g * dx
        by += g * dy
        bz += g * dz
    return bx, by, bz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_acceleration(acc, i, ax, ay, az, wall, bx, by, bz):
    """aᵢ += (ax, ay, az) + wall · (bx, by, bz)."""
    acc[i, 0] += ax + wall * bx
    acc[i, 1] += ay + wall * by
    if acc.shape[1] == 3:
        acc[i, 2] += az + wall * bz


@parallel_kernel(fastmath=FASTMATH)
def wcsph_pressure_force(pos, vel, mass, rho, n, awake, index, count, b_pos, b_volume, b_index,
                         b_count, h, c_grad, rest_density, sound_speed, gamma, alpha,
                         pressure, term, acc):
    """Pressures and pᵢ/ρᵢ² of all n rows (a sleeping row's, from its kept density, are its
    own again), the accelerations of the ``awake`` first (systems/sleep.py)."""
    for i in numba.prange(n):
        p = state_equation(rho[i], rest_density, sound_speed, gamma)
        pressure[i] = p
        term[i] = p / (rho[i] * rho[i])
    eps2, r_min, av = pair_constants(h, alpha, sound_speed)
    for i in numba.prange(awake):
        p_over_rho2 = term[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            if j == i:
                continue
            dx, dy, dz, r2 = pair_separation(pos, i, j, r_min)
            g = spiky_grad_factor(math.sqrt(r2), h, c_grad)
            s = p_over_rho2 + term[j]
            vr = approach(vel, i, j, dx, dy, dz, alpha)
            if vr < 0.0:
                s += av * vr / ((r2 + eps2) * (rho[i] + rho[j]))
            f = -mass[j] * s * g
            ax += f * dx
            ay += f * dy
            az += f * dz
        bx, by, bz = wall_gradient(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad, r_min)
        add_acceleration(acc, i, ax, ay, az, -rest_density * p_over_rho2, bx, by, bz)


@parallel_kernel(fastmath=FASTMATH)
def wcsph_pressure_force_phases(pos, vel, mass, rho, n, awake, index, count, b_pos, b_volume,
                                b_index, b_count, h, c_grad, phase, rest_density, sound_speed, gamma,
                                alpha, pressure, term, acc):
    """The several-materials form (module docstring): ρ0ᵢ = rest_density[phase[i]];
    ``term`` holds pᵢ/δᵢ² = pᵢ mᵢ²/ρᵢ²."""
    for i in numba.prange(n):
        p = state_equation(rho[i], rest_density[phase[i]], sound_speed, gamma)
        pressure[i] = p
        volume = mass[i] / rho[i]
        term[i] = p * volume * volume
    eps2, r_min, av = pair_constants(h, alpha, sound_speed)
    for i in numba.prange(awake):
        t_i = term[i]
        inv_m = 1.0 / mass[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            if j == i:
                continue
            dx, dy, dz, r2 = pair_separation(pos, i, j, r_min)
            g = spiky_grad_factor(math.sqrt(r2), h, c_grad)
            s = (t_i + term[j]) * inv_m
            vr = approach(vel, i, j, dx, dy, dz, alpha)
            if vr < 0.0:
                s += mass[j] * av * vr / ((r2 + eps2) * (rho[i] + rho[j]))
            f = -s * g
            ax += f * dx
            ay += f * dy
            az += f * dz
        bx, by, bz = wall_gradient(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad, r_min)
        wall = -rest_density[phase[i]] * pressure[i] / (rho[i] * rho[i])
        add_acceleration(acc, i, ax, ay, az, wall, bx, by, bz)
