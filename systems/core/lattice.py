"""Sums over the rest lattice, used to set the particle mass, the walls' boundary volumes and
the pressure-gradient normalisation so that a fluid at rest on that lattice is exactly at rest
density and in exact force balance.

The rest lattice is cubic (square in 2D) of the particle spacing, or in 2D hexagonal (the
triangular lattice, ``lattice="hex"``): rows ``HEX_ROW`` × its nearest distance apart, every
other row shifted by half a site, its nearest distance chosen so that its kernel sum is the
square lattice's (``hex_spacing``: about 1.07 spacings at h = 2 spacings), so a particle has
the same mass and a boundary particle the same volume on either. Why hexagonal: under pressure
a square lattice is unstable to columns sliding past each other (with the spiky gradient's
pair forces a column displaced by δ along itself feels a force along δ, not against it), and
a still pool laid on it rearranges and never comes to rest; the hexagonal lattice is stable to
every such shear (docs/stability.md, "Still water is not yet still")."""
import functools
import math

import numpy as np

from .kernels import constants, density_constant

LATTICES = ("cubic", "hex")
HEX_ROW = math.sqrt(3.0) / 2.0       # row distance of the triangular lattice / nearest distance


def lattice_sites(spacing, h, dim, kind="cubic", density_code=0):
    """Offsets (K, dim) and distances (K,) of the lattice sites within reach of one site."""
    if kind == "hex":
        return _hex_offsets(hex_spacing(spacing, h, density_code), h)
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


def _kernel_sum(r, h, dim, density_code):
    r2 = r * r
    if density_code == 0:
        t = np.clip(h - np.sqrt(r2), 0.0, None)
    else:
        t = np.clip(h * h - r2, 0.0, None)
    return float(density_constant(density_code, h, dim) * np.sum(t * t * t))


@functools.lru_cache(maxsize=64)
def hex_spacing(spacing: float, h: float, density_code: int = 0) -> float:
    """Nearest distance of the 2D hexagonal lattice whose kernel sum (``density_code``'s
    kernel) equals the square lattice's of ``spacing``: by bisection, to the last bits."""
    target = lattice_kernel_sum(spacing, h, 2, density_code)
    lo, hi = 0.8 * spacing, 1.4 * spacing        # the sum falls as the lattice widens
    for _ in range(80):
        a = 0.5 * (lo + hi)
        if _kernel_sum(_hex_offsets(a, h)[1], h, 2, density_code) > target:
            lo = a
        else:
            hi = a
    return 0.5 * (lo + hi)


def lattice_kernel_sum(spacing: float, h: float, dim: int, density_code: int = 0,
                       kind: str = "cubic") -> float:
    """Σ W over the infinite rest lattice of the given spacing, seen from one site, for the
    density kernel ``density_code`` (systems.core.kernels.DENSITY_KERNELS)."""
    _, r = lattice_sites(spacing, h, dim, kind, density_code)
    return _kernel_sum(r, h, dim, density_code)


def row_distance(spacing, h, kind="cubic", density_code=0):
    """Distance between the lattice's rows along y: the spacing, or the hexagonal rows'."""
    return hex_spacing(spacing, h, density_code) * HEX_ROW if kind == "hex" else spacing


def lattice_points(lo, hi, origin, spacing, h, density_code=0):
    """The sites of the 2D hexagonal lattice anchored at ``origin`` (a domain's lower corner:
    rows at origin_y + (j + ½) row distance, sites at origin_x + (i + ¼ + ½ (j mod 2)) nearest
    distance, so that a wall at origin_x sees the rows end a quarter and three quarters of a
    site from it) that lie in the box [lo, hi), rows bottom to top, each left to right."""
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
    in the box itself, the hexagonal one anchored at ``origin`` (``lattice_points``). Empty
    where the box is thinner than one spacing."""
    if kind == "hex":
        return lattice_points(lo, hi, origin, spacing, h, density_code)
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
