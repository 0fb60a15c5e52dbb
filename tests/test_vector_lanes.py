"""Pair loops written for vector lanes (docs/performance.md, "Vector lanes"). PBF's λ pass
(systems/pbf_kernels.py ``constraint_lambdas``) and DFSPH's factor pass
(systems/dfsph_kernels.py ``factor_lanes``) give the bits of the scalar helpers, row by row, in
2D and 3D, with and without pair data, float32 and float64, coincident pairs and walls
included; they, DFSPH's iteration passes, the density pass and XSPH compile to vector code
(float32).

Their states keeping their bits is tests/state_digests.py's part, and the serial twins'
tests/test_parallel_kernels.py's."""
import re

import numba
import numpy as np
import pytest

import systems.density
import systems.dfsph
import systems.pbf
import systems.xsph
from engine import Simulation
from systems.core.kernels import FASTMATH, as_type_of, squared_norm
from systems.dfsph_kernels import PAIR_PASSES as DFSPH_PAIR_PASSES
from systems.pbf_kernels import PAIR_PASSES, store_lambda

PASSES = dict(PAIR_PASSES)      # the real ones: the tests spy on PAIR_PASSES
DFSPH_PASSES = dict(DFSPH_PAIR_PASSES)


def copied(a):
    if isinstance(a, tuple):
        return tuple(copied(b) for b in a)
    return a.copy() if isinstance(a, np.ndarray) else a


def captured_lambda_call(monkeypatch, dim, stored, dtype, frames=1):
    """The arguments of the λ pass's first call in a small PBF dam break, with two particles put
    at one point (a coincident pair: its rows take the scalar fallback)."""
    return captured_call(monkeypatch, systems.pbf, "lambdas", dim, stored, dtype, frames)


def captured_call(monkeypatch, solver, name, dim, stored, dtype, frames=1):
    """The arguments of the first call of pass ``name`` of ``solver`` (its module) in a small
    dam break with a coincident pair."""
    calls = []
    for key, passes in list(solver.PAIR_PASSES.items()):
        real = getattr(passes, name)

        def spy(*args, _real=real):
            calls.append(tuple(copied(a) for a in args))     # the buffers are reused
            return _real(*args)
        monkeypatch.setitem(solver.PAIR_PASSES, key, passes._replace(**{name: spy}))
    spacing = 0.05 if dim == 2 else 0.1
    size = (1.0, 1.0) if dim == 2 else (1.0, 1.0, 0.6)
    sim = Simulation(dim=dim, spacing=spacing, solver=solver.__name__.split(".")[-1], dtype=dtype,
                     solver_options=dict(pair_data=stored), domain=size)
    sim.add_block(lo=(0.0,) * dim, hi=(0.4,) + (0.5,) * (dim - 1))
    twin = sim.positions[5] + np.float64(0.3 * spacing)
    sim.add_particles([twin, twin])                       # a coincident pair
    for _ in range(frames):
        sim.step(1 / 60)
    return calls[0]


@numba.njit(fastmath=FASTMATH)
def reference_rows(lambda_row, x, mass, n, index, count, walls, h, code, c_density, c_grad,
                   rest_density, w_dq, tensile_k, pairs, b_pairs, eps, lam, lam_sum, rho_star):
    """The λ pass's rows, one after the other, through its ``lambda_row``."""
    dim = x.shape[1]
    one = as_type_of(1.0, h)
    inv_rho0 = one / rest_density
    for i in range(n):
        rho, gx, gy, gz, squares, wall = lambda_row(x, mass, i, index, count, walls, h, h * h,
                                                    code, c_grad, inv_rho0, w_dq, tensile_k,
                                                    pairs, b_pairs)
        rho = c_density * (rho + rest_density * wall)
        rho_star[i] = rho
        c = max(rho * inv_rho0 - one, as_type_of(0.0, h))
        store_lambda(i, c, squared_norm(gx, gy, gz, dim) + squares, eps, lam, lam_sum, True)


def scalar_reference(args):
    """λ, ρ* and the pair data from the helpers' scalar path (copies: ``args`` is untouched)."""
    args = copied(tuple(args))
    dim, stored = args[0].shape[1], args[13][1].size > 0
    reference_rows(PASSES[dim, stored].lambdas.row, *args[:19])
    return args[16], args[18], args[13][1], args[14][1]


@pytest.mark.parametrize("dim,stored,dtype", [(2, True, "float32"), (2, False, "float64"),
                                              (3, True, "float32"), (3, True, "float64")])
def test_the_lanes_give_the_scalar_bits(monkeypatch, dim, stored, dtype):
    args = list(captured_lambda_call(monkeypatch, dim, stored, dtype))
    x, n, index, count = args[0], args[2], args[3], args[4]
    # the coincident pair is in the lists, so some row took the scalar fallback
    rows = np.repeat(np.arange(n), count[:n])
    cols = np.concatenate([np.arange(c) for c in count[:n]])
    j = index[rows, cols]
    assert np.any((rows != j) & np.all(x[rows] == x[j], axis=1))
    ref_lam, ref_rho, ref_pairs, ref_walls = scalar_reference(args)
    lam, rho_star = np.zeros_like(args[16]), np.zeros_like(args[18])
    args[16], args[18] = lam, rho_star
    PASSES[dim, stored].lambdas(*args)
    assert np.array_equal(lam.view(np.uint8), ref_lam.view(np.uint8))
    assert np.array_equal(rho_star.view(np.uint8), ref_rho.view(np.uint8))
    if stored:
        assert np.array_equal(args[13][1].view(np.uint8), ref_pairs.view(np.uint8))
        assert np.array_equal(args[14][1].view(np.uint8), ref_walls.view(np.uint8))


def test_a_nan_position_gives_nan_not_zero(monkeypatch):
    args = list(captured_lambda_call(monkeypatch, 2, True, "float32"))
    x = args[0].copy()
    x[7] = np.nan
    args[0] = x
    lam = np.zeros_like(args[16])
    args[16] = lam
    PASSES[2, True].lambdas(*args)
    assert np.isnan(lam[7])


def test_the_pair_loops_vectorise(monkeypatch):
    """The λ pass compiled afresh (no cache: numba cannot show cached code) holds vector
    operations on the body's float type. They vanish when numba drops its no-alias promise
    (an inlined helper returning a tuple does that) or the option of systems/core/kernels.py
    is not set."""
    args = captured_lambda_call(monkeypatch, 2, True, "float32")
    kernel = PASSES[2, True].lambdas.kernel.parallel
    fresh = fresh_compile(kernel)
    flat = list(args)
    (x, mass, n, index, count, walls, h, code, c_density, c_grad, rest_density, w_dq, tensile_k,
     pairs, b_pairs, eps, lam, lam_sum, rho_star, first) = flat
    fresh(x, mass, n, index, count, *walls, h, code, c_density, c_grad, rest_density, w_dq,
          tensile_k, pairs[0], pairs[1], pairs[1].reshape(-1), b_pairs[0], b_pairs[1],
          b_pairs[1].reshape(-1), eps, lam, lam_sum, rho_star, first)
    assert vectorised(fresh)


def vectorised(dispatcher):
    """Whether the compiled code holds float32 vector operations and a vector square root."""
    ir = "\n".join(dispatcher.inspect_llvm().values())
    return bool(re.search(r"<\d+ x float>", ir)) and "llvm.sqrt.v" in ir


def fresh_compile(kernel):
    return numba.njit(parallel=True, fastmath=FASTMATH, error_model="numpy")(kernel.py_func)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_density_and_xsph_loops_vectorise(dim):
    rng = np.random.default_rng(1)
    n, f32 = 64, np.float32
    pos = rng.random((n, dim)).astype(f32)
    index = rng.integers(0, n, (n, 16)).astype(np.int32)
    count = np.full(n, 12, np.int32)
    b_pos, b_volume = rng.random((8, dim)).astype(f32), np.ones(8, f32)
    b_index, b_count = np.zeros((n, 4), np.int32), np.full(n, 2, np.int32)
    density = fresh_compile(systems.density.compute_density)
    density(pos, np.ones(n, f32), n, index, count, b_pos, b_volume, b_index, b_count, 0, 0.3, 1.0,
            1000.0, np.zeros(n, f32))
    xsph = fresh_compile(systems.xsph.xsph_smoothing)
    xsph(pos, rng.random((n, dim)).astype(f32), np.ones(n, f32), np.ones(n, f32), n, index, count,
         0.3, 0, 1.0, 1.0, np.zeros((n, dim), f32))
    assert vectorised(density) and vectorised(xsph)


@numba.njit(fastmath=FASTMATH)
def reference_factors(factor_row, pos, mass, n, index, count, b_pos, b_volume, b_index, b_count,
                      h, c_grad, stored, pairs, b_pairs, rest_density, rho, factor):
    """DFSPH's factors row after row through its ``factor_row``."""
    for i in range(n):
        sx, sy, sz, squares = factor_row(pos, mass, i, index, count, b_pos, b_volume, b_index,
                                         b_count, h, c_grad, pairs, b_pairs, rest_density)
        denominator = squared_norm(sx, sy, sz, pos.shape[1]) + squares
        factor[i] = (rho[i] / denominator if denominator > as_type_of(1e-9, h)
                     else as_type_of(0.0, h))


@pytest.mark.parametrize("dim,stored,dtype", [(2, True, "float32"), (2, False, "float64"),
                                              (3, True, "float32"), (3, True, "float64")])
def test_the_factor_lanes_give_the_scalar_bits(monkeypatch, dim, stored, dtype):
    args = list(captured_call(monkeypatch, systems.dfsph, "factors", dim, stored, dtype))
    pos, n, index, count = args[0], args[2], args[3], args[4]
    rows = np.repeat(np.arange(n), count[:n])
    cols = np.concatenate([np.arange(c) for c in count[:n]])
    j = index[rows, cols]
    assert np.any((rows != j) & np.all(pos[rows] == pos[j], axis=1))   # a coincident pair
    passes = DFSPH_PASSES[dim, stored]
    ref = copied(tuple(args))
    reference_factors(passes.factors.row, *ref)
    passes.factors(*args)
    assert np.array_equal(args[-1].view(np.uint8), ref[-1].view(np.uint8))
    assert np.count_nonzero(args[-1][:n]) > n // 2
    if stored:
        assert np.array_equal(args[12][1].view(np.uint8), ref[12][1].view(np.uint8))
        assert np.array_equal(args[13][1].view(np.uint8), ref[13][1].view(np.uint8))


def test_the_factor_lanes_keep_a_nan(monkeypatch):
    args = list(captured_call(monkeypatch, systems.dfsph, "factors", 2, True, "float32"))
    args[0] = args[0].copy()
    args[0][7] = np.nan
    DFSPH_PASSES[2, True].factors(*args)
    start, values = args[12]
    assert np.all(np.isnan(values[start[7]:start[8]]))


def test_the_dfsph_passes_vectorise(monkeypatch):
    """DFSPH's factor pass, and the error and correction passes its two solves iterate, compiled
    afresh hold float32 vector operations (the factor pass a vector square root too)."""
    args = captured_call(monkeypatch, systems.dfsph, "factors", 2, True, "float32")
    passes = DFSPH_PASSES[2, True]
    fresh = fresh_compile(passes.factors.kernel)
    pairs, b_pairs = args[12], args[13]
    fresh(*args[:11], pairs[0], pairs[1], pairs[1].reshape(-1), b_pairs[0], b_pairs[1],
          b_pairs[1].reshape(-1), *args[14:])
    assert vectorised(fresh)
    n, f32 = args[2], np.float32
    scratch = [np.zeros(n, f32) for _ in range(4)]
    vel = np.zeros((n, 2), f32)
    source = fresh_compile(passes.source)
    source(*args[:16], scratch[0], vel, f32(1e-3), 1, f32(1.0), *scratch[1:], args[5][:0], False)
    correct = fresh_compile(passes.correct)
    correct(*args[:16], scratch[1], scratch[2], vel, f32(1e-3))
    for kernel in (source, correct):
        ir = "\n".join(kernel.inspect_llvm().values())
        assert len(re.findall(r"\nvector\.body\d*:", ir)) >= 2   # the fluid and the wall loop
        assert re.search(r"<\d+ x float>", ir)
