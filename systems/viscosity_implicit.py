"""ImplicitViscosity: backward-Euler viscosity solved by conjugate gradients (Weiler, Koschier,
Brand & Bender 2018, "A Physically Consistent Implicit Viscosity Solver for SPH Fluids",
Computer Graphics Forum 37(2)).

Weiler et al.'s Laplacian of the velocity, with vᵢⱼ = vᵢ − vⱼ and xᵢⱼ = xᵢ − xⱼ,

    ∇²vᵢ = 2(d+2) Σⱼ (mⱼ/ρⱼ) (vᵢⱼ·xᵢⱼ) / (|xᵢⱼ|² + 0.01h²) ∇Wᵢⱼ,

is solved implicitly for the velocity v at the end of the substep:

    mᵢ vᵢ − dt mᵢ (μ/ρᵢ) ∇²vᵢ = mᵢ v*ᵢ,     v*ᵢ = vᵢ + dt (aᵢ + g)

(v* includes gravity and the forces so far, so viscosity also resists what they add this step.)

Multiplied by mᵢ the matrix is symmetric positive definite (the pair weight
−2(d+2) μ mᵢ mⱼ/(ρᵢρⱼ) ∇W/(r² + 0.01h²) is symmetric and ≥ 0), so Jacobi-preconditioned
conjugate gradients converge for any μ and dt, and backward Euler is stable even when stopped
early: honey (μ = 1e4 Pa·s) stays stable at game time steps, where explicit viscosity would need
dt ≤ 0.125 h² ρ/μ (≈ 1e-4 s). Walls are
no-slip: each wall particle acts as still fluid of density ρ0 (it only adds to the diagonal).

The solution v is handed to Integrate as the acceleration aᵢ = (v − vᵢ)/dt − g, so the pressure
solvers see it like any other force. CG's dot products are summed per fixed block of rows and
then in block order, so the iteration count and result do not depend on the thread count.
Each particle carries its last viscous velocity change (``ViscousCorrection``) as the next
solve's first guess (Weiler et al.'s warm start): measured on the honey scene, 43 iterations
at 660 particles and 63 at 2,640, where a start from v* needed 96–100 and stopped unconverged
at 2,800. Stopping early (``converged`` False) under-applies viscosity rather than
destabilising. Runs only on bodies with an ImplicitViscosity component (``Simulation`` attaches it instead of
``Viscosity`` when explicit viscosity would limit the time step; see ``viscosity_solver``).

A body of several materials (it has a ``Phase``) takes μ per pair: μ mᵢ mⱼ/(ρᵢρⱼ) becomes
μᵢⱼ mᵢ mⱼ/(ρᵢρⱼ) with μᵢⱼ the harmonic mean of the two materials' viscosities
(systems.core.materials.pair_viscosity), and a wall acts on particle i with μᵢ. μᵢⱼ is symmetric and
≥ 0, so the matrix stays symmetric positive definite and CG applies unchanged: honey is
solved implicitly next to water, whose rows are nearly the mass matrix alone.
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, Density,
                               Fluid, FluidNeighbours, Gravity, Kernel, Mass, ParticleArray,
                               Phase, Position, Velocity)
from systems.core.grid import neighbour
from systems.core.kernels import FASTMATH, separation, spiky_grad_factor
from systems.core.pairs import PairData
from systems.core.parallel import parallel_kernel
from systems.integrate import predict_velocity

BLOCK = 256   # rows per partial sum of a dot product (fixed: sums must not follow the threads)
NO_PHASES = np.zeros(0, np.int32)          # what a single-material body passes for the tables
NO_PAIRS = np.zeros((0, 0), np.float64)


class ViscousCorrection(ParticleArray):
    """(capacity, dim) m/s: the velocity change the last solve made, v − v*, carried by each
    particle as the next solve's first guess (Weiler et al.'s warm start)."""


@dataclass(eq=False)
class ImplicitViscosity:
    """Dynamic viscosity μ (Pa·s) solved implicitly; CG stops when the residual is below
    ``tolerance`` × |M v*| (or a velocity residual of ``floor`` m/s RMS, whichever is looser),
    or after ``max_iterations``. ``iterations`` and ``residual`` report the last solve."""
    dynamic: float
    tolerance: float = 1e-3
    max_iterations: int = 100
    floor: float = 1e-6
    iterations: int = 0
    residual: float = 0.0
    converged: bool = True
    # the first matrix product of a solve keeps each pair's weight w (one value per pair, the
    # body's float type) and the later ones read it back (systems/core/pairs.py)
    pair_data: bool = True
    scratch: dict = field(default_factory=dict)

    def pair_arrays(self, nbrs, bnbrs, n, dtype):
        """(stored, fluid pairs, wall pairs) for ``solve``, sized for the lists."""
        fluid = self.scratch.setdefault("pairs", PairData())
        walls = self.scratch.setdefault("wall_pairs", PairData())
        if self.pair_data:
            fluid.fit(nbrs.count, n, 1, dtype)
            walls.fit(bnbrs.count, n, 1, dtype)
        return self.pair_data, (fluid.start, fluid.values), (walls.start, walls.values)

    def fit(self, capacity, dim):
        """Scratch arrays for ``capacity`` rows (grown, never shrunk): x, r, z, p, A·p, the
        Jacobi diagonal and the per-block partial sums."""
        x = self.scratch.get("x")
        if x is None or x.shape[0] < capacity or x.shape[1] != dim:
            for key in ("b", "x", "r", "z", "p", "ap", "diag"):
                self.scratch[key] = np.zeros((capacity, dim))
            self.scratch["partial"] = np.zeros((capacity // BLOCK + 1, 2))
        return self.scratch


class ImplicitViscositySolve(esper.Processor):
    name = "viscosity_implicit"
    requires = (Fluid, ImplicitViscosity, Position, Velocity, Mass, Density, Acceleration,
                Kernel, FluidNeighbours, BoundaryParticles, BoundaryNeighbours, Gravity,
                ViscousCorrection)

    def process(self, dt):
        if dt <= 0.0:
            return
        for ent, (fluid, visc, pos, vel, mass, rho, acc, kernel, nbrs, boundary, bnbrs, gravity,
                warm) in esper.get_components(*self.requires):
            if fluid.count == 0:
                continue
            s = visc.fit(fluid.capacity, pos.data.shape[1])
            phase = esper.try_component(ent, Phase)
            if phase is None:     # one material: μ is the component's, no per-pair table
                mu, phases, pair_mu = visc.dynamic, NO_PHASES, NO_PAIRS
            else:                 # μ per pair from the table (the scalar is then 1)
                mu, phases, pair_mu = 1.0, phase.data, phase.pair_viscosity
            visc.iterations, visc.residual = solve(
                pos.data, vel.data, mass.data, rho.data, fluid.count, nbrs.index, nbrs.count,
                boundary.position, boundary.volume, bnbrs.index, bnbrs.count, kernel.h,
                kernel.spiky_grad, mu, dt, visc.tolerance,
                visc.floor, visc.max_iterations, s["b"], s["x"], s["r"], s["z"], s["p"], s["ap"],
                s["diag"], s["partial"], acc.data, gravity.vector, warm.data,
                phase is not None, phases, pair_mu, *visc.pair_arrays(nbrs, bnbrs, fluid.count,
                                                                      pos.data.dtype))
            visc.converged = visc.iterations < visc.max_iterations


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_weight(pos, i, other, j, h, c_grad):
    """w ≥ 0 and the separation: the pair's matrix block is w · xᵢⱼ xᵢⱼᵀ (times masses, μ and
    the factor 2(d+2) applied by the caller)."""
    dx, dy, dz, r2 = separation(pos, i, other, j)
    if r2 <= 0.0 or r2 >= h * h:
        return 0.0, dx, dy, dz
    f = spiky_grad_factor(np.sqrt(r2), h, c_grad)     # ∇W = f x, f < 0
    return -f / (r2 + 0.01 * h * h), dx, dy, dz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_weight_kept(pos, i, other, j, h, c_grad, first, stored, values, slot):
    """``pair_weight``; with ``stored`` the first product of the solve keeps w in values[slot]
    and the later ones read it back, computing only the separation (no square root)."""
    if stored and not first:
        dx, dy, dz, _ = separation(pos, i, other, j)
        return 1.0 * values[slot, 0], dx, dy, dz
    w, dx, dy, dz = pair_weight(pos, i, other, j, h, c_grad)
    if stored:
        values[slot, 0] = w
    return w, dx, dy, dz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def accumulate(w, proj, dx, dy, dz, ox, oy, oz, d0, d1, d2):
    """One pair's share of A·vec (w·proj·x) and of the Jacobi diagonal (w·x²)."""
    return (ox + w * proj * dx, oy + w * proj * dy, oz + w * proj * dz,
            d0 + w * dx * dx, d1 + w * dy * dy, d2 + w * dz * dz)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def wall_rows(pos, i, vec, bpos, bvol, bindex, bcount, h, c_grad, cw, ox, oy, oz, d0, d1, d2,
              first, stored, b_pairs):
    """The no-slip walls' share of row i (boundary particles at rest, weight cw·V_b)."""
    dim = pos.shape[1]
    base = b_pairs[0][i] if stored else 0
    for k in range(bcount[i]):
        j = neighbour(bindex, i, k)
        w, dx, dy, dz = pair_weight_kept(pos, i, bpos, j, h, c_grad, first, stored, b_pairs[1],
                                         base + k)
        w *= cw * bvol[j]
        proj = dx * vec[i, 0] + dy * vec[i, 1]
        if dim == 3:
            proj += dz * vec[i, 2]
        ox, oy, oz, d0, d1, d2 = accumulate(w, proj, dx, dy, dz, ox, oy, oz, d0, d1, d2)
    return ox, oy, oz, d0, d1, d2


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def write_row(i, m, vec, ox, oy, oz, d0, d1, d2, out, diag, want_diag, dot):
    """out[i] = m·vec[i] + the sums, the diagonal when asked; returns dot + vec[i]·out[i]."""
    dim = vec.shape[1]
    out[i, 0] = m * vec[i, 0] + ox
    out[i, 1] = m * vec[i, 1] + oy
    dot += vec[i, 0] * out[i, 0] + vec[i, 1] * out[i, 1]
    if want_diag:
        diag[i, 0] = m + d0
        diag[i, 1] = m + d1
    if dim == 3:
        out[i, 2] = m * vec[i, 2] + oz
        dot += vec[i, 2] * out[i, 2]
        if want_diag:
            diag[i, 2] = m + d2
    return dot


@parallel_kernel(fastmath=FASTMATH)
def apply_matrix(pos, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h, c_grad, coeff,
                 vec, out, diag, want_diag, partial, stored, pairs, b_pairs):
    """out = A·vec with A = M + dt L (coeff = dt · 2(d+2) μ); also the Jacobi diagonal when
    ``want_diag`` (the solve's first product, which keeps the pair weights when ``stored``);
    partial[b, 0] = Σ_{rows of block b} vec·out."""
    dim = pos.shape[1]
    blocks = (n + BLOCK - 1) // BLOCK
    for b in numba.prange(blocks):
        dot = 0.0
        for i in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            ox = 0.0
            oy = 0.0
            oz = 0.0
            d0 = 0.0
            d1 = 0.0
            d2 = 0.0
            ci = coeff * mass[i] / rho[i]
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                if j == i:
                    continue
                w, dx, dy, dz = pair_weight_kept(pos, i, pos, j, h, c_grad, want_diag, stored,
                                                 pairs[1], base + k)
                w *= ci * mass[j] / rho[j]
                proj = dx * (vec[i, 0] - vec[j, 0]) + dy * (vec[i, 1] - vec[j, 1])
                if dim == 3:
                    proj += dz * (vec[i, 2] - vec[j, 2])
                ox, oy, oz, d0, d1, d2 = accumulate(w, proj, dx, dy, dz, ox, oy, oz, d0, d1, d2)
            # no-slip walls: still fluid at rest density
            ox, oy, oz, d0, d1, d2 = wall_rows(pos, i, vec, bpos, bvol, bindex, bcount, h,
                                               c_grad, ci, ox, oy, oz, d0, d1, d2, want_diag,
                                               stored, b_pairs)
            dot = write_row(i, mass[i], vec, ox, oy, oz, d0, d1, d2, out, diag, want_diag, dot)
        partial[b, 0] = dot


@parallel_kernel(fastmath=FASTMATH)
def apply_matrix_phases(pos, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h, c_grad,
                        coeff, phase, pair_mu, vec, out, diag, want_diag, partial, stored, pairs,
                        b_pairs):
    """``apply_matrix`` with μ per pair: coeff = dt · 2(d+2), times pair_mu[phase[i],
    phase[j]] for a pair and pair_mu[phase[i], phase[i]] (= μᵢ) for a wall."""
    dim = pos.shape[1]
    blocks = (n + BLOCK - 1) // BLOCK
    for b in numba.prange(blocks):
        dot = 0.0
        for i in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            ox = 0.0
            oy = 0.0
            oz = 0.0
            d0 = 0.0
            d1 = 0.0
            d2 = 0.0
            a = phase[i]
            ci = coeff * mass[i] / rho[i]
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                if j == i:
                    continue
                w, dx, dy, dz = pair_weight_kept(pos, i, pos, j, h, c_grad, want_diag, stored,
                                                 pairs[1], base + k)
                w *= ci * pair_mu[a, phase[j]] * mass[j] / rho[j]
                proj = dx * (vec[i, 0] - vec[j, 0]) + dy * (vec[i, 1] - vec[j, 1])
                if dim == 3:
                    proj += dz * (vec[i, 2] - vec[j, 2])
                ox, oy, oz, d0, d1, d2 = accumulate(w, proj, dx, dy, dz, ox, oy, oz, d0, d1, d2)
            cw = ci * pair_mu[a, a]
            # no-slip walls: still fluid of i's material
            ox, oy, oz, d0, d1, d2 = wall_rows(pos, i, vec, bpos, bvol, bindex, bcount, h,
                                               c_grad, cw, ox, oy, oz, d0, d1, d2, want_diag,
                                               stored, b_pairs)
            dot = write_row(i, mass[i], vec, ox, oy, oz, d0, d1, d2, out, diag, want_diag, dot)
        partial[b, 0] = dot


@parallel_kernel(fastmath=FASTMATH)
def start(v_star, mass, n, ax, r, z, p, diag, partial):
    """r = M v* − A x (ax = A x), z = D⁻¹ r, p = z; partial sums of r·z and |M v*|²."""
    dim = v_star.shape[1]
    blocks = (n + BLOCK - 1) // BLOCK
    for b in numba.prange(blocks):
        rz = 0.0
        bb = 0.0
        for i in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            for d in range(dim):
                rhs = mass[i] * v_star[i, d]
                r[i, d] = rhs - ax[i, d]
                z[i, d] = r[i, d] / diag[i, d]
                p[i, d] = z[i, d]
                rz += r[i, d] * z[i, d]
                bb += rhs * rhs
        partial[b, 0] = rz
        partial[b, 1] = bb


@parallel_kernel(fastmath=FASTMATH)
def advance(n, alpha, x, r, z, p, ap, diag, partial):
    """x += α p, r −= α A p, z = D⁻¹ r; partial sums of r·z and r·r."""
    dim = x.shape[1]
    blocks = (n + BLOCK - 1) // BLOCK
    for b in numba.prange(blocks):
        rz = 0.0
        rr = 0.0
        for i in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            for d in range(dim):
                x[i, d] += alpha * p[i, d]
                r[i, d] -= alpha * ap[i, d]
                z[i, d] = r[i, d] / diag[i, d]
                rz += r[i, d] * z[i, d]
                rr += r[i, d] * r[i, d]
        partial[b, 0] = rz
        partial[b, 1] = rr


@parallel_kernel(fastmath=FASTMATH)
def new_direction(n, beta, z, p):
    dim = z.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            p[i, d] = z[i, d] + beta * p[i, d]


@parallel_kernel(fastmath=FASTMATH)
def hand_over(vel, n, x, gravity, inv_dt, acc):
    """aᵢ = (xᵢ − vᵢ)/dt − g: Integrate's v += dt (a + g) then lands on the solved velocity."""
    dim = vel.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            acc[i, d] = (x[i, d] - vel[i, d]) * inv_dt - gravity[d]


@numba.njit(cache=True)
def block_sum(partial, n, column):
    """Σ of the per-block partial sums, in block order (independent of the thread count)."""
    total = 0.0
    for b in range((n + BLOCK - 1) // BLOCK):
        total += partial[b, column]
    return total


@numba.njit(cache=True)
def solve(pos, vel, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h, c_grad, mu, dt,
          tolerance, floor, max_iterations, b, x, r, z, p, ap, diag, partial, acc, gravity,
          warm, multi, phase, pair_mu, stored, pairs, b_pairs):
    """Preconditioned CG on (M + dt L) v = M v*, started from v* plus the particle's last
    viscous velocity change (``warm``, updated here). Returns (iterations, relative residual).
    ``multi``: μ per pair from ``pair_mu`` by each particle's ``phase`` (then ``mu`` is 1),
    else ``mu`` for all."""
    dim = pos.shape[1]
    coeff = dt * 2.0 * (dim + 2) * mu
    predict_velocity(vel, acc, gravity, n, dt, b)       # v*: the right-hand side
    for i in range(n):
        for d in range(dim):
            x[i, d] = b[i, d] + warm[i, d]
    if multi:
        apply_matrix_phases(pos, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h,
                            c_grad, coeff, phase, pair_mu, x, ap, diag, True, partial, stored, pairs,
                            b_pairs)
    else:
        apply_matrix(pos, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h, c_grad,
                     coeff, x, ap, diag, True, partial, stored, pairs, b_pairs)
    start(b, mass, n, ap, r, z, p, diag, partial)
    rz = block_sum(partial, n, 0)
    bb = block_sum(partial, n, 1)
    mean_mass = 0.0
    for i in range(n):
        mean_mass += mass[i]
    mean_mass /= n
    target = max(tolerance * tolerance * bb, (floor * mean_mass) ** 2 * n * dim)
    rr = 0.0
    for i in range(n):
        for d in range(dim):
            rr += r[i, d] * r[i, d]
    iterations = 0
    while rr > target and iterations < max_iterations:
        if multi:
            apply_matrix_phases(pos, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h,
                                c_grad, coeff, phase, pair_mu, p, ap, diag, False, partial,
                                stored, pairs, b_pairs)
        else:
            apply_matrix(pos, mass, rho, n, index, count, bpos, bvol, bindex, bcount, h, c_grad,
                         coeff, p, ap, diag, False, partial, stored, pairs, b_pairs)
        pap = block_sum(partial, n, 0)
        if pap <= 0.0:
            break
        advance(n, rz / pap, x, r, z, p, ap, diag, partial)
        rz_new = block_sum(partial, n, 0)
        rr = block_sum(partial, n, 1)
        new_direction(n, rz_new / rz if rz > 0.0 else 0.0, z, p)
        rz = rz_new
        iterations += 1
    for i in range(n):
        for d in range(dim):
            warm[i, d] = x[i, d] - b[i, d]
    hand_over(vel, n, x, gravity, 1.0 / dt, acc)
    return iterations, np.sqrt(rr / bb) if bb > 0.0 else 0.0
