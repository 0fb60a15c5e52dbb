"""PBF: Position Based Fluids (Macklin & Müller 2013, ACM TOG 32(4)) — the ``pbf`` solver.

Per substep, on the positions Integrate is about to produce, x*ᵢ = xᵢ + dt (vᵢ + dt (aᵢ + g)):
iterate (Jacobi, ``iterations`` times) the density constraints Cᵢ = max(ρᵢ/ρ0 − 1, 0):

    λᵢ  = −Cᵢ / (Σₖ |∇ₖCᵢ|² + ε)                                  (eq. 11, ε the relaxation)
    Δxᵢ = (1/ρ0) [Σⱼ mⱼ (λᵢ + λⱼ + s_corr) ∇Wᵢⱼ + Σ_b ρ0 V_b λᵢ ∇Wᵢ_b]  (eq. 12, walls with λᵢ)
    s_corr = −k (W(r)/W(Δq))ⁿ / D0, k = 0.1, n = 4, Δq = 0.2 h      (tensile instability, eq. 13)

Macklin & Müller work in units where the constraint gradients are O(1); here ε and s_corr are
scaled by D0 = Σₖ |∇ₖC|² of a particle on the rest lattice (engine.lattice), so the settings
mean the same at any resolution: ε = relaxation·D0 (1 halves each Jacobi step, which the
symmetric λᵢ + λⱼ otherwise applies twice) and s_corr acts like a constraint error of
k (W/W(Δq))ⁿ.

then hand Integrate the acceleration that lands it on the corrected x* (so v = Δx/dt, as PBF
sets it) plus XSPH viscosity c Σⱼ (mⱼ/ρⱼ)(vⱼ − vᵢ) Wᵢⱼ / dt (eq. 17). Neighbour lists are
those of xᵢ: a particle moves well under h per substep at the CFL limits used.
``sim.pressures`` holds the pressure the corrections imply: with Δxᵢ ≈ −dt² Σⱼ mⱼ (pᵢ/ρᵢ² +
pⱼ/ρⱼ²) ∇Wᵢⱼ for the λ part, pᵢ = −λᵢ ρᵢ² / (ρ0 dt²) (λ summed over the iterations).
"""
import math
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from engine import checks
from engine.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, Density,
                               Domain, Fluid, FluidNeighbours, Gravity, Kernel, Mass, Material,
                               Position, Pressure, Velocity)
from engine.kernels import FASTMATH, density_w, separation, spiky_grad_factor
from engine.lattice import lattice_sites, lattice_kernel_sum


@dataclass(eq=False)
class PBF:
    """Settings and scratch of the PBF solver."""
    iterations: int = 4
    relaxation: float = 1.0         # ε of eq. 11 in units of the rest lattice's D0
    tensile_k: float = 0.1
    xsph: float = 0.01
    x_star: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    x_start: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    lam: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lam_sum: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rho_star: np.ndarray = field(default_factory=lambda: np.zeros(0))
    density_error_pct: float = 0.0
    stiffness_scale: float = 0.0    # D0, set on first use

    OPTIONS = ("iterations", "relaxation", "tensile_k", "xsph")

    @classmethod
    def from_options(cls, **options):
        unknown = set(options) - set(cls.OPTIONS)
        if unknown:
            raise ValueError(f"unknown pbf option(s) {sorted(unknown)}; known: {list(cls.OPTIONS)}")
        s = cls()
        if "iterations" in options:
            s.iterations = checks.integer("iterations", options["iterations"], minimum=1)
        for key in ("relaxation", "tensile_k", "xsph"):
            if key in options:
                setattr(s, key, checks.number(key, options[key], non_negative=True))
        return s

    def fit(self, capacity, dim):
        if self.lam.shape[0] < capacity or self.x_star.shape[1] != dim:
            self.x_star = np.zeros((capacity, dim))
            self.x_start = np.zeros((capacity, dim))
            self.lam = np.zeros(capacity)
            self.lam_sum = np.zeros(capacity)
            self.rho_star = np.zeros(capacity)


class PBFConstraints(esper.Processor):
    name = "pbf_constraints"
    settings = PBF
    requires = (Fluid, PBF, Position, Velocity, Mass, Density, Pressure, Acceleration, Gravity,
                Kernel, Material, Domain, FluidNeighbours, BoundaryParticles, BoundaryNeighbours)

    def process(self, dt):
        for _, (fluid, s, pos, vel, mass, rho, p, acc, gravity, kernel, material, domain, nbrs,
                boundary, bnbrs) in esper.get_components(*self.requires):
            if dt <= 0.0:
                continue
            s.fit(fluid.capacity, pos.data.shape[1])
            n = fluid.count
            predict_positions(pos.data, vel.data, acc.data, gravity.vector, n, dt, domain.lo,
                              domain.hi, s.x_star, s.x_start)
            h = kernel.h
            if s.stiffness_scale <= 0.0:
                s.stiffness_scale = rest_constraint_scale(kernel)
            eps = s.relaxation * s.stiffness_scale
            w_dq = density_w(kernel.density_code, (0.2 * h) ** 2, h, h * h)
            args = (mass.data, n, nbrs.index, nbrs.count, boundary.position, boundary.volume,
                    bnbrs.index, bnbrs.count, h, kernel.density_code, kernel.density_constant,
                    kernel.spiky_grad, material.rest_density)
            for k in range(s.iterations):
                constraint_lambdas(s.x_star, *args, eps, s.lam, s.lam_sum, s.rho_star, k == 0)
                apply_corrections(s.x_star, *args, s.lam, s.tensile_k / s.stiffness_scale, w_dq,
                                  domain.lo, domain.hi)
            s.density_error_pct = finish(pos.data, vel.data, mass.data, rho.data, s.x_star,
                                         s.x_start, s.lam_sum, s.rho_star, acc.data,
                                         nbrs.index, nbrs.count, h, kernel.density_code,
                                         kernel.density_constant, material.rest_density,
                                         s.xsph, n, dt, p.data)


def rest_constraint_scale(kernel):
    """D0 = Σⱼ |(mⱼ/ρ0) ∇Wᵢⱼ|² over the rest lattice around one particle (its own gradient
    term vanishes there by symmetry)."""
    _, r = lattice_sites(kernel.spacing, kernel.h, kernel.dim)
    inside = (r > 0) & (r < kernel.h)
    r = r[inside]
    volume = 1.0 / lattice_kernel_sum(kernel.spacing, kernel.h, kernel.dim,
                                      kernel.density_code)
    grad = kernel.spiky_grad * (kernel.h - r) ** 2
    return float(np.sum((volume * grad) ** 2))


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def predict_positions(pos, vel, acc, gravity, n, dt, lo, hi, x_star, x_start):
    dim = pos.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            x = pos[i, d] + dt * (vel[i, d] + dt * (acc[i, d] + gravity[d]))
            x = min(max(x, lo[d]), hi[d])
            x_star[i, d] = x
            x_start[i, d] = x


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def constraint_lambdas(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, code,
                       c_density, c_grad, rest_density, eps, lam, lam_sum, rho_star, first):
    h2 = h * h
    dim = x.shape[1]
    inv_rho0 = 1.0 / rest_density
    for i in numba.prange(n):
        rho = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        squares = 0.0
        for k in range(count[i]):
            j = index[i, k]
            dx, dy, dz, r2 = separation(x, i, x, j)
            rho += mass[j] * density_w(code, r2, h, h2)
            if j != i and r2 > 0.0:
                g = mass[j] * inv_rho0 * spiky_grad_factor(math.sqrt(r2), h, c_grad)
                gx += g * dx
                gy += g * dy
                gz += g * dz
                squares += g * g * r2
        wall = 0.0
        for k in range(b_count[i]):
            b = b_index[i, k]
            dx, dy, dz, r2 = separation(x, i, b_pos, b)
            wall += b_volume[b] * density_w(code, r2, h, h2)
            if r2 > 0.0:
                g = b_volume[b] * spiky_grad_factor(math.sqrt(r2), h, c_grad)
                gx += g * dx
                gy += g * dy
                gz += g * dz
        rho = c_density * (rho + rest_density * wall)
        rho_star[i] = rho
        c = max(rho * inv_rho0 - 1.0, 0.0)
        grad2 = gx * gx + gy * gy + (gz * gz if dim == 3 else 0.0) + squares
        lam[i] = -c / (grad2 + eps)
        lam_sum[i] = lam[i] if first else lam_sum[i] + lam[i]


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def apply_corrections(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, code,
                      c_density, c_grad, rest_density, lam, tensile_k, w_dq, lo, hi):
    """x*ᵢ += Δxᵢ. Jacobi: all Δx from the same x*, so Δx is gathered into a row-private
    temporary before any row moves (two loops)."""
    h2 = h * h
    dim = x.shape[1]
    inv_rho0 = 1.0 / rest_density
    delta = np.zeros((n, dim))
    for i in numba.prange(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = index[i, k]
            if j == i:
                continue
            dx, dy, dz, r2 = separation(x, i, x, j)
            if r2 <= 0.0:
                continue
            ratio = density_w(code, r2, h, h2) / w_dq
            s_corr = -tensile_k * ratio * ratio * ratio * ratio
            g = mass[j] * inv_rho0 * (lam[i] + lam[j] + s_corr) * spiky_grad_factor(math.sqrt(r2), h, c_grad)
            ax += g * dx
            ay += g * dy
            az += g * dz
        for k in range(b_count[i]):
            b = b_index[i, k]
            dx, dy, dz, r2 = separation(x, i, b_pos, b)
            if r2 <= 0.0:
                continue
            g = b_volume[b] * lam[i] * spiky_grad_factor(math.sqrt(r2), h, c_grad)
            ax += g * dx
            ay += g * dy
            az += g * dz
        delta[i, 0] = ax
        delta[i, 1] = ay
        if dim == 3:
            delta[i, 2] = az
    for i in numba.prange(n):
        for d in range(dim):
            x[i, d] = min(max(x[i, d] + delta[i, d], lo[d]), hi[d])


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _finish(pos, vel, mass, rho, x_star, x_start, lam_sum, rho_star, acc, index, count, h, code,
            c_density, rest_density, xsph, n, dt, pressure, error):
    h2 = h * h
    dim = pos.shape[1]
    for i in numba.prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for k in range(count[i]):
            j = index[i, k]
            if j == i:
                continue
            _, _, _, r2 = separation(pos, i, pos, j)
            w = mass[j] / rho[j] * c_density * density_w(code, r2, h, h2)
            sx += w * (vel[j, 0] - vel[i, 0])
            sy += w * (vel[j, 1] - vel[i, 1])
            if dim == 3:
                sz += w * (vel[j, 2] - vel[i, 2])
        acc[i, 0] += (x_star[i, 0] - x_start[i, 0]) / (dt * dt) + xsph * sx / dt
        acc[i, 1] += (x_star[i, 1] - x_start[i, 1]) / (dt * dt) + xsph * sy / dt
        if dim == 3:
            acc[i, 2] += (x_star[i, 2] - x_start[i, 2]) / (dt * dt) + xsph * sz / dt
        r = rho_star[i]
        pressure[i] = -lam_sum[i] * r * r / (rest_density * dt * dt)
        error[i] = max(r / rest_density - 1.0, 0.0)


@numba.njit(cache=True)
def _mean(values, n):
    total = 0.0
    for i in range(n):
        total += values[i]
    return total / n if n > 0 else 0.0


def finish(pos, vel, mass, rho, x_star, x_start, lam_sum, rho_star, acc, index, count, h, code,
           c_density, rest_density, xsph, n, dt, pressure):
    """Acceleration to the corrected x* plus XSPH; returns the mean density error (%) of the
    last iteration's densities."""
    error = np.empty(n)
    _finish(pos, vel, mass, rho, x_star, x_start, lam_sum, rho_star, acc, index, count, h, code,
            c_density, rest_density, xsph, n, dt, pressure, error)
    return 100.0 * _mean(error, n)
