"""Game queries (engine/queries.py): sample, surface_height, amount_in.

Against the analytic answer in still DFSPH pools at the accurate preset (2D and 3D), and against
a numpy brute force over every particle (O(N·M)) on the simulation's grid, on a private sort
(before the first step, after removing rows) and with rows added since the last sort.
"""
import math

import numba
import numpy as np
import pytest

from engine import Simulation, queries, scenes
from systems.core import runtime
from systems.core.components import CellGrid, ParticleArray
from systems.core.lattice import lattice_kernel_sum
from systems.core.materials import FluidMaterial
from systems.core.regions import Ball, Box, Circle, Sphere

FRAME = 1.0 / 60.0


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Step on one thread: results are the same on any number (the thread-count test below
    checks the queries' own), and on a busy 2-core machine two spinning OpenMP threads made
    this file's few thousand substeps take minutes instead of seconds."""
    before = runtime.threads()
    runtime.set_threads(1)
    yield
    runtime.set_threads(before)


def still_pool(dim, spacing, frames):
    """A pool 0.3 m (2D) / 0.2 m (3D) deep, stepped ``frames`` frames at the accurate preset."""
    if dim == 2:
        sim = Simulation(dim=2, domain=(1.0, 0.6), spacing=spacing, preset="accurate")
        sim.add_block((0.0, 0.0), (1.0, 0.3))
    else:
        sim = Simulation(dim=3, domain=(0.4, 0.4, 0.32), spacing=spacing, preset="accurate")
        sim.add_block((0.0, 0.0, 0.0), (0.4, 0.2, 0.32))
    for _ in range(frames):
        sim.step(FRAME)
    return sim


@pytest.fixture(scope="module")
def pool2():
    return still_pool(2, 0.02, 40)


@pytest.fixture(scope="module")
def pool3():
    return still_pool(3, 0.04, 20)


# --- the numpy reference --------------------------------------------------------------------
def reference(sim, points):
    """(density, velocity, pressure, wetness) at ``points`` summed over every particle: spiky
    Shepard interpolation with V = m/ρ, and the wetness Σ spacing^dim W_poly6 over the
    particles and their mirror images in the walls within h, clamped, 0 outside the box."""
    pos, m, rho = sim.positions.astype(float), sim.masses.astype(float), sim.densities.astype(float)
    rest = sim.rest_densities
    rho = np.where(rho > 0, rho, rest)
    vol, h, dim = m / rho, sim.h, sim.dim
    lo, hi = sim.domain

    def r2_to(q):
        d = q[:, None, :] - pos[None, :, :]
        return np.sum(d * d, axis=2)

    r2 = r2_to(points)
    w = np.where(r2 < h * h, np.clip(h - np.sqrt(r2), 0, None) ** 3, 0.0)
    s = w @ vol
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(s > 0, (w @ m) / s, 0.0)
        pressure = np.where(s > 0, (w @ (vol * sim.pressures)) / s, 0.0)
        velocity = np.where(s[:, None] > 0, (w * vol) @ sim.velocities / s[:, None], 0.0)
    c6 = 4 / (math.pi * h ** 8) if dim == 2 else 315 / (64 * math.pi * h ** 9)
    # each particle fills its rest-lattice cell: m/ρ0 = spacing^dim / (spacing^dim ΣW_lattice)
    cell = m / rest * sim.spacing ** dim * lattice_kernel_sum(sim.spacing, h, dim)
    wet = np.zeros(len(points))
    for k, q in enumerate(points):
        options = [[q[d]] + ([2 * lo[d] - q[d]] if q[d] - lo[d] < h else [])
                   + ([2 * hi[d] - q[d]] if hi[d] - q[d] < h else []) for d in range(dim)]
        images = np.array(np.meshgrid(*options, indexing="ij")).reshape(dim, -1).T
        t = np.clip(h * h - r2_to(images), 0, None) ** 3
        wet[k] = c6 * np.sum(t * cell)
    inside = np.all((points >= lo) & (points <= hi), axis=1)
    wet = np.where(inside & (s > 0), np.clip(wet, 0, 1), 0.0)
    return density, velocity, pressure, wet


def assert_matches_reference(sim, points):
    got = sim.sample(points)
    density, velocity, pressure, wet = reference(sim, points)
    np.testing.assert_allclose(got.density, density, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got.velocity, velocity, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.pressure, pressure, rtol=1e-12, atol=1e-8)
    np.testing.assert_allclose(got.wetness, wet, rtol=1e-12, atol=1e-12)
    return got


def random_points(sim, count, seed=1):
    lo, hi = sim.domain
    rng = np.random.default_rng(seed)
    return rng.uniform(lo - sim.h, hi + sim.h, (count, sim.dim))


def top_reference(sim, columns):
    """The analytic surface over each column: the top particle centre within one spacing
    horizontally, plus half a spacing."""
    p, s = sim.positions, sim.spacing
    flat = np.delete(p, 1, axis=1)
    out = []
    for c in np.atleast_2d(columns).reshape(len(columns), -1):
        near = np.max(np.abs(flat - c), axis=1) < s
        out.append(p[near, 1].max() + 0.5 * s)
    return np.array(out)


# --- against the analytic answer ------------------------------------------------------------
def at_a_side_wall(sim, xs):
    """Columns within two spacings of a side wall. There the top particle of this settling
    pool bobs up to half a spacing above its neighbours: the top-particle reference jumps
    with it, the smoothed surface does not follow one particle."""
    lo, hi = sim.domain
    return (xs - lo[0] <= 2.0 * sim.spacing) | (hi[0] - xs <= 2.0 * sim.spacing)


def test_surface_height_within_half_a_spacing_2d(pool2):
    xs = np.linspace(0.0, 1.0, 101)
    height = pool2.surface_height(xs)
    error = np.abs(height - top_reference(pool2, xs[:, None])) / pool2.spacing
    wall = at_a_side_wall(pool2, xs)
    # measured over frames 25–70: ≤ 0.29 inside, ≤ 0.61 at a wall (0.17 and 0.56 at frame 40)
    assert error[~wall].max() < 0.5 and error[wall].max() < 1.0, error
    assert isinstance(pool2.surface_height(0.5), float)


def test_surface_height_within_half_a_spacing_3d(pool3):
    columns = np.array(np.meshgrid(np.linspace(0.0, 0.4, 9), np.linspace(0.0, 0.32, 9),
                                   indexing="ij")).reshape(2, -1).T
    height = pool3.surface_height(columns)
    error = np.abs(height - top_reference(pool3, columns)) / pool3.spacing
    assert error.max() < 0.5, error.max()          # measured 0.38
    assert isinstance(pool3.surface_height((0.2, 0.16)), float)


@pytest.mark.parametrize("name", ["pool2", "pool3"])
def test_sample_below_the_surface_reads_rest_density(name, request):
    sim = request.getfixturevalue(name)
    compression = np.mean(np.abs(sim.densities / sim.rest_density - 1.0))
    lo, hi = sim.domain
    depth = sim.positions[:, 1].max() - sim.h - sim.spacing
    rng = np.random.default_rng(2)
    points = rng.uniform(lo, hi, (200, sim.dim))
    points[:, 1] = rng.uniform(0.0, depth, 200)
    error = np.abs(sim.sample(points).density / sim.rest_density - 1.0)
    assert error.max() < compression + 0.01, (error.max(), compression)   # 0.3–0.4 %


def test_wetness_crosses_half_at_the_surface_one_in_the_bulk_zero_in_air(pool2):
    s, h = pool2.spacing, pool2.h
    xs = np.linspace(0.0, 1.0, 51)
    top = top_reference(pool2, xs[:, None])
    wet = lambda y: pool2.sample(np.stack([xs, y], axis=1)).wetness     # noqa: E731
    wall = at_a_side_wall(pool2, xs)        # crossing within ±s/2 inside, ±s at a wall
    assert np.all(wet(top + 0.5 * s)[~wall] < 0.5) and np.all(wet(top - 0.5 * s)[~wall] > 0.5)
    assert np.all(wet(top + s)[wall] < 0.5) and np.all(wet(top - s)[wall] > 0.5)
    assert np.all(wet(np.full(51, 0.15)) > 0.97)                        # the bulk
    assert np.all(wet(np.full(51, 0.002)) > 0.97)                       # just above the floor
    assert np.all(wet(np.full(51, pool2.positions[:, 1].max() + h + 1e-9)) == 0.0)
    walls = pool2.sample([[0.0, 0.1], [1.0, 0.1], [0.001, 0.45], [0.999, 0.45]]).wetness
    assert np.all(walls[:2] > 0.97) and np.all(walls[2:] == 0.0)      # wet and dry at a wall


def test_dry_columns_have_no_surface():
    sim = Simulation(dim=2, domain=(1.0, 0.6), spacing=0.02, preset="accurate")
    sim.add_block((0.0, 0.0), (0.3, 0.2))
    height = sim.surface_height([0.1, 0.6, 0.9])
    assert abs(height[0] - 0.2) < 0.5 * sim.spacing and np.all(np.isnan(height[1:]))
    assert math.isnan(Simulation(dim=2, domain=(1, 1), solver="dfsph").surface_height(0.5))


# --- amount_in ----------------------------------------------------------------------------
def brute_amount(sim, inside):
    """(count, mass, volume): every particle fills one cell of the rest lattice, spacing^dim
    (whatever its material: each one's mass is its ρ0 times the same lattice volume)."""
    m = sim.masses.astype(float)[inside]
    return inside.sum(), m.sum(), inside.sum() * sim.spacing ** sim.dim


@pytest.mark.parametrize("name", ["pool2", "pool3"])
def test_amount_in_counts_the_centres_inside(name, request):
    sim = request.getfixturevalue(name)
    p, dim = sim.positions, sim.dim
    rng = np.random.default_rng(3)
    lo, hi = sim.domain
    for _ in range(20):
        a, b = np.sort(rng.uniform(lo - 0.05, hi + 0.05, (2, dim)), axis=0)
        got = sim.amount_in(Box(a, b))
        inside = np.all((p >= a) & (p <= b), axis=1)
        count, mass, volume = brute_amount(sim, inside)
        assert got.count == count and got.mass == pytest.approx(mass, rel=1e-12, abs=1e-12)
        assert got.volume == pytest.approx(volume, rel=1e-12, abs=1e-15)
        if count:
            mean = (sim.masses[inside, None] * sim.velocities[inside]).sum(0) / mass
            np.testing.assert_allclose(got.velocity, mean, rtol=1e-10, atol=1e-13)
        c, r = rng.uniform(lo, hi), rng.uniform(0.01, 0.3)
        ball = (Circle if dim == 2 else Sphere)(c, r)
        assert sim.amount_in(ball).count == np.sum(np.sum((p - c) ** 2, axis=1) <= r * r)
    every = sim.amount_in(Box(lo, hi))            # a lattice cell per particle: the block's volume
    assert every.count == sim.count and every.volume == pytest.approx(
        sim.count * sim.spacing ** dim, rel=1e-12)
    empty = sim.amount_in(Ball(hi - 0.01, 0.005))
    assert empty.count == 0 and empty.mass == 0.0 and np.all(empty.velocity == 0.0)


def test_amount_in_a_box_at_particle_centres_is_inclusive(pool2):
    p = pool2.positions[17]
    assert pool2.amount_in(Box(p, p)).count >= 1


# --- against the brute force, on each grid path --------------------------------------------
@pytest.mark.parametrize("name", ["pool2", "pool3"])
def test_sample_matches_the_brute_force_on_the_grid(name, request):
    sim = request.getfixturevalue(name)
    assert 0 <= sim.component(CellGrid).sorted_rows == sim.count
    got = assert_matches_reference(sim, random_points(sim, 300))
    assert np.any(got.wetness == 0) and np.any(got.wetness == 1) and np.any(got.density > 0)


@pytest.mark.parametrize("solver", ["wcsph", "dfsph", "pbf"])
def test_fast_water_matches_the_brute_force(solver):
    """A dam break's surge (4 m/s): particles drift across cells between sorts, and PBF sorts
    the grid on its predicted positions without reordering the rows."""
    sim = scenes.dam_break(spacing=0.05, solver=solver)
    for _ in range(16):
        sim.step(FRAME)
    assert np.abs(sim.velocities).max() > 3.5
    # points 0.8–1 h from particles: where a particle that crossed a cell since the sort is
    # missed by a scan that trusts the sort
    rng = np.random.default_rng(4)
    offset = rng.normal(size=(sim.count, 2))
    offset *= rng.uniform(0.8, 1.0, (sim.count, 1)) * sim.h / np.linalg.norm(offset, axis=1)[:, None]
    assert_matches_reference(sim, np.vstack([sim.positions + offset, random_points(sim, 300)]))
    p = sim.positions
    for k in range(0, sim.count, 7):          # boxes and circles with edges at particles
        lo, hi = p[k] - rng.uniform(0, 0.3, 2), p[k] + [0.0, 0.2]
        inside = np.all((p >= lo) & (p <= hi), axis=1)
        assert sim.amount_in(Box(lo, hi)).count == inside.sum()
        r = float(np.linalg.norm(p[k] - p[k - 1]))
        assert sim.amount_in(Circle(p[k - 1], r)).count == np.sum(
            np.sum((p - p[k - 1]) ** 2, axis=1) <= r * r)


def test_sample_matches_the_brute_force_before_the_first_step_and_after_removing():
    sim = Simulation(dim=2, domain=(0.6, 0.5), spacing=0.02, solver="dfsph")
    sim.add_block((0.0, 0.0), (0.6, 0.2))
    assert sim.component(CellGrid).sorted_rows < 0
    points = random_points(sim, 200)
    assert_matches_reference(sim, points)          # densities not computed yet: ρ0
    sim.step(FRAME)
    on_grid = sim.sample(points)
    grid = sim.component(CellGrid)
    grid.sorted_rows = -1                          # the same state through a private sort
    try:
        private = sim.sample(points)
    finally:
        grid.sorted_rows = sim.count
    for a, b in zip((on_grid.density, on_grid.velocity, on_grid.pressure, on_grid.wetness),
                    (private.density, private.velocity, private.pressure, private.wetness)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert sim.remove_particles(lambda p: p[:, 0] < 0.1) > 0
    assert sim.component(CellGrid).sorted_rows < 0
    assert_matches_reference(sim, points)
    cached = queries._PRIVATE[sim.component(CellGrid)]
    sim.surface_height(0.3)
    assert queries._PRIVATE[sim.component(CellGrid)] is cached        # sorted once
    box = Box((0.05, 0.0), (0.4, 0.1))
    p = sim.positions
    assert sim.amount_in(box).count == np.sum(np.all((p >= box.lo) & (p <= box.hi), axis=1))
    sim.add_particles([[0.02, 0.05], [0.04, 0.05]])      # the cached private sort is stale now
    assert_matches_reference(sim, points)
    assert queries._PRIVATE[sim.component(CellGrid)] is not cached
    assert sim.amount_in(box).count == np.sum(np.all((sim.positions >= box.lo) &
                                                     (sim.positions <= box.hi), axis=1))


def test_rows_added_since_the_last_sort_are_found():
    sim = Simulation(dim=2, domain=(0.6, 0.5), spacing=0.02, solver="dfsph")
    sim.add_block((0.0, 0.0), (0.6, 0.2))
    sim.step(FRAME)
    sim.add_particles([[0.3, 0.4], [0.31, 0.41]])
    assert sim.component(CellGrid).sorted_rows == sim.count - 2
    got = assert_matches_reference(sim, np.array([[0.3, 0.4], [0.5, 0.45]]))
    assert got.density[0] > 0 and got.density[1] == 0
    assert sim.amount_in(Circle((0.3, 0.4), 0.02)).count == 2
    assert sim.surface_height(0.3) > 0.35


def test_float32_and_several_materials_match_the_brute_force():
    sim = Simulation(dim=2, domain=(0.6, 0.5), spacing=0.02, solver="dfsph", dtype="float32",
                     viscosity=False)
    sim.add_block((0.0, 0.0), (0.3, 0.2))
    sim.add_block((0.3, 0.0), (0.6, 0.2), material=FluidMaterial("oil", rest_density=800.0))
    for _ in range(3):
        sim.step(FRAME)
    assert sim.positions.dtype == np.float32
    assert_matches_reference(sim, random_points(sim, 200))
    got = sim.amount_in(Box((0.0, 0.0), (0.6, 0.5)))
    assert got.count == sim.count and got.volume == pytest.approx(0.6 * 0.2, rel=1e-6)
    assert got.mass == pytest.approx(float(np.sum(sim.masses.astype(float))), rel=1e-12)
    for x0, k in ((0.0, 0), (0.35, 1)):                      # away from the interface
        # each material's particle mass over the lattice cell it fills (its ρ0 × 1/(ΣW s²))
        rest = sim.mass_of(k) / sim.spacing ** 2
        half = sim.amount_in(Box((x0, 0.0), (x0 + 0.25, 0.2)))
        assert half.mass / half.volume == pytest.approx(rest, rel=1e-6)


# --- nothing changes ------------------------------------------------------------------------
def state(sim):
    arrays = [c.data.copy() for c in sim.components if isinstance(c, ParticleArray)]
    grid = sim.component(CellGrid)
    return arrays + [grid.start.copy(), grid.order.copy(), grid.scratch_cell.copy(),
                     grid.fill.copy(), np.array([grid.sorted_rows])]


def test_queries_change_no_state():
    def build():
        sim = Simulation(dim=2, domain=(0.6, 0.5), spacing=0.02, preset="accurate")
        sim.add_block((0.0, 0.0), (0.4, 0.3))
        return sim
    queried, plain = build(), build()
    for sim in (queried, plain):
        sim.step(FRAME)
    before = state(queried)
    points = random_points(queried, 100)
    queried.sample(points)
    queried.surface_height(np.linspace(0, 0.6, 30))
    queried.amount_in(Box((0.1, 0.0), (0.3, 0.2)))
    for a, b in zip(before, state(queried)):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for sim in (queried, plain):
        sim.step(FRAME)
    for a, b in zip(state(queried), state(plain)):
        assert np.array_equal(a, b)


def test_queries_are_the_same_whatever_the_thread_count(pool2):
    points = random_points(pool2, 200)
    box = Box((0.1, 0.0), (0.9, 0.25))
    one = pool2.sample(points), pool2.surface_height(points[:, 0]), pool2.amount_in(box)
    runtime.set_threads(numba.config.NUMBA_NUM_THREADS)
    try:
        many = pool2.sample(points), pool2.surface_height(points[:, 0]), pool2.amount_in(box)
    finally:
        runtime.set_threads(1)
    assert np.array_equal(one[0].density, many[0].density)
    assert np.array_equal(one[0].wetness, many[0].wetness)
    assert np.array_equal(one[1], many[1], equal_nan=True)
    assert one[2].volume == many[2].volume and np.array_equal(one[2].velocity, many[2].velocity)


# --- bad input ------------------------------------------------------------------------------
def test_bad_input_is_refused_naming_the_argument(pool2):
    with pytest.raises(ValueError, match="points"):
        pool2.sample([[0.1, float("nan")]])
    with pytest.raises(ValueError, match="points"):
        pool2.sample([0.1, 0.2])
    with pytest.raises(ValueError, match="points"):
        pool2.sample(np.zeros((3, 3)))
    with pytest.raises(TypeError, match="points"):
        pool2.sample([["a", "b"]])
    with pytest.raises(ValueError, match="x"):
        pool2.surface_height([0.1, float("inf")])
    with pytest.raises(ValueError, match="x"):
        pool2.surface_height(np.zeros((2, 2)))
    with pytest.raises(TypeError, match="x"):
        pool2.surface_height("0.5")
    with pytest.raises(TypeError, match="region"):
        pool2.amount_in((0.0, 0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="region"):
        pool2.amount_in(Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)))
    with pytest.raises(ValueError, match="region"):
        pool2.amount_in(Circle((0.5, 0.5), -1.0))
    assert pool2.sample(np.zeros((0, 2))).density.shape == (0,)


def test_bad_columns_in_3d_are_refused(pool3):
    with pytest.raises(ValueError, match="x"):
        pool3.surface_height(0.2)
    with pytest.raises(ValueError, match="x"):
        pool3.surface_height(np.zeros((4, 3)))

