"""PBF's two pair passes per Jacobi iteration (the formulas: systems/pbf.py's docstring).

The λ pass visits every pair to sum the density and the constraint gradients; the correction
pass then visits them again at the same positions. With ``stored`` the λ pass keeps each
pair's ∇Wᵢⱼ and s_corr, and each wall pair's ∇Wᵢ_b, in packed pair data (systems/core/pairs.py)
and the correction pass reads them back instead of computing distances, square roots and
kernels again. Stored in float64 they are the very values the correction pass would compute,
so the result is the same to the bit; stored in float32 they are rounded once.

The one- and several-material kernels share their loops' pieces (inline, so each compiles to
the operations written out, in the same order).

The one-material λ pass is written for vector lanes: LLVM computes several pairs' roots and
kernels side by side and still adds them in list order (the option set in
systems/core/kernels.py), so the bits stay the scalar loop's. Three things stop it, found in
numba's parfor output (``NUMBA_DEBUG_ARRAY_OPT=1``): an inlined helper that returns a tuple, a
bool joined across branches or a ``.reshape`` in the kernel each make numba drop its no-alias
promise for the whole loop, and a 2-D store with a runtime row stride defeats LLVM's bounds.
So its loops are written out with selects, store into flat views, and a row with a coincident
pair (whose direction hash has no vector form) is redone by the scalar ``lambda_row``.
"""
import math
from typing import NamedTuple

import numba

from systems.core.grid import neighbour
from systems.core.kernels import (COINCIDENT, FASTMATH, add_weighted, as_type_of,
                                  density_w_and_gradient, lane_factor, lane_gradient, lane_r2,
                                  spiky_gradient_in, squared_norm)
from systems.core.pairs import keep, kept_as_stored
from systems.core.parallel import parallel_kernel


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def tensile_of(w, w_dq, tensile_k):
    """s_corr = −k (W(rᵢⱼ)/W(Δq))⁴ (without the 1/D0, folded into ``tensile_k``)."""
    ratio = w / w_dq
    return -tensile_k * ratio * ratio * ratio * ratio


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_terms(x, i, walls, h, h2, code, c_grad, gx, gy, gz, stored, b_pairs, dim):
    """The walls' Σ_b V_b W (un-normalised) and (gx, gy, gz) + Σ_b V_b ∇Wᵢ_b; keeps each
    ∇Wᵢ_b in ``b_pairs`` when ``stored``."""
    b_pos, b_volume, b_index, b_count = walls
    wall = as_type_of(0.0, h)      # in the body's float type
    for k in range(b_count[i]):
        b = neighbour(b_index, i, k)
        w, ux, uy, uz = density_w_and_gradient(x, i, b_pos, b, code, h, h2, c_grad, dim)
        wall += b_volume[b] * w
        if stored:
            keep(b_pairs[1], b_pairs[0][i] + k, dim, ux, uy, uz)
        gx, gy, gz = add_weighted(b_volume[b], ux, uy, uz, gx, gy, gz)
    return wall, gx, gy, gz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_corrections(x, i, walls, h, c_grad, lam_i, ax, ay, az, stored, b_pairs, dim):
    """(ax, ay, az) + Σ_b V_b λᵢ ∇Wᵢ_b."""
    b_pos, b_volume, b_index, b_count = walls
    for k in range(b_count[i]):
        b = neighbour(b_index, i, k)
        if stored:
            ux, uy, uz = kept_as_stored(b_pairs[1], b_pairs[0][i] + k, dim)
        else:
            ux, uy, uz = spiky_gradient_in(x, i, b_pos, b, h, c_grad, dim)
        ax, ay, az = add_weighted(b_volume[b] * lam_i, ux, uy, uz, ax, ay, az)
    return ax, ay, az


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def store_lambda(i, c, grad2, eps, lam, lam_sum, first):
    """λᵢ = −Cᵢ / (Σ|∇C|² + ε), and its running sum over the iterations."""
    lam[i] = -c / (grad2 + eps)
    lam_sum[i] = lam[i] if first else lam_sum[i] + lam[i]


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_terms(x, i, j, slot, code, h, h2, c_grad, w_dq, tensile_k, stored, pairs, dim):
    """W, ∇Wᵢⱼ and s_corr of a pair in the λ pass, kept in ``pairs`` when ``stored``."""
    w, ux, uy, uz = density_w_and_gradient(x, i, x, j, code, h, h2, c_grad, dim)
    if stored:
        keep(pairs[1], slot, dim, ux, uy, uz)
        pairs[1][numba.uint64(slot), dim] = tensile_of(w, w_dq, tensile_k)
    return w, ux, uy, uz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def pair_again(x, i, j, slot, code, h, h2, c_grad, w_dq, tensile_k, stored, pairs, dim):
    """s_corr and ∇Wᵢⱼ of a pair in the correction pass: read back, or computed again."""
    if stored:
        ux, uy, uz = kept_as_stored(pairs[1], slot, dim)
        return pairs[1][numba.uint64(slot), dim], ux, uy, uz
    w, ux, uy, uz = density_w_and_gradient(x, i, x, j, code, h, h2, c_grad, dim)
    return tensile_of(w, w_dq, tensile_k), ux, uy, uz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def move(x, i, ax, ay, az, limit2, lo, hi, out, omega, dim):
    """outᵢ = xᵢ + Δx, Δx = (ax, ay, az) capped at length √limit2, clamped into [lo, hi]; with
    omega ≠ 1 (Chebyshev, systems/pbf.py) outᵢ + ω (that − outᵢ), outᵢ the previous iterate."""
    d2 = ax * ax + ay * ay
    if dim == 3:
        d2 += az * az
    scale = math.sqrt(limit2 / d2) if d2 > limit2 else as_type_of(1.0, limit2)
    for d in range(dim):
        a = ax if d == 0 else (ay if d == 1 else az)
        t = x[i, d] + scale * a
        if omega != 1.0:
            t = out[i, d] + omega * (t - out[i, d])
        out[i, d] = min(max(t, lo[d]), hi[d])


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def lane_w(r, r2, code, h, h2):
    """``density_w`` of a pair at distance r (r² = r2), zero beyond h, without a branch."""
    t = h - r if code == 0 else h2 - r2
    return as_type_of(0.0, h) if r2 >= h2 else t * t * t    # a NaN r2 gives NaN, as there


class PairPasses(NamedTuple):
    """PBF's pair passes compiled for one dimension, with or without pair data."""
    lambdas: object
    corrections: object
    lambdas_phases: object
    corrections_phases: object


def _pair_passes(DIM, STORED):
    """The pair passes with the dimension and the use of pair data compile-time constants
    (``DIM``, ``STORED``, frozen into each kernel; numba's cache keys on them): 2D compiles no
    z term and no 3D branch, and a body compiles only the passes of its own ``pair_data``
    setting. With the dimension read from the arrays' shape, the λ pass read 91 ns a
    particle, with it constant 82 (stirred 20k pool, float32, same bits)."""
    @numba.njit(fastmath=FASTMATH, cache=True)
    def lambda_row(x, mass, i, index, count, walls, h, h2, code, c_grad, inv_rho0, w_dq, tensile_k,
                   pairs, b_pairs):
        """Row i's sums of the λ pass, the scalar way (the helpers' branches, coincident pairs
        included): what ``constraint_lambdas`` does for a row with a coincident pair, a rare
        case whose direction hash has no vector form."""
        dim = DIM
        stored = STORED
        rho = as_type_of(0.0, h)
        gx = as_type_of(0.0, h)
        gy = as_type_of(0.0, h)
        gz = as_type_of(0.0, h)
        squares = as_type_of(0.0, h)
        base = pairs[0][i] if stored else 0
        for k in range(count[i]):
            j = neighbour(index, i, k)
            w_ij, ux, uy, uz = pair_terms(x, i, j, base + k, code, h, h2, c_grad, w_dq, tensile_k,
                                          stored, pairs, dim)
            rho += mass[j] * w_ij
            w = mass[j] * inv_rho0
            gx += w * ux
            gy += w * uy
            gz += w * uz
            squares += w * w * (ux * ux + uy * uy + uz * uz)
        wall, gx, gy, gz = add_wall_terms(x, i, walls, h, h2, code, c_grad, gx, gy, gz, stored,
                                          b_pairs, dim)
        return rho, gx, gy, gz, squares, wall

    # numpy's error model: a select computes both sides, and the self pair's 1/r (r = 0) is an
    # inf the select drops; Python's would raise in the serial twin (prange bodies use numpy's)
    @parallel_kernel(fastmath=FASTMATH, error_model="numpy")
    def constraint_lambdas(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, code,
                           c_density, c_grad, rest_density, w_dq, tensile_k, start, values, flat,
                           b_start, b_values, b_flat, eps, lam, lam_sum, rho_star, first):
        """The λ pass (``lambdas`` below) over flat arrays, its pair loops free of branches and
        of tuple-returning helpers, so that they vectorise (module docstring)."""
        h2 = h * h
        dim = DIM
        stored = STORED
        one = as_type_of(1.0, h)   # in the type the scalars come in (the body's)
        zero = as_type_of(0.0, h)
        inv_rho0 = one / rest_density
        coincident2 = (COINCIDENT * h) ** 2
        for i in numba.prange(n):
            # density and constraint gradients in one pass over the lists: using the Density
            # system's summation as a separate pass was measured 10–15 % slower per substep
            rho = zero
            gx = zero
            gy = zero
            gz = zero
            squares = zero
            odd = 0                # coincident pairs: the row is redone the scalar way
            base = start[i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                # scalar helpers only: an inlined helper that returns a tuple makes numba drop
                # its no-alias promise for the whole kernel, and LLVM then vectorises nothing
                r2 = lane_r2(x, i, x, j, dim, h)
                r = math.sqrt(r2)
                w_ij = lane_w(r, r2, code, h, h2)
                s = lane_factor(r, h, c_grad)
                coincident = r2 < coincident2
                odd += coincident & (j != numba.uint32(i))
                # (a NaN r2 gives NaN, as in the helpers)
                ux = lane_gradient(x, i, x, j, 0, s, r2, h2, coincident)
                uy = lane_gradient(x, i, x, j, 1, s, r2, h2, coincident)
                uz = (lane_gradient(x, i, x, j, 2, s, r2, h2, coincident)
                      if dim == 3 else zero)
                if stored:
                    slot = numba.uint64(base + k) * numba.uint64(dim + 1)
                    flat[slot] = ux
                    flat[slot + numba.uint64(1)] = uy
                    if dim == 3:
                        flat[slot + numba.uint64(2)] = uz
                    flat[slot + numba.uint64(dim)] = tensile_of(w_ij, w_dq, tensile_k)
                rho += mass[j] * w_ij
                w = mass[j] * inv_rho0
                gx += w * ux
                gy += w * uy
                gz += w * uz
                squares += w * w * (ux * ux + uy * uy + uz * uz)
            wall = zero
            b_base = b_start[i] if stored else 0
            for k in range(b_count[i]):
                b = neighbour(b_index, i, k)
                r2 = lane_r2(x, i, b_pos, b, dim, h)
                r = math.sqrt(r2)
                w_ib = lane_w(r, r2, code, h, h2)
                s = lane_factor(r, h, c_grad)
                coincident = r2 < coincident2
                odd += coincident
                # (a NaN r2 gives NaN, as in the helpers)
                ux = lane_gradient(x, i, b_pos, b, 0, s, r2, h2, coincident)
                uy = lane_gradient(x, i, b_pos, b, 1, s, r2, h2, coincident)
                uz = (lane_gradient(x, i, b_pos, b, 2, s, r2, h2, coincident)
                      if dim == 3 else zero)
                if stored:
                    slot = numba.uint64(b_base + k) * numba.uint64(dim)
                    b_flat[slot] = ux
                    b_flat[slot + numba.uint64(1)] = uy
                    if dim == 3:
                        b_flat[slot + numba.uint64(2)] = uz
                wall += b_volume[b] * w_ib
                gx = gx + b_volume[b] * ux
                gy = gy + b_volume[b] * uy
                gz = gz + b_volume[b] * uz
            if odd > 0:
                rho, gx, gy, gz, squares, wall = lambda_row(
                    x, mass, i, index, count, (b_pos, b_volume, b_index, b_count), h, h2, code,
                    c_grad, inv_rho0, w_dq, tensile_k, (start, values), (b_start, b_values))
            rho = c_density * (rho + rest_density * wall)
            rho_star[i] = rho
            c = max(rho * inv_rho0 - one, zero)
            store_lambda(i, c, squared_norm(gx, gy, gz, dim) + squares, eps, lam, lam_sum, first)

    def lambdas(x, mass, n, index, count, walls, h, code, c_density, c_grad, rest_density, w_dq,
                tensile_k, pairs, b_pairs, eps, lam, lam_sum, rho_star, first):
        """λᵢ = −Cᵢ / (Σ|∇C|² + ε) of every row, with ρ*ᵢ and the running sum of λ."""
        constraint_lambdas(x, mass, n, index, count, *walls, h, code, c_density, c_grad,
                           rest_density, w_dq, tensile_k, pairs[0], pairs[1], pairs[1].reshape(-1),
                           b_pairs[0], b_pairs[1], b_pairs[1].reshape(-1), eps, lam, lam_sum,
                           rho_star, first)

    lambdas.kernel = constraint_lambdas
    lambdas.row = lambda_row

    @parallel_kernel(fastmath=FASTMATH)
    def apply_corrections(x, mass, n, index, count, walls, h, code, c_density, c_grad, rest_density,
                          w_dq, tensile_k, pairs, b_pairs, lam, lo, hi, cap, omega, out):
        """outᵢ = x*ᵢ + Δxᵢ. Jacobi: every Δx from the same x*, so the moved rows go to another
        array (``out``), one loop, nothing allocated."""
        h2 = h * h
        dim = DIM
        stored = STORED
        inv_rho0 = as_type_of(1.0, h) / rest_density
        limit2 = cap * cap
        for i in numba.prange(n):
            ax = as_type_of(0.0, h)
            ay = as_type_of(0.0, h)
            az = as_type_of(0.0, h)
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                s_corr, ux, uy, uz = pair_again(x, i, j, base + k, code, h, h2, c_grad,
                                                w_dq, tensile_k, stored, pairs, dim)
                w = mass[j] * inv_rho0 * (lam[i] + lam[j] + s_corr)
                ax, ay, az = add_weighted(w, ux, uy, uz, ax, ay, az)
            ax, ay, az = add_wall_corrections(x, i, walls, h, c_grad, lam[i], ax, ay, az, stored,
                                              b_pairs, dim)
            move(x, i, ax, ay, az, limit2, lo, hi, out, omega, dim)


    @parallel_kernel(fastmath=FASTMATH)
    def constraint_lambdas_phases(x, mass, n, index, count, walls, h, code, c_density, c_grad,
                                  rest_body, phase, rest_density, w_dq, tensile_k, pairs, b_pairs,
                                  eps, lam, lam_sum, rho_star, first):
        """λᵢ of a body of several materials (systems/pbf.py's docstring); ``rest_body`` is ρ0 of
        the body's own material, ``phase`` the sorted rows' materials."""
        h2 = h * h
        dim = DIM
        stored = STORED
        for i in numba.prange(n):
            r0 = as_type_of(rest_density[phase[i]], h)     # in the body's float type
            volume = mass[i] / r0
            number = as_type_of(0.0, h)
            gx = as_type_of(0.0, h)
            gy = as_type_of(0.0, h)
            gz = as_type_of(0.0, h)
            squares = as_type_of(0.0, h)
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                w_ij, ux, uy, uz = pair_terms(x, i, j, base + k, code, h, h2, c_grad,
                                              w_dq, tensile_k, stored, pairs, dim)
                number += w_ij
                gx += ux
                gy += uy
                gz += uz
                squares += (rest_body / as_type_of(rest_density[phase[j]], h)
                            * (ux * ux + uy * uy + uz * uz))
            zero = as_type_of(0.0, h)
            wall, bx, by, bz = add_wall_terms(x, i, walls, h, h2, code, c_grad, zero, zero, zero,
                                              stored, b_pairs, dim)
            rho = c_density * (mass[i] * number + r0 * wall)
            rho_star[i] = rho
            c = max(rho / r0 - as_type_of(1.0, h), zero)
            gx = volume * gx + bx
            gy = volume * gy + by
            gz = volume * gz + bz
            grad2 = rest_body / r0 * squared_norm(gx, gy, gz, dim) + volume * volume * squares
            store_lambda(i, c, grad2, eps, lam, lam_sum, first)


    @parallel_kernel(fastmath=FASTMATH)
    def apply_corrections_phases(x, mass, n, index, count, walls, h, code, c_density, c_grad,
                                 rest_body, phase, rest_density, w_dq, tensile_k, pairs, b_pairs,
                                 lam, lo, hi, cap, omega, out):
        """outᵢ = x*ᵢ + Δxᵢ of a body of several materials (systems/pbf.py's docstring); Jacobi, as
        ``apply_corrections``."""
        h2 = h * h
        dim = DIM
        stored = STORED
        limit2 = cap * cap
        half = as_type_of(0.5, h)
        for i in numba.prange(n):
            r0 = as_type_of(rest_density[phase[i]], h)
            v_i = mass[i] / r0
            ax = as_type_of(0.0, h)
            ay = as_type_of(0.0, h)
            az = as_type_of(0.0, h)
            base = pairs[0][i] if stored else 0
            for k in range(count[i]):
                j = neighbour(index, i, k)
                s_corr, ux, uy, uz = pair_again(x, i, j, base + k, code, h, h2, c_grad,
                                                w_dq, tensile_k, stored, pairs, dim)
                v_j = mass[j] / as_type_of(rest_density[phase[j]], h)
                w = lam[i] * v_i + lam[j] * v_j + s_corr * half * (v_i + v_j)
                ax, ay, az = add_weighted(w, ux, uy, uz, ax, ay, az)
            ax, ay, az = add_wall_corrections(x, i, walls, h, c_grad, lam[i], ax, ay, az, stored,
                                              b_pairs, dim)
            weight = rest_body / r0
            move(x, i, weight * ax, weight * ay, weight * az, limit2, lo, hi, out, omega, dim)

    return PairPasses(lambdas, apply_corrections, constraint_lambdas_phases,
                      apply_corrections_phases)


# (dimension, pair data) -> the passes; each compiles on its first call only
PAIR_PASSES = {(dim, stored): _pair_passes(dim, stored) for dim in (2, 3) for stored in (False, True)}


def hold_sleeping(s, x, moved, pressure, density, awake, n, scale):
    """Sleeping rows (``awake``..n−1, in place in both orders: their x* is x, sorted already)
    stay where they are in both Jacobi buffers, and push with the λ of their kept pressure,
    λ = −p ρ0 dt² / (ρ² iterations) (``sim.pressures`` read backwards, a share an iteration):
    the water above stands on them as on water (systems/sleep.py)."""
    moved[awake:n] = x[awake:n]
    rho = density[awake:n]
    s.lam[awake:n] = -pressure[awake:n] * scale / (rho * rho)
