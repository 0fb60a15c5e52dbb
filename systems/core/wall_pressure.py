"""Wall pressure extrapolated from the fluid (Adami, Hu & Adams 2012, "A generalized wall
boundary condition for smoothed particle hydrodynamics", J. Comput. Phys. 231, eq. 27):

    p_b = max(Σ_f (p_f + ρ_f (g − a_b)·(x_f − x_b)) W_bf / Σ_f W_bf, 0)

over the fluid particles f within h of boundary particle b. A fluid particle next to a wall
then feels the wall as a mirrored fluid, ρ0 V_b (p_i/ρ_i² + p_b/ρ0²) ∇W_ib, where Akinci et
al.'s term (the particle's own pressure, p_i/ρ_i²) carries about half of it: on the rest
lattice with hydrostatic pressure the column next to a side wall gets 84 % of the vertical
support the others get, and the wall's push only half the fluid's (docs/stability.md). With
the extrapolated wall pressure both balance exactly.

Only the box's walls (owner −1) carry it; obstacles and floating bodies keep Akinci's term
(their reactions sum that term). ``accel`` is g − a_b, one vector for walls at rest.

With ``dry_walls`` (DFSPH's option), a wall particle whose extrapolated pressure is not
positive is dry: above the water, where a mirrored fluid would be air. It does not push with
the fluid particle's own pressure either (Akinci's κᵢ term, which the solver's correction pass
applies to every boundary particle, is taken back in ``push_from_walls``). With that term the
walls above a still pool push the surface particles next to them down and away: the converged
2D pool's first frames moved at up to 21 mm/s there, without it at 3.3 (docs/stability.md).

In DFSPH's solves (``pressure`` in units of κ = p/ρ, so the walls get p_b/ρ0² = κ_b/ρ0) the
wall pressure follows each iteration's total κ; ``push_from_walls`` applies its change.
"""
import numba

from .grid import neighbour
from .kernels import FASTMATH, as_type_of, density_w
from .pairs import gradient_again
from .parallel import parallel_kernel


@numba.njit(cache=True)
def wall_pressures(pos, n, b_pos, b_owner, b_index, b_count, kappa, extra, rho, code, h, accel,
                   rest, weighted, weights, out, dry_walls, dry):
    """out[b] = p_b / ρ0² of every boundary particle, p_b from the fluid's κ + extra (p = κρ)
    as in the module docstring; 0 where no fluid is within h or b is not a wall; dry[b] (with
    ``dry_walls``): a wall whose p_b is not positive. Serial over the fluid rows, so the sums
    are in a fixed order (``weighted`` and ``weights`` scratch)."""
    h2 = h * h
    dim = pos.shape[1]
    weighted[:] = 0.0
    weights[:] = 0.0
    for i in range(n):
        for k in range(b_count[i]):
            b = neighbour(b_index, i, k)
            if b_owner[b] != -1:
                continue
            r2 = 0.0
            lift = 0.0
            for d in range(dim):
                r = pos[i, d] - b_pos[b, d]
                r2 += r * r
                lift += accel[d] * r
            w = density_w(code, r2, h, h2)
            # the fluid's pressure there, and the weight of the fluid between it and the wall
            weighted[b] += ((kappa[i] + extra[i]) - lift) * rho[i] * w
            weights[b] += w
    for b in range(out.shape[0]):
        p = weighted[b] / weights[b] if weights[b] > 0.0 else 0.0
        out[b] = max(p, 0.0) / (rest * rest)
        dry[b] = dry_walls and b_owner[b] == -1 and p <= 0.0


@parallel_kernel(fastmath=FASTMATH)
def push_from_walls(pos, vel, n, b_pos, b_volume, b_index, b_count, h, c_grad, rest, change, dt,
                    stored, b_pairs, coef, dry):
    """vᵢ −= dt Σ_b ρ0 V_b (change_b − [b dry] coefᵢ) ∇Wᵢ_b: a change of the walls' p_b/ρ0²
    applied to the fluid, and the dry walls' share of the correction just applied with
    coefᵢ = κᵢ/ρᵢ taken back (gather form: row i writes only itself). ``stored``: ∇Wᵢ_b is
    read from the wall pair data (systems/core/pairs.py) the solver's factor pass kept, not
    computed again."""
    dim = pos.shape[1]
    zero = as_type_of(0.0, h)
    for i in numba.prange(n):
        ax = zero
        ay = zero
        az = zero
        base = b_pairs[0][i] if stored else 0
        for k in range(b_count[i]):
            b = neighbour(b_index, i, k)
            gx, gy, gz = gradient_again(pos, i, b_pos, b, h, c_grad, stored, b_pairs[1], base + k,
                                        dim)
            w = rest * b_volume[b] * as_type_of(change[b], h)
            if dry[b]:
                w -= rest * b_volume[b] * coef[i]
            ax += w * gx
            ay += w * gy
            az += w * gz
        vel[i, 0] -= dt * ax
        vel[i, 1] -= dt * ay
        if dim == 3:
            vel[i, 2] -= dt * az
