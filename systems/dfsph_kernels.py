"""DFSPH's pair passes, which systems/dfsph.py's solve iterates (the formulas: its
docstring).

The factor pass visits every pair once per substep. With ``stored`` it keeps each fluid pair's
∇Wᵢⱼ and each wall pair's ∇Wᵢ_b in packed pair data (systems/core/pairs.py), and every
iteration of both solves, divergence-free and constant-density, reads them back instead of
computing distances, square roots and kernels again: the positions do not move between the
factors and the end of the pressure solve, only velocities do. They are the very values the
iterations would compute, so the result is the same to the bit: the passes compute in the
body's float type (every scalar the solve hands them is of that type, and its literals are
``as_type_of`` it), so a float32 body's pair data holds what its passes compute.

The one- and several-material kernels share their loops' pieces (inline, so each compiles to
the operations written out, in the same order). The one-material factor pass is written for
vector lanes as PBF's λ pass is (systems/pbf_kernels.py's docstring): loops written out with
selects, flat stores, a row with a coincident pair redone by the scalar ``factor_row``. The
iteration passes only gather and sum, and vectorise as they are.
"""
import math
from typing import NamedTuple

import numba

from systems.core.grid import neighbour
from systems.core.kernels import (COINCIDENT, FASTMATH, add_weighted, as_type_of, lane_factor,
                                  lane_gradient, lane_r2, squared_norm)
from systems.core.pairs import gradient_again, gradient_kept
from systems.core.parallel import parallel_kernel


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad, density, scale,
                       ax, ay, az, stored, b_pairs, first, dim):
    """(ax, ay, az) + Σ_b density·V_b·scale ∇Wᵢ_b, the product taken in that order (the walls
    count as fluid of ``density``; 1.0 and 1.0 sum V_b ∇W alone). ``first``: the factor pass,
    which computes each ∇Wᵢ_b (and keeps it when ``stored``); later passes read it back."""
    base = b_pairs[0][i] if stored else 0
    for k in range(b_count[i]):
        b = neighbour(b_index, i, k)
        if first:
            gx, gy, gz = gradient_kept(pos, i, b_pos, b, h, c_grad, stored, b_pairs[1], base + k,
                                       dim)
        else:
            gx, gy, gz = gradient_again(pos, i, b_pos, b, h, c_grad, stored, b_pairs[1],
                                        base + k, dim)
        ax, ay, az = add_weighted(density * b_volume[b] * scale, gx, gy, gz, ax, ay, az)
    return ax, ay, az


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_divergence(vel, i, j, gx, gy, gz, dim):
    """(vᵢ − vⱼ)·∇Wᵢⱼ."""
    dv = (vel[i, 0] - vel[j, 0]) * gx + (vel[i, 1] - vel[j, 1]) * gy
    if dim == 3:
        dv += (vel[i, 2] - vel[j, 2]) * gz
    return dv


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_divergence(pos, vel, i, b_pos, b_volume, b_index, b_count, h, c_grad, density,
                        div, b_vel, moving, stored, b_pairs, dim):
    """div + Σ_b density·V_b (vᵢ − v_b)·∇Wᵢ_b (1.0 sums V_b (vᵢ − v_b)·∇W alone); v_b = 0
    unless ``moving`` (then ``b_vel`` holds it: floating bodies)."""
    base = b_pairs[0][i] if stored else 0
    for k in range(b_count[i]):
        b = neighbour(b_index, i, k)
        gx, gy, gz = gradient_again(pos, i, b_pos, b, h, c_grad, stored, b_pairs[1], base + k,
                                    dim)
        vx = vel[i, 0]
        vy = vel[i, 1]
        if moving:     # the boundary's velocities are float64: in the body's type here
            vx -= as_type_of(b_vel[b, 0], h)
            vy -= as_type_of(b_vel[b, 1], h)
        dv = vx * gx + vy * gy
        if dim == 3:
            vz = vel[i, 2]
            if moving:
                vz -= as_type_of(b_vel[b, 2], h)
            dv += vz * gz
        div += density * b_volume[b] * dv
    return div


# DENSITY_HOLDING_SURFACE's share of ρ0 above which a particle below ρ0 is held at its density:
# a still pool's top rows read 0.88 ρ0 at h = 2 spacings; spray, further below, is left alone
# (held too, the 5k dam break blew up when its wave hit the wall)
HOLD_SHARE = 0.85
DIVERGENCE, DENSITY, DENSITY_HOLDING_SURFACE = 0, 1, 2     # store_source's modes


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def store_source(i, rho_i, div, rest, rate, dt, density_mode, factor, kappa, error):
    """The error (density: ρ* − ρ0; divergence: Dρ/Dt · dt), clamped to [0, rate·dt], in units
    of ``rest``, and the κ that removes it. DENSITY_HOLDING_SURFACE: a particle between
    HOLD_SHARE ρ0 and ρ0 (at a free surface, where the kernel reaches past the water) is held
    at its density, max(dt Dρ/Dt, 0), instead of being let settle to ρ0."""
    zero = as_type_of(0.0, dt)     # in the body's float type, as the scalars
    if density_mode == DENSITY_HOLDING_SURFACE and as_type_of(HOLD_SHARE, dt) * rest < rho_i < rest:
        e = min(max(dt * div, zero), rate * dt)                   # ρ* − ρᵢ
    elif density_mode != DIVERGENCE:
        e = min(max(rho_i + dt * div - rest, zero), rate * dt)   # ρ* − ρ0
    else:
        e = min(max(div, zero), rate) * dt                        # Dρ/Dt · dt
    kappa[i] = e / (dt * dt) * factor[i]
    error[i] = e / rest


class DfsphPasses(NamedTuple):
    """DFSPH's pair passes compiled for one dimension."""
    factors: object
    source: object
    correct: object
    factors_phases: object
    source_phases: object
    correct_phases: object


def _pair_passes(DIM, STORED):
    """The pair passes with the dimension and the use of pair data compile-time constants
    (``DIM``, ``STORED``, frozen into each kernel; numba's cache keys on them), as PBF's
    (systems/pbf_kernels.py): 2D compiles no z term and no 3D branch, and a solve compiles
    only the passes of the pair data it has. The kernels keep their ``stored`` argument (the
    solve's signature), which must be the ``STORED`` their set was picked by."""
    @numba.njit(fastmath=FASTMATH, cache=True)
    def factor_row(pos, mass, i, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                   pairs, b_pairs, rest_density):
        """Row i's sums of the factor pass, (Σ mⱼ∇Wᵢⱼ + Σ ρ0 V_b ∇Wᵢ_b, Σ mⱼ²|∇Wᵢⱼ|²), the scalar
        way (the helpers' branches, coincident pairs included): what ``factor_lanes`` does for
        a row with a coincident pair, whose direction hash has no vector form."""
        dim = DIM
        stored = STORED
        zero = as_type_of(0.0, h)      # in the body's float type (a literal is float64)
        sx = zero
        sy = zero
        sz = zero
        squares = zero
        base = pairs[0][i] if stored else 0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            gx, gy, gz = gradient_kept(pos, i, pos, j, h, c_grad, stored, pairs[1], base + k, dim)
            sx += mass[j] * gx
            sy += mass[j] * gy
            sz += mass[j] * gz
            squares += mass[j] * mass[j] * (gx * gx + gy * gy + gz * gz)
        sx, sy, sz = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                        rest_density, as_type_of(1.0, h), sx, sy, sz, stored,
                                        b_pairs, True, dim)
        return sx, sy, sz, squares

    # numpy's error model: a select computes both sides, and the self pair's 1/r (r = 0) is an
    # inf the select drops; Python's would raise in the serial twin (as PBF's λ pass)
    @parallel_kernel(fastmath=FASTMATH, error_model="numpy")
    def factor_lanes(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                     start, values, flat, b_start, b_values, b_flat, rest_density, rho, factor):
        """The factor pass (``compute_factors`` below) over flat arrays, its pair loops written
        out with selects, free of branches and of tuple-returning helpers, so that they
        vectorise (PBF's λ pass does the same: systems/pbf_kernels.py's docstring)."""
        h2 = h * h
        dim = DIM
        stored = STORED
        zero = as_type_of(0.0, h)
        coincident2 = (COINCIDENT * h) ** 2
        for i in numba.prange(n):
            sx = zero
            sy = zero
            sz = zero
            squares = zero
            odd = 0                # coincident pairs: the row is redone the scalar way
            base = start[i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                # spiky_gradient_in's operations through scalar helpers (its tuple would make
                # numba drop its no-alias promise, and LLVM vectorise nothing)
                r2 = lane_r2(pos, i, pos, j, dim, h)
                s = lane_factor(math.sqrt(r2), h, c_grad)
                coincident = r2 < coincident2
                odd += coincident & (j != numba.uint32(i))
                # (a NaN r2 gives NaN, as in the helpers)
                ux = lane_gradient(pos, i, pos, j, 0, s, r2, h2, coincident)
                uy = lane_gradient(pos, i, pos, j, 1, s, r2, h2, coincident)
                uz = (lane_gradient(pos, i, pos, j, 2, s, r2, h2, coincident)
                      if dim == 3 else zero)
                if stored:
                    slot = numba.uint64(base + k) * numba.uint64(dim)
                    flat[slot] = ux
                    flat[slot + numba.uint64(1)] = uy
                    if dim == 3:
                        flat[slot + numba.uint64(2)] = uz
                sx += mass[j] * ux
                sy += mass[j] * uy
                sz += mass[j] * uz
                squares += mass[j] * mass[j] * (ux * ux + uy * uy + uz * uz)
            b_base = b_start[i] if stored else 0
            for k in range(b_count[i]):
                b = neighbour(b_index, i, k)
                r2 = lane_r2(pos, i, b_pos, b, dim, h)
                s = lane_factor(math.sqrt(r2), h, c_grad)
                coincident = r2 < coincident2
                odd += coincident
                ux = lane_gradient(pos, i, b_pos, b, 0, s, r2, h2, coincident)
                uy = lane_gradient(pos, i, b_pos, b, 1, s, r2, h2, coincident)
                uz = (lane_gradient(pos, i, b_pos, b, 2, s, r2, h2, coincident)
                      if dim == 3 else zero)
                if stored:
                    slot = numba.uint64(b_base + k) * numba.uint64(dim)
                    b_flat[slot] = ux
                    b_flat[slot + numba.uint64(1)] = uy
                    if dim == 3:
                        b_flat[slot + numba.uint64(2)] = uz
                w = rest_density * b_volume[b] * as_type_of(1.0, h)
                sx = sx + w * ux
                sy = sy + w * uy
                sz = sz + w * uz
            if odd > 0:
                sx, sy, sz, squares = factor_row(pos, mass, i, index, count, b_pos, b_volume,
                                                 b_index, b_count, h, c_grad, (start, values),
                                                 (b_start, b_values), rest_density)
            denominator = squared_norm(sx, sy, sz, dim) + squares
            factor[i] = rho[i] / denominator if denominator > as_type_of(1e-9, h) else zero

    def compute_factors(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                        stored, pairs, b_pairs, rest_density, rho, factor):
        """αᵢ = ρᵢ / (|Σⱼ mⱼ∇Wᵢⱼ + Σ_b ρ0 V_b ∇Wᵢ_b|² + Σⱼ mⱼ²|∇Wᵢⱼ|²) of every row (0 where that
        vanishes), keeping the gradients in the pair data when ``stored``."""
        factor_lanes(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                     pairs[0], pairs[1], pairs[1].reshape(-1), b_pairs[0], b_pairs[1],
                     b_pairs[1].reshape(-1), rest_density, rho, factor)

    compute_factors.kernel = factor_lanes
    compute_factors.row = factor_row


    @parallel_kernel(fastmath=FASTMATH)
    def _source(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad, stored,
                pairs, b_pairs, rest_density, rho, factor, vel, dt, density_mode, max_rate, kappa,
                coef, error, b_vel, moving):
        """Per particle: the error to remove (density: max(ρ* − ρ0, 0); divergence:
        max(Dρ/Dt, 0)·dt) in units of ρ0, and the κ that removes it. One iteration removes at most
        ``max_rate``·dt, ρ0 c/(h · max iterations), so that all iterations of a step together
        correct no faster than sound at StepControl.correction_speed (the warm start is not
        capped): a tiny step cannot "fix" a large compression at once (measured: 6000 m/s).
        Also coefᵢ = κᵢ/ρᵢ, the per-particle factor of the correction pass's pair weights: worked
        out once per particle here instead of once per pair there."""
        dim = DIM
        stored = STORED      # the caller's flag, which picked this kernel set
        for i in numba.prange(n):
            div = as_type_of(0.0, h)
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                gx, gy, gz = gradient_again(pos, i, pos, j, h, c_grad, stored, pairs[1], base + k,
                                            dim)
                div += mass[j] * pair_divergence(vel, i, j, gx, gy, gz, dim)
            div = add_wall_divergence(pos, vel, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                      rest_density, div, b_vel, moving, stored, b_pairs, dim)
            store_source(i, rho[i], div, rest_density, max_rate, dt, density_mode, factor, kappa,
                         error)
            coef[i] = kappa[i] / rho[i]


    @parallel_kernel(fastmath=FASTMATH)
    def _correct(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad, stored,
                 pairs, b_pairs, rest_density, rho, kappa, coef, vel, dt):
        """vᵢ −= dt [Σⱼ mⱼ (κᵢ/ρᵢ + κⱼ/ρⱼ) ∇Wᵢⱼ + Σ_b ρ0 V_b κᵢ/ρᵢ ∇Wᵢ_b], κ/ρ read from ``coef``.
        Gather form: reads κ, writes only row i (velocities of neighbours are not read)."""
        dim = DIM
        stored = STORED      # the caller's flag, which picked this kernel set
        zero = as_type_of(0.0, h)
        for i in numba.prange(n):
            ki = coef[i]
            ax = zero
            ay = zero
            az = zero
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                gx, gy, gz = gradient_again(pos, i, pos, j, h, c_grad, stored, pairs[1], base + k,
                                            dim)
                ax, ay, az = add_weighted(mass[j] * (ki + coef[j]), gx, gy, gz, ax, ay, az)
            ax, ay, az = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                            rest_density, ki, ax, ay, az, stored, b_pairs, False, dim)
            vel[i, 0] -= dt * ax
            vel[i, 1] -= dt * ay
            if dim == 3:
                vel[i, 2] -= dt * az


    @parallel_kernel(fastmath=FASTMATH)
    def compute_factors_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h,
                               c_grad, stored, pairs, b_pairs, phase, rest_density, rho, factor):
        """αᵢ of a body of several materials (systems/dfsph.py's docstring)."""
        dim = DIM
        stored = STORED      # the caller's flag, which picked this kernel set
        zero = as_type_of(0.0, h)
        one = as_type_of(1.0, h)
        for i in numba.prange(n):
            m = mass[i]
            sx = zero
            sy = zero
            sz = zero
            squares = zero
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                gx, gy, gz = gradient_kept(pos, i, pos, j, h, c_grad, stored, pairs[1], base + k,
                                           dim)
                sx += gx
                sy += gy
                sz += gz
                squares += (gx * gx + gy * gy + gz * gz) / mass[j]
            bx, by, bz = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                            one, one, zero, zero, zero, stored, b_pairs, True, dim)
            r0 = as_type_of(rest_density[phase[i]], h)
            sx = m * sx + r0 * bx
            sy = m * sy + r0 * by
            sz = m * sz + r0 * bz
            denominator = squared_norm(sx, sy, sz, dim) + m * m * m * squares
            factor[i] = rho[i] / denominator if denominator > as_type_of(1e-9, h) else zero


    @parallel_kernel(fastmath=FASTMATH)
    def _source_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                       stored, pairs, b_pairs, phase, rest_density, rho, factor, vel, dt,
                       density_mode, max_rate, kappa, coef, error, b_vel, moving):
        """``_source`` of a body of several materials: ρ0ᵢ per particle, Dρᵢ/Dt with mᵢ, and
        ``max_rate`` per unit of rest density; coefᵢ = tᵢ = κᵢ mᵢ²/ρᵢ."""
        dim = DIM
        stored = STORED      # the caller's flag, which picked this kernel set
        zero = as_type_of(0.0, h)
        for i in numba.prange(n):
            div = zero
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                gx, gy, gz = gradient_again(pos, i, pos, j, h, c_grad, stored, pairs[1], base + k,
                                            dim)
                div += pair_divergence(vel, i, j, gx, gy, gz, dim)
            wall = add_wall_divergence(pos, vel, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                       as_type_of(1.0, h), zero, b_vel, moving, stored, b_pairs,
                                       dim)
            r0 = as_type_of(rest_density[phase[i]], h)
            store_source(i, rho[i], mass[i] * div + r0 * wall, r0, max_rate * r0, dt, density_mode,
                         factor, kappa, error)
            coef[i] = kappa[i] * mass[i] * mass[i] / rho[i]


    @parallel_kernel(fastmath=FASTMATH)
    def _correct_phases(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad,
                        stored, pairs, b_pairs, phase, rest_density, rho, kappa, coef, vel, dt):
        """vᵢ −= dt [(1/mᵢ) Σⱼ (tᵢ + tⱼ) ∇Wᵢⱼ + ρ0ᵢ κᵢ/ρᵢ Σ_b V_b ∇Wᵢ_b], tᵢ = κᵢ mᵢ²/ρᵢ (Solenthaler &
        Pajarola's pressure force), tᵢ read from ``coef``. Gather form, as ``_correct``."""
        dim = DIM
        stored = STORED      # the caller's flag, which picked this kernel set
        zero = as_type_of(0.0, h)
        one = as_type_of(1.0, h)
        for i in numba.prange(n):
            m = mass[i]
            t_i = coef[i]
            ax = zero
            ay = zero
            az = zero
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                gx, gy, gz = gradient_again(pos, i, pos, j, h, c_grad, stored, pairs[1], base + k,
                                            dim)
                w = t_i + coef[j]
                ax, ay, az = add_weighted(w, gx, gy, gz, ax, ay, az)
            bx, by, bz = add_wall_gradients(pos, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                            one, one, zero, zero, zero, stored, b_pairs, False, dim)
            wall = as_type_of(rest_density[phase[i]], h) * kappa[i] / rho[i]
            inv_m = one / m
            vel[i, 0] -= dt * (inv_m * ax + wall * bx)
            vel[i, 1] -= dt * (inv_m * ay + wall * by)
            if dim == 3:
                vel[i, 2] -= dt * (inv_m * az + wall * bz)

    return DfsphPasses(compute_factors, _source, _correct, compute_factors_phases,
                       _source_phases, _correct_phases)


# (dimension, pair data) -> the passes; each compiles on its first call only
PAIR_PASSES = {(dim, stored): _pair_passes(dim, stored) for dim in (2, 3) for stored in (False, True)}
