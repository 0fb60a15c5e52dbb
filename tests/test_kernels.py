"""Kernels: normalisation (∫W dV = 1), gradients and Laplacians against central differences."""
import math

import numba
import numpy as np
import pytest

from systems.core.kernels import (FASTMATH, constants, density_w, density_w_and_gradient,
                                  density_w_between, poly6_w, spiky_grad_factor, spiky_gradient,
                                  spiky_w, viscosity_laplacian, viscosity_w_2d, viscosity_w_3d)
from systems.core.lattice import lattice_kernel_sum, spiky_gradient_normalisation

H = 0.1


def radial_integral(f, dim, n=200_001):
    """∫ W dV over the ball of radius H for a radial f(r), midpoint rule (avoids r = 0)."""
    r = (np.arange(n) + 0.5) * (H / n)
    w = np.array([f(x) for x in r])
    shell = 2 * math.pi * r if dim == 2 else 4 * math.pi * r * r
    return float(np.sum(w * shell) * (H / n))


@pytest.mark.parametrize("dim", [2, 3])
def test_every_kernel_integrates_to_one(dim):
    k = constants(H, dim)
    poly6 = radial_integral(lambda r: poly6_w(r * r, H * H, k.poly6), dim)
    spiky = radial_integral(lambda r: spiky_w(r, H, k.spiky), dim)
    visc_w = viscosity_w_2d if dim == 2 else viscosity_w_3d
    visc = radial_integral(lambda r: visc_w(r, H, k.viscosity), dim)
    assert poly6 == pytest.approx(1.0, abs=1e-6)
    assert spiky == pytest.approx(1.0, abs=1e-6)
    assert visc == pytest.approx(1.0, abs=1e-4)   # the 1/r or log(r) singularity is integrable


def test_poly6_normalisation_on_a_cartesian_grid():
    """Independent of the radial formula: sum W over a fine 2D grid of cells."""
    k = constants(H, 2)
    n = 801
    x = (np.arange(n) - n // 2) * (2 * H / n)
    X, Y = np.meshgrid(x, x)
    r2 = X * X + Y * Y
    w = np.where(r2 < H * H, k.poly6 * np.clip(H * H - r2, 0, None) ** 3, 0.0)
    assert w.sum() * (2 * H / n) ** 2 == pytest.approx(1.0, abs=1e-4)


def points(dim, count=60, seed=1):
    """Points with 0.1 h < r < 0.9 h: away from the r = 0 cusp and the support edge."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(count, dim))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return d * rng.uniform(0.1 * H, 0.9 * H, size=(count, 1))


@pytest.mark.parametrize("dim", [2, 3])
def test_spiky_gradient_matches_central_differences(dim):
    k = constants(H, dim)
    eps = 1e-7
    W = lambda x: spiky_w(float(np.linalg.norm(x)), H, k.spiky)   # noqa: E731
    for x in points(dim):
        r = float(np.linalg.norm(x))
        analytic = spiky_grad_factor(r, H, k.spiky_grad) * x
        numeric = np.array([(W(x + eps * e) - W(x - eps * e)) / (2 * eps) for e in np.eye(dim)])
        np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())


def laplacian_fd(W, x, eps=1e-5):
    return sum((W(x + eps * e) - 2 * W(x) + W(x - eps * e)) / eps ** 2 for e in np.eye(len(x)))


@pytest.mark.parametrize("dim", [2, 3])
def test_viscosity_laplacian_matches_central_differences(dim):
    """The Laplacian the viscosity force uses is the Laplacian of the dimension's kernel."""
    k = constants(H, dim)
    visc_w = viscosity_w_2d if dim == 2 else viscosity_w_3d
    W = lambda x: visc_w(float(np.linalg.norm(x)), H, k.viscosity)   # noqa: E731
    for x in points(dim, count=30):
        r = float(np.linalg.norm(x))
        assert laplacian_fd(W, x) == pytest.approx(viscosity_laplacian(r, H, k.viscosity_laplacian),
                                                   rel=2e-3)


def test_the_2d_polynomial_viscosity_kernel_is_not_the_pair_of_40_over_pi_h5():
    """Why Flot's 2D viscosity kernel is the log kernel: the 3D polynomial normalised with
    10/(3πh²) has a 2D Laplacian that is not 40/(πh⁵)(h − r)."""
    c = 10.0 / (3.0 * math.pi * H * H)
    W = lambda x: viscosity_w_3d(float(np.linalg.norm(x)), H, c)   # noqa: E731
    x = np.array([0.2 * H, 0.0])
    quoted = 40.0 / (math.pi * H ** 5) * (H - 0.2 * H)
    assert abs(laplacian_fd(W, x) - quoted) > 0.1 * quoted


@pytest.mark.parametrize("dim", [2, 3])
def test_density_kernel_codes_are_spiky_and_poly6(dim):
    k = constants(H, dim)
    r = 0.37 * H
    assert density_w(0, r * r, H, H * H) * k.spiky == pytest.approx(spiky_w(r, H, k.spiky))
    assert density_w(1, r * r, H, H * H) * k.poly6 == pytest.approx(poly6_w(r * r, H * H, k.poly6))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("code", [0, 1])
def test_plain_lattice_mass_would_miss_rest_density(dim, code):
    """Why m = ρ0/ΣW: the plain ρ0·spacing^dim misses ρ0 by ≥ 0.9 % at h = 2 × spacing."""
    spacing = H / 2
    plain = 1000.0 * spacing ** dim
    assert abs(plain * lattice_kernel_sum(spacing, H, dim, code) - 1000.0) > 9.0


@pytest.mark.parametrize("dim", [2, 3])
def test_normalised_spiky_gradient_is_exact_for_linear_fields_on_the_lattice(dim):
    spacing = H / 2
    gamma = spiky_gradient_normalisation(spacing, H, dim)
    assert gamma == pytest.approx(0.696 if dim == 2 else 0.774, abs=2e-3)
    reach = 2
    axis = np.arange(-reach, reach + 1) * spacing
    offsets = np.stack([g.ravel() for g in np.meshgrid(*([axis] * dim), indexing="ij")], 1)
    r = np.linalg.norm(offsets, axis=1)
    keep = (r > 0) & (r < H)
    x, r = offsets[keep], r[keep]
    volume = 1.0 / lattice_kernel_sum(spacing, H, dim)
    c_grad = constants(H, dim).spiky_grad / gamma
    grad = (c_grad * (H - r) ** 2 / r)[:, None] * x          # ∇ᵢWᵢⱼ for x = xⱼ − xᵢ
    M = volume * np.einsum("ka,kb->ab", x, grad)
    np.testing.assert_allclose(M, np.eye(dim), atol=1e-12)


@numba.njit(fastmath=FASTMATH)      # as the systems' kernels compile the inlined helpers
def _both_ways(pos, other, code, h, c_grad, out):
    """Per pair (i, j): density_w_and_gradient, then density_w_between and spiky_gradient."""
    for i in range(pos.shape[0]):
        for j in range(other.shape[0]):
            w, gx, gy, gz = density_w_and_gradient(pos, i, other, j, code, h, h * h, c_grad,
                                                 pos.shape[1])
            w2 = density_w_between(pos, i, other, j, code, h, h * h)
            ux, uy, uz = spiky_gradient(pos, i, other, j, h, c_grad)
            out[i, j, 0], out[i, j, 1], out[i, j, 2], out[i, j, 3] = w, gx, gy, gz
            out[i, j, 4], out[i, j, 5], out[i, j, 6], out[i, j, 7] = w2, ux, uy, uz


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("code", [0, 1])
def test_the_fused_density_and_gradient_give_the_bits_of_the_two_calls(dim, dtype, code):
    """PBF's passes take W and ∇W from one separation and one root; they must be the very
    values of the two separate calls, or the states would change. Pairs inside and outside h,
    coincident ones and a particle with itself."""
    rng = np.random.default_rng(dim * 10 + code)
    h = 0.1
    pos = rng.uniform(0.0, 0.15, (40, dim)).astype(dtype)
    pos[5] = pos[6]                        # a coincident pair
    out = np.zeros((40, 40, 8))
    _both_ways(pos, pos, code, h, 30.0 / (math.pi * h ** 5), out)
    assert np.count_nonzero(out[..., 0]) > 100          # many pairs within h
    assert np.array_equal(out[..., :4], out[..., 4:])
