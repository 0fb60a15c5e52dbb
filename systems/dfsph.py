"""DFSPH: Divergence-Free SPH (Bender & Koschier 2015, "Divergence-free smoothed particle
hydrodynamics", SCA; 2017, IEEE TVCG 23(3)) — the ``dfsph`` solver.

Two Jacobi-style solves per substep, each iterated until its mean error is under tolerance:

* ``dfsph_divergence`` (after Density): makes the velocity field divergence-free,
  Dρᵢ/Dt = Σⱼ mⱼ (vᵢ − vⱼ)·∇Wᵢⱼ (+ walls) → 0, by velocity changes
  Δvᵢ = −dt Σⱼ mⱼ (κᵢ/ρᵢ + κⱼ/ρⱼ) ∇Wᵢⱼ with κᵢ = (Dρᵢ/Dt / dt) αᵢ;
* ``dfsph_pressure`` (after the non-pressure forces): makes the density predicted for the end
  of the step, ρ*ᵢ = ρᵢ + dt Σⱼ mⱼ (v*ᵢ − v*ⱼ)·∇Wᵢⱼ, equal to ρ0, with κᵢ = (ρ*ᵢ − ρ0)/dt² αᵢ,
  and hands Integrate the pressure acceleration it found.

αᵢ = ρᵢ / (|Σⱼ mⱼ∇Wᵢⱼ + Σ_b ρ0 V_b ∇Wᵢ_b|² + Σⱼ |mⱼ∇Wᵢⱼ|²) (B&K 2017, eq. 8). Walls act with
the particle's own κ (Akinci et al. 2012, as in WCSPH). Only compression is corrected
(ρ* ≥ ρ0, Dρ/Dt ≥ 0): a free surface is not pulled together. The errors that end the
iterations are summed in a fixed order, so the result does not depend on the thread count.
``sim.pressures`` holds pᵢ = κᵢ ρᵢ summed over the iterations: the pressure whose symmetric
SPH force is the correction applied. Time step: CFL on velocity alone (no sound speed).

A body of several materials (it has a ``Phase``; systems/density.py) solves the same
constraints with each particle's own ρ0ᵢ, ρᵢ = mᵢ δᵢ + walls and Solenthaler & Pajarola's
(2008) pressure force (systems/pressure_force.py), so pᵢ/δᵢ² = κᵢ mᵢ²/ρᵢ =: tᵢ:

    Dρᵢ/Dt = mᵢ Σⱼ (vᵢ − vⱼ)·∇Wᵢⱼ + ρ0ᵢ Σ_b V_b vᵢ·∇Wᵢ_b,   error (ρ*ᵢ − ρ0ᵢ)/ρ0ᵢ
    Δvᵢ = −dt [(1/mᵢ) Σⱼ (tᵢ + tⱼ) ∇Wᵢⱼ + ρ0ᵢ κᵢ/ρᵢ Σ_b V_b ∇Wᵢ_b]
    αᵢ = ρᵢ / (|mᵢ Σⱼ ∇Wᵢⱼ + ρ0ᵢ Σ_b V_b ∇Wᵢ_b|² + Σⱼ (mᵢ³/mⱼ) |∇Wᵢⱼ|²)

— the factor follows from B&K's derivation with these forces (particle i's own κ moves i by
−dt κᵢ/ρᵢ ∇ᵢρᵢ and each neighbour j by dt κᵢ mᵢ²/(ρᵢ mⱼ) ∇Wᵢⱼ), and all three reduce to the
single-material ones above when the masses are equal. Pair corrections stay equal and
opposite (momentum is conserved); a uniform κ pushes nowhere at an interface.
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, Density,
                               Fluid, FluidNeighbours, Gravity, Kernel, Mass, Material,
                               ParticleArray, Phase, Position, Pressure, StepControl, Velocity)
from systems.core.kernels import (FASTMATH, add_weighted, fixed_order_mean, spiky_gradient,
                            squared_norm)
from systems.integrate import predict_velocity


class DFSPHDensityKappa(ParticleArray):
    """(capacity,) κ of the last constant-density solve, for the next one's warm start."""


@dataclass(eq=False)
class DFSPH:
    """Settings and per-step results of the DFSPH solver. Tolerances are mean errors in
    percent: density (ρ*/ρ0 − 1) and divergence (dt·Dρ/Dt / ρ0)."""
    tolerance: float = 0.1
    max_iterations: int = 100
    divergence_tolerance: float = 0.1
    divergence_iterations: int = 50
    min_iterations: int = 2
    factor: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kappa: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kappa_sum: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v_star: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iterations: int = 0                 # of the last pressure solve
    divergence_iterations_used: int = 0
    density_error_pct: float = 0.0      # mean predicted density error after the last solve

    OPTIONS = ("tolerance", "max_iterations", "divergence_tolerance", "divergence_iterations")
    # CFL on √(2 g H) + |v|max, not |v|max alone: measured here, a 1 m pool at 2 cm spacing
    # taking 1/120 s steps at rest went unstable within a second
    signal_speed_limited = True

    @staticmethod
    def particle_arrays(dim):
        """Per-particle components a DFSPH body carries (empty; the body sizes them)."""
        return [DFSPHDensityKappa(np.zeros(0))]

    @classmethod
    def from_options(cls, **options):
        checks.known_options("dfsph", options, cls.OPTIONS)
        s = cls()
        for key in ("tolerance", "divergence_tolerance"):
            if key in options:
                setattr(s, key, checks.number(key, options[key], positive=True))
        for key in ("max_iterations", "divergence_iterations"):
            if key in options:
                setattr(s, key, checks.integer(key, options[key], minimum=1))
        return s

    def fit(self, capacity, dim):
        """Scratch arrays of at least ``capacity`` rows (grown, never shrunk)."""
        if self.factor.shape[0] < capacity or self.v_star.shape[1] != dim:
            self.factor = np.zeros(capacity)
            self.kappa = np.zeros(capacity)
            self.kappa_sum = np.zeros(capacity)
            self.error = np.zeros(capacity)
            self.v_star = np.zeros((capacity, dim))


_SOLVER_COMPONENTS = (Fluid, DFSPH, Position, Velocity, Mass, Density, Pressure, Kernel, Material,
                      FluidNeighbours, BoundaryParticles, BoundaryNeighbours, StepControl)


class DFSPHDivergence(esper.Processor):
    """The divergence-free solve; also computes the factors αᵢ both solves use."""
    name = "dfsph_divergence"
    settings = DFSPH
    requires = _SOLVER_COMPONENTS

    def process(self, dt):
        for ent, (fluid, s, pos, vel, mass, rho, _p, kernel, material, nbrs, boundary, bnbrs,
                  control) in esper.get_components(*self.requires):
            s.fit(fluid.capacity, pos.data.shape[1])
            phases = _phases(ent)
            args = (pos.data, mass.data, fluid.count, nbrs.index, nbrs.count, boundary.position,
                    boundary.volume, bnbrs.index, bnbrs.count, kernel.h, kernel.spiky_grad,
                    material.rest_density)
            if phases is None:
                compute_factors(*args, rho.data, s.factor)
            else:
                compute_factors_phases(*args[:-1], *phases, rho.data, s.factor)
            max_rate = (material.rest_density * control.correction_speed / kernel.h
                        / s.divergence_iterations)
            if dt <= 0.0:
                continue
            s.divergence_iterations_used = solve(
                *args, rho.data, s.factor, vel.data, dt, 0, s.divergence_tolerance, 1,
                s.divergence_iterations, s.kappa, s.kappa_sum, s.error, None, max_rate, phases,
                boundary.velocity if boundary.moving else None)


class DFSPHPressure(esper.Processor):
    """The constant-density solve on v* = v + dt (a + g); adds its acceleration to a."""
    name = "dfsph_pressure"
    requires = _SOLVER_COMPONENTS + (Acceleration, Gravity, DFSPHDensityKappa)

    def process(self, dt):
        for ent, (fluid, s, pos, vel, mass, rho, p, kernel, material, nbrs, boundary, bnbrs,
                  control, acc, gravity, warm) in esper.get_components(*self.requires):
            s.fit(fluid.capacity, pos.data.shape[1])
            n = fluid.count
            if dt <= 0.0:
                continue
            predict_velocity(vel.data, acc.data, gravity.vector, n, dt, s.v_star)
            s.iterations = solve(pos.data, mass.data, n, nbrs.index, nbrs.count, boundary.position,
                                 boundary.volume, bnbrs.index, bnbrs.count, kernel.h,
                                 kernel.spiky_grad, material.rest_density, rho.data, s.factor,
                                 s.v_star, dt, 1, s.tolerance, s.min_iterations,
                                 s.max_iterations, s.kappa, s.kappa_sum, s.error, warm.data,
                                 material.rest_density * control.correction_speed / kernel.h
                                 / s.max_iterations, _phases(ent),
                                 boundary.velocity if boundary.moving else None)
            s.density_error_pct = finish(vel.data, acc.data, gravity.vector, rho.data,
                                         s.kappa_sum, s.error, n, dt, s.v_star, p.data)


def _phases(ent):
    """(phase index per particle, rest density per material) of a body of several
    materials, None for a body of one."""
    phase = esper.try_component(ent, Phase)
    return None if phase is None else (phase.data, phase.rest_density)


# The one- and several-material kernels below share their loops' pieces (inline, so each
# compiles to the operations written out, in the same order).
@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad, density, scale,
                       ax, ay, az):
    """(ax, ay, az) + Σ_b density·V_b·scale ∇Wᵢ_b, the product taken in that order (the walls
    count as fluid of ``density``; 1.0 and 1.0 sum V_b ∇W alone)."""
    for k in range(b_count[i]):
        b = b_index[i, k]
        gx, gy, gz = spiky_gradient(pos, i, b_pos, b, h, c_grad)
        ax, ay, az = add_weighted(density * b_volume[b] * scale, gx, gy, gz, ax, ay, az)
    return ax, ay, az


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_divergence(pos, vel, i, j, h, c_grad):
    """(vᵢ − vⱼ)·∇Wᵢⱼ."""
    gx, gy, gz = spiky_gradient(pos, i, pos, j, h, c_grad)
    dv = (vel[i, 0] - vel[j, 0]) * gx + (vel[i, 1] - vel[j, 1]) * gy
    if pos.shape[1] == 3:
        dv += (vel[i, 2] - vel[j, 2]) * gz
    return dv


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_divergence(pos, vel, i, b_pos, b_volume, b_index, b_count, h, c_grad, density,
                        div, b_vel, moving):
    """div + Σ_b density·V_b (vᵢ − v_b)·∇Wᵢ_b (1.0 sums V_b (vᵢ − v_b)·∇W alone); v_b = 0
    unless ``moving`` (then ``b_vel`` holds it: floating bodies)."""
    for k in range(b_count[i]):
        b = b_index[i, k]
        gx, gy, gz = spiky_gradient(pos, i, b_pos, b, h, c_grad)
        vx = vel[i, 0]
        vy = vel[i, 1]
        if moving:
            vx -= b_vel[b, 0]
            vy -= b_vel[b, 1]
        dv = vx * gx + vy * gy
        if pos.shape[1] == 3:
            vz = vel[i, 2]
            if moving:
                vz -= b_vel[b, 2]
            dv += vz * gz
        div += density * b_volume[b] * dv
    return div


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def store_source(i, rho_i, div, rest, rate, dt, density_mode, factor, kappa, error):
    """The error (density: ρ* − ρ0; divergence: Dρ/Dt · dt), clamped to [0, rate·dt], in units
    of ``rest``, and the κ that removes it."""
    if density_mode == 1:
        e = min(max(rho_i + dt * div - rest, 0.0), rate * dt)   # ρ* − ρ0
    else:
        e = min(max(div, 0.0), rate) * dt                        # Dρ/Dt · dt
    kappa[i] = e / (dt * dt) * factor[i]
    error[i] = e / rest


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def compute_factors(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                    rest_density, rho, factor):
    dim = pos.shape[1]
    for i in numba.prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        squares = 0.0
        for k in range(count[i]):
            j = index[i, k]
            gx, gy, gz = spiky_gradient(pos, i, pos, j, h, c_grad)
            sx += mass[j] * gx
            sy += mass[j] * gy
            sz += mass[j] * gz
            squares += mass[j] * mass[j] * (gx * gx + gy * gy + gz * gz)
        sx, sy, sz = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                        rest_density, 1.0, sx, sy, sz)
        denominator = squared_norm(sx, sy, sz, dim) + squares
        factor[i] = rho[i] / denominator if denominator > 1e-9 else 0.0


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _source(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
            rest_density, rho, factor, vel, dt, density_mode, max_rate, kappa, error, b_vel,
            moving):
    """Per particle: the error to remove (density: max(ρ* − ρ0, 0); divergence:
    max(Dρ/Dt, 0)·dt) in units of ρ0, and the κ that removes it. One iteration removes at most
    ``max_rate``·dt, ρ0 c/(h · max iterations), so that all iterations of a step together
    correct no faster than sound at StepControl.correction_speed (the warm start is not
    capped): a tiny step cannot "fix" a large compression at once (measured: 6000 m/s)."""
    for i in numba.prange(n):
        div = 0.0
        for k in range(count[i]):
            j = index[i, k]
            div += mass[j] * pair_divergence(pos, vel, i, j, h, c_grad)
        div = add_wall_divergence(pos, vel, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                  rest_density, div, b_vel, moving)
        store_source(i, rho[i], div, rest_density, max_rate, dt, density_mode, factor, kappa,
                     error)


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _correct(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
             rest_density, rho, kappa, vel, dt):
    """vᵢ −= dt [Σⱼ mⱼ (κᵢ/ρᵢ + κⱼ/ρⱼ) ∇Wᵢⱼ + Σ_b ρ0 V_b κᵢ/ρᵢ ∇Wᵢ_b]. Gather form: reads κ,
    writes only row i (velocities of neighbours are not read)."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        ki = kappa[i] / rho[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = index[i, k]
            gx, gy, gz = spiky_gradient(pos, i, pos, j, h, c_grad)
            ax, ay, az = add_weighted(mass[j] * (ki + kappa[j] / rho[j]), gx, gy, gz, ax, ay, az)
        ax, ay, az = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                        rest_density, ki, ax, ay, az)
        vel[i, 0] -= dt * ax
        vel[i, 1] -= dt * ay
        if dim == 3:
            vel[i, 2] -= dt * az


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def compute_factors_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h,
                           c_grad, phase, rest_density, rho, factor):
    """αᵢ of a body of several materials (module docstring)."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        m = mass[i]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        squares = 0.0
        for k in range(count[i]):
            j = index[i, k]
            gx, gy, gz = spiky_gradient(pos, i, pos, j, h, c_grad)
            sx += gx
            sy += gy
            sz += gz
            squares += (gx * gx + gy * gy + gz * gz) / mass[j]
        bx, by, bz = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                        1.0, 1.0, 0.0, 0.0, 0.0)
        r0 = rest_density[phase[i]]
        sx = m * sx + r0 * bx
        sy = m * sy + r0 * by
        sz = m * sz + r0 * bz
        denominator = squared_norm(sx, sy, sz, dim) + m * m * m * squares
        factor[i] = rho[i] / denominator if denominator > 1e-9 else 0.0


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _source_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                   phase, rest_density, rho, factor, vel, dt, density_mode, max_rate, kappa,
                   error, b_vel, moving):
    """``_source`` of a body of several materials: ρ0ᵢ per particle, Dρᵢ/Dt with mᵢ, and
    ``max_rate`` per unit of rest density."""
    for i in numba.prange(n):
        div = 0.0
        for k in range(count[i]):
            div += pair_divergence(pos, vel, i, index[i, k], h, c_grad)
        wall = add_wall_divergence(pos, vel, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                   1.0, 0.0, b_vel, moving)
        r0 = rest_density[phase[i]]
        store_source(i, rho[i], mass[i] * div + r0 * wall, r0, max_rate * r0, dt, density_mode,
                     factor, kappa, error)


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _correct_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                    phase, rest_density, rho, kappa, vel, dt):
    """vᵢ −= dt [(1/mᵢ) Σⱼ (tᵢ + tⱼ) ∇Wᵢⱼ + ρ0ᵢ κᵢ/ρᵢ Σ_b V_b ∇Wᵢ_b], tᵢ = κᵢ mᵢ²/ρᵢ (Solenthaler &
    Pajarola's pressure force). Gather form, as ``_correct``."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        m = mass[i]
        t_i = kappa[i] * m * m / rho[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = index[i, k]
            gx, gy, gz = spiky_gradient(pos, i, pos, j, h, c_grad)
            w = t_i + kappa[j] * mass[j] * mass[j] / rho[j]
            ax, ay, az = add_weighted(w, gx, gy, gz, ax, ay, az)
        bx, by, bz = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                        1.0, 1.0, 0.0, 0.0, 0.0)
        wall = rest_density[phase[i]] * kappa[i] / rho[i]
        inv_m = 1.0 / m
        vel[i, 0] -= dt * (inv_m * ax + wall * bx)
        vel[i, 1] -= dt * (inv_m * ay + wall * by)
        if dim == 3:
            vel[i, 2] -= dt * (inv_m * az + wall * bz)


@numba.njit(parallel=True, cache=True)
def _accumulate(kappa_sum, kappa, n):
    for i in numba.prange(n):
        kappa_sum[i] += kappa[i]


def solve(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad, rest_density,
          rho, factor, vel, dt, density_mode, tolerance_pct, min_iterations,
          max_iterations, kappa, kappa_sum, error, warm, max_rate, phases=None,
          boundary_velocity=None):
    """Jacobi iterations on ``vel`` until the mean error ≤ tolerance (percent); returns the
    number of iterations. ``kappa_sum`` collects κ over the iterations.

    Warm start (B&K 2017, sec. 4.3), for the constant-density solve: first apply half the κ of
    the previous step (``warm``, carried by each particle; None: cold start). Warm-starting
    the divergence solve too was measured to diverge here, so it passes None. Jacobi moves
    pressure information about one particle per
    iteration, so a pool tens of particles deep would otherwise rebuild its hydrostatic
    pressure from zero every step — measured here, that left a 1 m pool at 2 cm spacing
    sloshing at 2 m/s.

    ``phases`` (phase per particle, rest density per material) switches to the kernels of a
    body of several materials; ``max_rate`` is then read per unit of ``rest_density`` and
    applied to each particle's own ρ0. ``boundary_velocity`` (M, dim): the boundary particles'
    velocities where they move (None: at rest)."""
    moving = boundary_velocity is not None
    b_vel = boundary_velocity if moving else b_pos[:0]
    source, correct = _source, _correct
    args = (pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad, rest_density,
            rho)
    if phases is not None:
        source, correct = _source_phases, _correct_phases
        args = args[:-2] + tuple(phases) + (rho,)
        max_rate = max_rate / rest_density
    tolerance = 0.01 * tolerance_pct
    if warm is None:
        kappa_sum[:n] = 0.0
    else:
        _warm_start(kappa, kappa_sum, warm, n)
        correct(*args, kappa, vel, dt)
    iterations = 0
    while iterations < max_iterations:
        source(*args, factor, vel, dt, density_mode, max_rate, kappa, error, b_vel, moving)
        if iterations >= min_iterations and fixed_order_mean(error, n) <= tolerance:
            break
        correct(*args, kappa, vel, dt)
        _accumulate(kappa_sum, kappa, n)
        iterations += 1
    if warm is not None:
        warm[:n] = kappa_sum[:n]
    return iterations


@numba.njit(parallel=True, cache=True)
def _warm_start(kappa, kappa_sum, warm, n):
    for i in numba.prange(n):
        kappa[i] = 0.5 * warm[i]
        kappa_sum[i] = kappa[i]


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _finish(vel, acc, gravity, rho, kappa_sum, n, dt, v_star, pressure):
    dim = vel.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            # Integrate will do v += dt (a + g): make that land on v*
            acc[i, d] = (v_star[i, d] - vel[i, d]) / dt - gravity[d]
        pressure[i] = kappa_sum[i] * rho[i]


def finish(vel, acc, gravity, rho, kappa_sum, error, n, dt, v_star, pressure):
    """Hand the solved velocity to Integrate as an acceleration; return the final mean
    density error in percent."""
    _finish(vel, acc, gravity, rho, kappa_sum, n, dt, v_star, pressure)
    return 100.0 * fixed_order_mean(error, n)
