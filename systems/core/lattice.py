"""Sums over the rest lattice (a cubic lattice of the particle spacing), used to set the
particle mass, the walls' boundary volumes and the pressure-gradient normalisation so that a
fluid at rest on that lattice is exactly at rest density and in exact force balance."""
import math

import numpy as np

from .kernels import constants, density_constant


def lattice_sites(spacing, h, dim):
    """Offsets (K, dim) and distances (K,) of the lattice sites within reach of one site."""
    reach = int(math.ceil(h / spacing))
    axis = np.arange(-reach, reach + 1) * spacing
    grids = np.meshgrid(*([axis] * dim), indexing="ij")
    offsets = np.stack([g.ravel() for g in grids], axis=1)
    return offsets, np.sqrt((offsets * offsets).sum(axis=1))


def lattice_kernel_sum(spacing: float, h: float, dim: int, density_code: int = 0) -> float:
    """Σ W over an infinite cubic lattice of the given spacing, seen from one site, for the
    density kernel ``density_code`` (systems.core.kernels.DENSITY_KERNELS)."""
    _, r = lattice_sites(spacing, h, dim)
    r2 = r * r
    if density_code == 0:
        t = np.clip(h - np.sqrt(r2), 0.0, None)
    else:
        t = np.clip(h * h - r2, 0.0, None)
    return float(density_constant(density_code, h, dim) * np.sum(t * t * t))


def spiky_gradient_normalisation(spacing: float, h: float, dim: int, density_code: int = 0) -> float:
    """γ such that Σⱼ Vⱼ (xⱼ − xᵢ) ⊗ ∇W_spiky(xᵢⱼ) = γ I on the rest lattice (Vⱼ = 1/ΣW).

    A discrete SPH gradient reproduces a linear field exactly only when γ = 1; with h = 2 ×
    spacing it is 0.70 in 2D and 0.77 in 3D, so an uncorrected pressure force needs 1/γ ≈ 1.4
    times the hydrostatic pressure to hold water up. Dividing the gradient constant by γ (a
    constant kernel-gradient correction, the lattice case of Bonet & Lok 1999) makes a pool's
    pressure ρ0·g·depth. A constant factor keeps the force conservative."""
    offsets, r = lattice_sites(spacing, h, dim)
    inside = (r > 0) & (r < h)
    x, r = offsets[inside], r[inside]
    volume = 1.0 / lattice_kernel_sum(spacing, h, dim, density_code)
    c_grad = constants(h, dim).spiky_grad
    # x_ij = x_i − x_j = −x; ∇W = −c (h − r)² x_ij / r;  (x_j − x_i)_0 ∇W_0 summed
    grad0 = c_grad * (h - r) ** 2 * x[:, 0] / r
    return float(volume * np.sum(x[:, 0] * grad0))
