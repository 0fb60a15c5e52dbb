"""SPH smoothing kernels of Müller, Charypar & Gross 2003, normalised in 2D and 3D.

``h`` is the support radius: every kernel is zero for r ≥ h. One set of formulas serves both
dimensions; only the constants differ (``constants(h, dim)``):

================  ==============================  ==============================
kernel            2D                               3D
================  ==============================  ==============================
poly6 W           4/(π h⁸) (h²−r²)³                315/(64 π h⁹) (h²−r²)³
spiky W           10/(π h⁵) (h−r)³                 15/(π h⁶) (h−r)³
spiky ∇W          −30/(π h⁵) (h−r)² r̂              −45/(π h⁶) (h−r)² r̂
viscosity ∇²W     40/(π h⁵) (h−r)                  45/(π h⁶) (h−r)
================  ==============================  ==============================

The viscosity kernels. In 3D it is Müller's
``W = 15/(2π h³) (−r³/(2h³) + r²/h² + h/(2r) − 1)``, whose Laplacian is ``45/(π h⁶)(h−r)``.
In 2D the same polynomial (normalised by 10/(3π h²)) has Laplacian
``10/(3π h²)(−9r/(2h³) + 4/h² + h/(2r³))``, not ``(h−r)``; the often-quoted 2D pair
``40/(π h⁵)(h−r)`` is instead the Laplacian of the radial solution of ∇²W = K(h−r) with
W(h) = W'(h) = 0:

    W(r) = 40/(π h⁵) [ h (r²−h²)/4 − (r³−h³)/9 − (h³/6) ln(r/h) ]

which integrates to 1 over the disc (∫₀ʰ 2π r W dr = π K h⁵/40). Flot's 2D viscosity kernel is
this one (``viscosity_w_2d``); only its Laplacian is used in the simulation.

Which kernel measures density. Müller et al. use poly6 for density and the spiky gradient for
pressure. That pair is not consistent — the pressure force is then not the gradient of the
fluid's internal energy — and measured here it pumps energy into confined water: in a closed box
a small velocity perturbation grows until the water boils (kinetic energy ×2 every ~0.07 s),
and artificial viscosity up to α = 0.1 does not hold a pool still. Using one kernel for both
keeps the scheme conservative; poly6's own gradient vanishes at r → 0 and lets particles pair
up under compression (seen in the dam break), the spiky gradient does not. So Flot measures
density with the **spiky** kernel by default (``DENSITY_KERNELS["spiky"]``) and keeps Müller's
poly6 density as an option (``"poly6"``) for comparison.

The scalar functions are ``@njit(inline="always")`` so systems' loops compile them in place.
Measured (pool, 20,000 particles): as plain ``@njit`` calls the first step compiles 10 %
faster (12.4 s against 13.8 s, cold cache) but every frame takes 3.8 × as long (123 ms
against 32 ms): numba calls them, LLVM does not inline them into the parallel loops.
"""
import math
from typing import NamedTuple

import llvmlite.binding
import numba
import numba.extending

# fastmath without nnan/ninf: kernels may still see (and propagate) a NaN honestly. Without
# "contract" and "reassoc" too: with either, a kernel compiled in the process and the same
# kernel loaded from numba's cache gave different bits on identical inputs (DFSPH's source
# term, WCSPH's pressure force: LLVM fused and reordered their sums differently), so a run on
# a cold cache and one on a warm cache diverged (tests/test_determinism.py). Measured cost:
# about 5 % of a 10k pool frame (within this machine's run-to-run noise). Without "arcp" as
# well, for the same reason: PBF's float32 correction pass without pair data (a division by
# a loop invariant, which arcp lets LLVM turn into a product with its reciprocal, or not)
# gave a state 1 ulp apart on a cold and a warm cache.
FASTMATH = {"nsz", "afn"}

# Let LLVM's loop vectoriser vectorise in-order floating-point sums: lanes compute the terms
# (distances, roots, kernels) side by side and the sum still adds them one by one in list
# order, so the bits are those of the scalar loop (x86's cost model turns this off by
# default; reassociated sums would break determinism). A process-wide LLVM option that
# changes no result, set before any kernel compiles. The loops must also be free of branches
# and keep numba's no-alias promise: docs/performance.md, "Vector lanes".
llvmlite.binding.set_option("flot", "-force-ordered-reductions")


DENSITY_KERNELS = {"spiky": 0, "poly6": 1}   # name -> code passed to the density kernel


class KernelConstants(NamedTuple):
    poly6: float
    spiky: float
    spiky_grad: float
    viscosity: float
    viscosity_laplacian: float


def constants(h: float, dim: int) -> KernelConstants:
    """Normalisation constants of every kernel for support radius ``h`` in ``dim`` dimensions."""
    if dim == 2:
        return KernelConstants(4.0 / (math.pi * h ** 8), 10.0 / (math.pi * h ** 5),
                               30.0 / (math.pi * h ** 5), 40.0 / (math.pi * h ** 5),
                               40.0 / (math.pi * h ** 5))
    if dim == 3:
        return KernelConstants(315.0 / (64.0 * math.pi * h ** 9), 15.0 / (math.pi * h ** 6),
                               45.0 / (math.pi * h ** 6), 15.0 / (2.0 * math.pi * h ** 3),
                               45.0 / (math.pi * h ** 6))
    raise ValueError(f"dim must be 2 or 3, got {dim!r}")


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def poly6_w(r2, h2, c):
    """poly6 W from the squared distance r2 (h2 = h²)."""
    if r2 >= h2:
        return 0.0
    t = h2 - r2
    return c * t * t * t


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def density_w(code, r2, h, h2):
    """Un-normalised density kernel: spiky (h − r)³ for code 0, poly6 (h² − r²)³ for code 1."""
    if r2 >= h2:
        return 0.0
    if code == 0:
        t = h - math.sqrt(r2)
    else:
        t = h2 - r2
    return t * t * t


def density_constant(code: int, h: float, dim: int) -> float:
    """Normalisation of ``density_w`` for ``code``."""
    k = constants(h, dim)
    return k.spiky if code == 0 else k.poly6


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def spiky_w(r, h, c):
    if r >= h:
        return 0.0
    t = h - r
    return c * t * t * t


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def spiky_grad_factor(r, h, c_grad):
    """s such that the spiky gradient is ∇W(x) = s·x for a separation x of length r > 0."""
    if r >= h:
        return as_type_of(0.0, r)  # in r's type (a literal 0.0 would make it float64)
    t = h - r
    return -c_grad * t * t / r


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def lane_factor(r, h, c_grad):
    """``spiky_grad_factor`` without a branch (a select: both sides are computed)."""
    t = h - r
    s = -c_grad * t * t / r
    return as_type_of(0.0, r) if r >= h else s


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def lane_r2(pos, i, other, j, dim, like):
    """|xᵢ − otherⱼ|² as ``separation_in`` computes it (z in float64), in the type of ``like``:
    a scalar, so a loop of it keeps numba's no-alias promise (a tuple would drop it)."""
    dx = pos[i, 0] - other[j, 0]
    dy = pos[i, 1] - other[j, 1]
    dz = float(pos[i, 2] - other[j, 2]) if dim == 3 else 0.0
    return as_type_of(dx * dx + dy * dy + dz * dz, like)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def lane_gradient(pos, i, other, j, axis, s, r2, h2, coincident):
    """Component ``axis`` of the spiky gradient s (xᵢ − otherⱼ), zero beyond h and for a
    coincident pair, as a select (a NaN r2 gives NaN, as in ``density_w_and_gradient``)."""
    zero = as_type_of(0.0, s)
    return zero if (r2 >= h2 or coincident) else s * as_type_of(pos[i, axis] - other[j, axis], s)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def viscosity_laplacian(r, h, c_lap):
    if r >= h:
        return 0.0
    return c_lap * (h - r)


@numba.njit(fastmath=FASTMATH, cache=True)
def viscosity_w_2d(r, h, c):
    """The 2D viscosity kernel whose Laplacian is c (h − r) (see module docstring); r > 0."""
    if r >= h:
        return 0.0
    return c * (h * (r * r - h * h) / 4.0 - (r * r * r - h * h * h) / 9.0
                - h * h * h / 6.0 * math.log(r / h))


@numba.njit(fastmath=FASTMATH, cache=True)
def viscosity_w_3d(r, h, c):
    """Müller's 3D viscosity kernel; r > 0."""
    if r >= h:
        return 0.0
    return c * (-r * r * r / (2.0 * h * h * h) + r * r / (h * h) + h / (2.0 * r) - 1.0)


def as_type_of(x, like):
    """``x`` in the float type of ``like`` (compiled: float32 if ``like`` is float32, else
    ``x`` as it is). Kernels compute in the type of their scalar arguments this way: a
    literal or a float64 operand would make every operation after it float64."""
    return type(like)(x)


@numba.extending.overload(as_type_of, inline="always")
def _as_type_of(x, like):
    if isinstance(like, numba.types.Float) and like.bitwidth == 32:
        return lambda x, like: numba.float32(x)
    return lambda x, like: x


@numba.njit(inline="always", cache=True)
def separation(pos, i, other, j):
    """x_i − x_j as three components (z = 0 in 2D) and its squared length, in plain IEEE
    arithmetic (no fastmath) so that a neighbour test agrees with a numpy brute force exactly."""
    return separation_in(pos, i, other, j, pos.shape[1])


@numba.njit(inline="always", cache=True)
def separation_in(pos, i, other, j, dim):
    """``separation`` in ``dim`` dimensions: a kernel compiled for one dimension (a constant
    ``dim``, systems/pbf_kernels.py) then compiles no branch for the other."""
    dx = pos[i, 0] - other[j, 0]
    dy = pos[i, 1] - other[j, 1]
    dz = 0.0
    if dim == 3:
        # float64 as with the dimension read at run time, where the branch's two types merge
        # (a constant dim drops the 0.0, and a float32 dz would round r² in float32)
        dz = float(pos[i, 2] - other[j, 2])
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


COINCIDENT = 1e-6    # separations below this fraction of h count as coincident


@numba.njit(inline="always", cache=True)
def coincident_direction(i, j, dim):
    """A unit vector for a pair of coincident particles (rows i ≠ j): the same line for both,
    opposite signs (antisymmetric, so momentum is kept), spread over directions by a hash of the
    pair's rows (deterministic; it changes as rows are re-sorted by cell) so that a pile of many
    particles at one point bursts apart in all directions
    instead of along one axis. Measured: with a zero gradient at r = 0 such a pile never
    separated (PBF, DFSPH) or blew up (DFSPH, 1e107 m/s)."""
    a = min(i, j)
    b = max(i, j)
    sign = 1.0 if i < j else -1.0
    t = (a * 0.6180339887498949 + b * 0.7548776662466927) % 1.0
    phi = 2.0 * math.pi * t
    if dim == 3:
        z = 1.0 - 2.0 * ((a * 0.5698402909980532 + b * 0.3247179572447460) % 1.0)
        rho = math.sqrt(max(1.0 - z * z, 0.0))
        return sign * rho * math.cos(phi), sign * rho * math.sin(phi), sign * z
    return sign * math.cos(phi), sign * math.sin(phi), 0.0


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def spiky_gradient(pos, i, other, j, h, c_grad):
    """∇ᵢW_spiky(xᵢ − xⱼ) as (gx, gy, gz); zero beyond h. Coincident points get the
    gradient's limit as r → 0, |∇W| = c h², along ``coincident_direction``."""
    return spiky_gradient_in(pos, i, other, j, h, c_grad, pos.shape[1])


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def spiky_gradient_in(pos, i, other, j, h, c_grad, dim):
    """``spiky_gradient`` in ``dim`` dimensions (see ``separation_in``): the gradient part of
    ``density_w_and_gradient``, one formula for both (the unused W compiles away)."""
    _, gx, gy, gz = density_w_and_gradient(pos, i, other, j, 0, h, h * h, c_grad, dim)
    return gx, gy, gz


# Pieces of the systems' pair loops, shared by their one- and several-material kernels. Inlined,
# they compile to the loops written out, as long as each call keeps the operations in the order
# they were written (with fastmath, merely computing a pair's weight before its gradient
# instead of after it was measured to change PBF's result in the last bit).
@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def density_w_between(pos, i, other, j, code, h, h2):
    """``density_w`` of the separation xᵢ − xⱼ (un-normalised; h2 = h²), the bits of
    ``density_w`` of ``separation`` but written without a branch, so that a neighbour loop of
    it vectorises (the option above): both kernels' sides are computed and selected, and the
    z term reads z in 3D and y again in 2D, times 0 (a NaN stays NaN). The density pass of the
    stirred pool, float32: 30.3–31.1 → 23.7–24.1 ns a particle in 2D (20k), 56.7–58.6 →
    47.4–51.2 in 3D (8k), the same bits (docs/performance.md, "Vector lanes")."""
    last = pos.shape[1] - 1
    dx = pos[i, 0] - other[j, 0]
    dy = pos[i, 1] - other[j, 1]
    dz = float(pos[i, last] - other[j, last]) * (1.0 if last == 2 else 0.0)
    r2 = dx * dx + dy * dy + dz * dz
    t = h - math.sqrt(r2) if code == 0 else h2 - r2
    return 0.0 if r2 >= h2 else t * t * t


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def density_w_and_gradient(pos, i, other, j, code, h, h2, c_grad, dim):
    """``density_w_between`` and ``spiky_gradient`` of one pair in ``dim`` dimensions (see
    ``separation_in``), (w, gx, gy, gz), from one separation and one square root: the same
    operations on the same values, so the same bits as calling the two. LLVM did not merge the
    two calls' separations and roots: PBF's λ pass read 97.8 ns a particle with the two calls
    and 90.7 with this (stirred 20k pool, float32)."""
    dx, dy, dz, r2 = separation_in(pos, i, other, j, dim)
    # in the type of the caller's scalars: float32 where they are (PBF on a float32 body, which
    # then computes in float32), unchanged where they are float64
    dx, dy, dz, r2 = as_type_of(dx, h), as_type_of(dy, h), as_type_of(dz, h), as_type_of(r2, h)
    zero = as_type_of(0.0, h)      # in that type (a literal 0.0 is float64)
    if r2 >= h2:
        return zero, zero, zero, zero
    r = math.sqrt(r2)
    t = h - r if code == 0 else h2 - r2
    w = t * t * t
    if r2 < (COINCIDENT * h) ** 2:
        if i == j:           # as spiky_gradient: a particle and itself
            return w, zero, zero, zero
        ux, uy, uz = coincident_direction(i, j, dim)
        s = c_grad * h * h
        return w, s * as_type_of(ux, h), s * as_type_of(uy, h), s * as_type_of(uz, h)
    s = spiky_grad_factor(r, h, c_grad)
    return w, s * dx, s * dy, s * dz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_weighted(w, gx, gy, gz, ax, ay, az):
    """(ax, ay, az) + w (gx, gy, gz): one pair's term of a gradient sum."""
    return ax + w * gx, ay + w * gy, az + w * gz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def squared_norm(x, y, z, dim):
    """x² + y² (+ z² in 3D), summed in that order."""
    return x * x + y * y + (z * z if dim == 3 else as_type_of(0.0, x))


@numba.njit(cache=True)
def fixed_order_mean(values, n):
    """Mean of values[:n] summed in row order: a reduction that steers a solver must not
    depend on the thread count."""
    total = 0.0
    for i in range(n):
        total += values[i]
    return total / n if n > 0 else 0.0
