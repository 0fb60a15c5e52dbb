"""Sums over the rest lattice, used to set the particle mass, the walls' boundary volumes and
the pressure-gradient normalisation so that a fluid at rest on that lattice is exactly at rest
density and in exact force balance.

The rest lattice is cubic (square in 2D) of the particle spacing, or close-packed: in 2D
hexagonal (the triangular lattice, ``lattice="hex"``: rows ``HEX_ROW`` × its nearest distance
apart, every other row shifted by half a site), in 3D face-centred cubic (``lattice="fcc"``:
the sites of a cubic lattice of side ``fcc_half`` whose indices sum to an even number). Each is
sized so that its kernel sum is the cubic lattice's (``hex_spacing``: a nearest distance of
about 1.07 spacings at h = 2 spacings), so a particle has the same mass and a boundary particle
the same volume on any. Why close-packed: under pressure a square lattice is unstable to
columns sliding past each other (with the spiky gradient's pair forces a column displaced by δ
along itself feels a force along δ, not against it), and a still pool laid on it rearranges
and never comes to rest; the close-packed lattices pull every such shear back
(docs/stability.md, "Still water is not yet still")."""
import functools
import math

import numpy as np

from .kernels import constants, density_constant

LATTICES = ("cubic", "hex", "fcc")
PACKED = {"hex": 2, "fcc": 3}        # the close-packed lattices and their dimension
HEX_ROW = math.sqrt(3.0) / 2.0       # row distance of the triangular lattice / nearest distance
# h / spacing where Simulation is not given h: FCC at 2 spacings is (weakly) unstable to shear,
# stable from 2.05 to 2.3 (``shear_stiffness``; docs/stability.md)
KERNEL_RADIUS = {"cubic": 2.0, "hex": 2.0, "fcc": 2.15}


def lattice_sites(spacing, h, dim, kind="cubic", density_code=0):
    """Offsets (K, dim) and distances (K,) of the lattice sites within reach of one site."""
    if kind == "hex":
        return _hex_offsets(hex_spacing(spacing, h, density_code), h)
    if kind == "fcc":
        return _fcc_offsets(fcc_half(spacing, h, density_code), h)
    reach = int(math.ceil(h / spacing))
    axis = np.arange(-reach, reach + 1) * spacing
    grids = np.meshgrid(*([axis] * dim), indexing="ij")
    offsets = np.stack([g.ravel() for g in grids], axis=1)
    return offsets, np.sqrt((offsets * offsets).sum(axis=1))


def _hex_offsets(a, h):
    rows = int(math.ceil(h / (a * HEX_ROW))) + 1
    across = int(math.ceil(h / a)) + 1
    j, i = np.meshgrid(np.arange(-rows, rows + 1), np.arange(-across, across + 1), indexing="ij")
    offsets = np.stack([((i + 0.5 * (j % 2)) * a).ravel(), (j * a * HEX_ROW).ravel()], axis=1)
    return offsets, np.sqrt((offsets * offsets).sum(axis=1))


def _fcc_offsets(half, h):
    reach = int(math.ceil(h / half)) + 1
    idx = np.arange(-reach, reach + 1)
    grids = np.meshgrid(idx, idx, idx, indexing="ij")
    ijk = np.stack([g.ravel() for g in grids], axis=1)
    offsets = half * ijk[ijk.sum(axis=1) % 2 == 0]
    return offsets, np.sqrt((offsets * offsets).sum(axis=1))


def _kernel_sum(r, h, dim, density_code):
    r2 = r * r
    if density_code == 0:
        t = np.clip(h - np.sqrt(r2), 0.0, None)
    else:
        t = np.clip(h * h - r2, 0.0, None)
    return float(density_constant(density_code, h, dim) * np.sum(t * t * t))


def _matching(offsets, spacing, h, dim, density_code, lo, hi):
    """The size in [lo, hi] × spacing at which ``offsets(size, h)``'s kernel sum is the cubic
    lattice's: by bisection, to the last bits (the sum falls as the lattice widens)."""
    target = lattice_kernel_sum(spacing, h, dim, density_code)
    lo, hi = lo * spacing, hi * spacing
    for _ in range(80):
        size = 0.5 * (lo + hi)
        if _kernel_sum(offsets(size, h)[1], h, dim, density_code) > target:
            lo = size
        else:
            hi = size
    return 0.5 * (lo + hi)


@functools.lru_cache(maxsize=64)
def hex_spacing(spacing: float, h: float, density_code: int = 0) -> float:
    """Nearest distance of the 2D hexagonal lattice whose kernel sum (``density_code``'s
    kernel) equals the square lattice's of ``spacing``."""
    return _matching(_hex_offsets, spacing, h, 2, density_code, 0.8, 1.4)


@functools.lru_cache(maxsize=64)
def fcc_half(spacing: float, h: float, density_code: int = 0) -> float:
    """Half the cube side of the face-centred cubic lattice whose kernel sum equals the cubic
    lattice's of ``spacing`` (its nearest distance is √2 times this; its planes along each
    axis are this far apart)."""
    return _matching(_fcc_offsets, spacing, h, 3, density_code, 0.6, 1.1)


def lattice_kernel_sum(spacing: float, h: float, dim: int, density_code: int = 0,
                       kind: str = "cubic") -> float:
    """Σ W over the infinite rest lattice of the given spacing, seen from one site, for the
    density kernel ``density_code`` (systems.core.kernels.DENSITY_KERNELS)."""
    _, r = lattice_sites(spacing, h, dim, kind, density_code)
    return _kernel_sum(r, h, dim, density_code)


def row_distance(spacing, h, kind="cubic", density_code=0):
    """Distance between the lattice's rows (planes) along y."""
    if kind == "hex":
        return hex_spacing(spacing, h, density_code) * HEX_ROW
    if kind == "fcc":
        return fcc_half(spacing, h, density_code)
    return spacing


def lattice_points(lo, hi, origin, spacing, h, density_code=0, kind="hex"):
    """The sites of a close-packed lattice anchored at ``origin`` (a domain's lower corner)
    that lie in the box [lo, hi). Hexagonal: rows at origin_y + (j + ½) row distance, sites at
    origin_x + (i + ¼ + ½ (j mod 2)) nearest distance, so that a wall at origin_x sees the rows
    end a quarter and three quarters of a site from it; rows bottom to top, each left to
    right. FCC: origin + (ijk + ½) × ``fcc_half`` for i + j + k even."""
    if kind == "fcc":
        half = fcc_half(spacing, h, density_code)
        axes = [np.arange(math.ceil((lo[d] - origin[d]) / half - 0.5 - 1e-9),
                          math.floor((hi[d] - origin[d]) / half - 0.5 - 1e-9) + 1) for d in range(3)]
        grids = np.meshgrid(*axes, indexing="ij")
        ijk = np.stack([g.ravel() for g in grids], axis=1)
        ijk = ijk[ijk.sum(axis=1) % 2 == 0]
        return origin[:3] + (ijk + 0.5) * half
    a = hex_spacing(spacing, h, density_code)
    dy = a * HEX_ROW
    j = np.arange(math.ceil((lo[1] - origin[1]) / dy - 0.5 - 1e-9),
                  math.floor((hi[1] - origin[1]) / dy - 0.5 - 1e-9) + 1)
    points = []
    for row in j:
        shift = 0.25 + 0.5 * (row % 2)
        i = np.arange(math.ceil((lo[0] - origin[0]) / a - shift - 1e-9),
                      math.floor((hi[0] - origin[0]) / a - shift - 1e-9) + 1)
        x = origin[0] + (i + shift) * a
        points.append(np.stack([x, np.full(len(x), origin[1] + (row + 0.5) * dy)], axis=1))
    return np.concatenate(points) if points else np.zeros((0, 2))


def block_points(lo, hi, origin, spacing, h, kind="cubic", density_code=0):
    """The rest lattice's sites in the box [lo, hi) (N, dim): the cubic lattice cell-centred
    in the box itself, a close-packed one anchored at ``origin`` (``lattice_points``). Empty
    where the box is thinner than one spacing."""
    if kind in PACKED:
        return lattice_points(lo, hi, origin, spacing, h, density_code, kind)
    counts = [int(math.floor((hi[d] - lo[d]) / spacing + 1e-9)) for d in range(len(lo))]
    axes = [lo[d] + (np.arange(counts[d]) + 0.5) * spacing for d in range(len(lo))]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def spiky_gradient_normalisation(spacing: float, h: float, dim: int, density_code: int = 0,
                                 kind: str = "cubic") -> float:
    """γ such that Σⱼ Vⱼ (xⱼ − xᵢ) ⊗ ∇W_spiky(xᵢⱼ) = γ I on the rest lattice (Vⱼ = 1/ΣW).

    A discrete SPH gradient reproduces a linear field exactly only when γ = 1; with h = 2 ×
    spacing it is 0.70 in 2D and 0.77 in 3D, so an uncorrected pressure force needs 1/γ ≈ 1.4
    times the hydrostatic pressure to hold water up. Dividing the gradient constant by γ (a
    constant kernel-gradient correction, the lattice case of Bonet & Lok 1999) makes a pool's
    pressure ρ0·g·depth. A constant factor keeps the force conservative."""
    offsets, r = lattice_sites(spacing, h, dim, kind, density_code)
    inside = (r > 0) & (r < h)
    x, r = offsets[inside], r[inside]
    volume = 1.0 / lattice_kernel_sum(spacing, h, dim, density_code, kind)
    c_grad = constants(h, dim).spiky_grad
    # x_ij = x_i − x_j = −x; ∇W = −c (h − r)² x_ij / r;  (x_j − x_i)_0 ∇W_0 summed
    grad0 = c_grad * (h - r) ** 2 * x[:, 0] / r
    return float(volume * np.sum(x[:, 0] * grad0))


def shear_stiffness(spacing: float, h: float, dim: int, kind: str = "cubic",
                    density_code: int = 0, samples: int = 24) -> float:
    """The rest lattice's least stiffness against shear waves under a uniform pressure, with
    the spiky gradient's pair forces: below 0 the lattice is unstable (a still pool laid on it
    rearranges), above 0 every shear wave is pulled back.

    A pair force F = −A ∇W(xᵢⱼ) (A > 0, DFSPH's κ at rest) displaced by a wave uᵢ = e cos(k·xᵢ)
    changes by −A M(k) e on each site, M(k) = Σⱼ H(xⱼ)(1 − cos k·xⱼ), H the Hessian of W; e is
    pulled back where e·M e > 0. Shear waves (e across k) do not change the density to first
    order, so no pressure solve sees them and the pair forces alone decide. Returned: the least
    eigenvalue of M over the sampled waves k (a grid of ``samples`` per axis up to 1.5 π /
    spacing, ``dim`` dimensions) and their polarisations across k, over Σⱼ |W'(rⱼ)|/rⱼ and
    over min(|k| spacing, 1)², so long waves count as much as short ones."""
    offsets, r = lattice_sites(spacing, h, dim, kind, density_code)
    inside = (r > 0) & (r < h)
    x, r = offsets[inside] / spacing, r[inside] / spacing
    hh = h / spacing
    d1, d2 = -3.0 * (hh - r) ** 2, 6.0 * (hh - r)      # W', W'' of (h − r)³ (the constant cancels)
    unit = x / r[:, None]
    hessian = ((d2 - d1 / r)[:, None, None] * unit[:, :, None] * unit[:, None, :]
               + (d1 / r)[:, None, None] * np.eye(dim)[None])
    axis = np.linspace(-1.5 * math.pi, 1.5 * math.pi, samples)
    k = np.stack([g.ravel() for g in np.meshgrid(*([axis] * dim), indexing="ij")], axis=1)
    k = k[np.linalg.norm(k, axis=1) > 1e-9]
    m = np.einsum("pab,pk->kab", hessian, 1.0 - np.cos(x @ k.T))
    values, vectors = np.linalg.eigh(m)
    along = np.abs(np.einsum("ka,kai->ki", k / np.linalg.norm(k, axis=1)[:, None], vectors))
    weight = np.minimum((k * k).sum(axis=1), 1.0)[:, None]
    across = np.where(along < 0.7, values / weight, np.inf)
    return float(across.min() / np.abs(d1 / r).sum())


def rest_constraint_scale(kernel):
    """PBF's constraint scale D0 = Σⱼ |(mⱼ/ρ0) ∇Wᵢⱼ|² over the rest lattice around one
    particle of ``kernel`` (a Kernel component; its own gradient term vanishes there by
    symmetry): systems/pbf.py's ε and s_corr are in its units."""
    _, r = lattice_sites(kernel.spacing, kernel.h, kernel.dim)
    inside = (r > 0) & (r < kernel.h)
    r = r[inside]
    volume = 1.0 / lattice_kernel_sum(kernel.spacing, kernel.h, kernel.dim,
                                      kernel.density_code)
    grad = kernel.spiky_grad * (kernel.h - r) ** 2
    return float(np.sum((volume * grad) ** 2))
