"""Surface tension (systems/surface_tension.py, Brackbill et al. 1992's continuum surface force
on wide lists): the force on a lattice disc or sphere is the Laplace pressure, the 2D drop
rings at Lamb's period, a square of water pulls itself into a disc, drops stay sane in 2D and
3D with every solver, bad parameters are refused, σ = 0 is no force."""
import math

import numba
import numpy as np
import pytest

import systems.surface_tension as st
from engine import Simulation, runtime
from systems.core.components import Acceleration
from demo.bench_drops import lattice_ball, measured_period, oscillating_drop
from engine.schedule import SOLVERS


def outline_spread(points, bins=24):
    """(max − min)/mean over angular bins of the outermost radius: 0.32 for a lattice
    square, 0.03 for a lattice disc of 400 particles."""
    q = points - points.mean(0)
    r = np.linalg.norm(q, axis=1)
    b = ((np.arctan2(q[:, 1], q[:, 0]) + math.pi) / (2 * math.pi) * bins).astype(int) % bins
    outer = np.array([r[b == k].max() for k in range(bins)])
    return (outer.max() - outer.min()) / outer.mean()


def test_half_the_colour_jump_lies_on_the_fluid_side():
    """δ = C|∇c| must integrate to 1 across a surface (so the force is σκ per unit area):
    summed over every layer of a flat lattice, Δx Σ|∇c| is ½ (the colour falls from 1 to about
    ½ at the last particle), in 2D and 3D, so the δ scale C the force uses makes Δx Σ δ = 1.
    On that lattice the first two layers get surface normals and the third (|∇c| under a tenth
    of the first's) does not."""
    for dim in (2, 3):
        layers = st.flat_surface(0.01, 0.04, dim)
        assert 0.01 * layers.sum() == pytest.approx(0.5, rel=0.02)
        assert st.DELTA_SCALE * 0.01 * layers.sum() == pytest.approx(1.0, rel=0.02)
        assert layers[0] > layers[1] > layers[2] and layers[-1] < 1e-9
        assert st.RAMP[0] * layers[0] < layers[1] and layers[2] < st.RAMP[0] * layers[0]


def test_delta_integrates_to_one_across_a_simulated_flat_surface():
    """The same on the engine's own colour gradient: a slab 20 spacings thick, no gravity,
    one pass of the surface-tension system; down a column through the middle of the slab's top
    half, Δx Σ C|∇c| (C from the body's SurfaceTension component) is 1 within 2 %, and |∇c|
    is the flat lattice's layer by layer."""
    spacing = 0.01
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=spacing, solver="dfsph",
                     gravity=(0.0, 0.0), viscosity=False)
    sim.add_block((0.2, 0.4), (0.8, 0.6))
    sim.add_effect("surface_tension", sigma=1.0)
    sim.tick("neighbour_grid")
    sim.tick("surface_tension")
    x = sim.positions
    gradient = np.linalg.norm(sim.component(st.ColourGradient).data[:sim.count], axis=1)
    column = (np.abs(x[:, 0] - 0.505) < 0.25 * spacing) & (x[:, 1] > 0.5)
    assert column.sum() == 10
    delta = sim.component(st.SurfaceTension).delta_scale * gradient[column]
    assert spacing * delta.sum() == pytest.approx(1.0, rel=0.02)
    top_down = gradient[column][np.argsort(-x[column, 1])]
    layers = st.flat_surface(spacing, 2 * sim.h, 2)
    np.testing.assert_allclose(top_down[:len(layers)], layers, rtol=1e-6, atol=1e-9 * layers[0])


@pytest.mark.parametrize("dim, spacing, R, low", [(2, 0.01, 0.1, 0.95), (2, 0.005, 0.1, 0.95),
                                                  (3, 0.02, 0.16, 0.9)])
def test_the_force_on_a_lattice_ball_is_the_laplace_pressure(dim, spacing, R, low):
    """Summed over the surface band, the inward force is σκ times the area: 2πσ on a disc (κ =
    1/R), 8πσR on a sphere (κ = 2/R). Measured: 0.976 and 1.013 (2D), 0.950 (3D). Nothing
    acts inside, and the net force is 0 to rounding (CSF's own, 1–2 % of the total, is taken
    off the surface particles)."""
    sigma = 10.0
    sim = Simulation(dim=dim, domain=(1.0,) * dim, spacing=spacing, solver="dfsph",
                     gravity=(0.0,) * dim, viscosity=False)
    sim.add_particles(lattice_ball(R, spacing, dim))
    sim.add_effect("surface_tension", sigma=sigma)
    sim.tick("neighbour_grid")
    sim.tick("surface_tension")
    a = sim.component(Acceleration).data[:sim.count]
    q = sim.positions - 0.5
    r = np.linalg.norm(q, axis=1)
    volume = sim.count * spacing ** dim
    radius = math.sqrt(volume / math.pi) if dim == 2 else (3 * volume / (4 * math.pi)) ** (1 / 3)
    inward = -np.sum(sim.particle_mass * np.sum(a * q, axis=1) / r)
    exact = 2 * math.pi * sigma if dim == 2 else 8 * math.pi * sigma * radius
    assert low * exact < inward < 1.05 * exact
    assert np.all(a[r < R - 2 * sim.h] == 0.0)
    assert np.abs(np.sum(sim.particle_mass * a, axis=0)).max() < 1e-9 * inward


def test_the_step_is_capped_at_brackbills_capillary_limit():
    """dt ≤ √(ρ Δx³/(2πσ)): no limit in practice for water's σ at game spacings."""
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.01, solver="dfsph")
    sim.add_effect("surface_tension", sigma=0.0728)
    assert sim.max_dt == pytest.approx(1 / 120)
    strong = Simulation(dim=3, domain=(1.0,) * 3, spacing=0.01, solver="dfsph")
    strong.add_effect("surface_tension", sigma=1000.0)
    assert strong.max_dt == pytest.approx(math.sqrt(1000 * 0.01 ** 3 / (2 * math.pi * 1000.0)))


def test_a_square_pulls_itself_into_a_disc_and_keeps_its_area():
    """A 0.2 m square (400 particles, no gravity, σ = 30 N/m) becomes a disc of radius s/√π: its
    outline's spread falls from 0.32 to that of a lattice disc of as many particles (0.03;
    measured 0.10 after 0.75 s, 0.05 after 1.5 s), its area (from the radius of gyration, R =
    √2 r_g for a disc) within 1 % of the square's."""
    L = 0.2
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.01, solver="dfsph", gravity=(0.0, 0.0),
                     viscosity=False)
    sim.add_block((0.5 - L / 2, 0.5 - L / 2), (0.5 + L / 2, 0.5 + L / 2))
    start = outline_spread(sim.positions)
    assert start == pytest.approx(0.32, abs=0.01)
    sim.add_effect("surface_tension", sigma=30.0)
    for _ in range(90):
        sim.step(1 / 60)
    x = sim.positions
    assert np.all(np.isfinite(x))
    assert outline_spread(x) < 0.08
    radius = math.sqrt(2.0 * np.mean(np.sum((x - x.mean(0)) ** 2, axis=1)))
    assert math.pi * radius ** 2 == pytest.approx(L * L, rel=0.01)


@pytest.mark.parametrize("solver, spacing", [("dfsph", 0.01), ("dfsph", 0.005), ("wcsph", 0.01),
                                             ("pbf", 0.01)])
def test_drop_oscillation_period_matches_lamb_within_10_percent(solver, spacing):
    """Lamb's 2π√(ρR³/(6σ)) for a 0.1 m drop at σ = 10 N/m; the drop stays round (no particle
    beyond 1.1 R) and at rest density. Measured: 0.948 and 0.952 (DFSPH at 1 cm and 5 mm),
    0.963 (WCSPH), 0.979 (PBF without its tensile correction, an attraction of its own)."""
    times, signal, T0, sim = oscillating_drop(spacing=spacing, solver=solver, periods=2.5)
    assert measured_period(times, signal) == pytest.approx(T0, rel=0.10)
    q = sim.positions - sim.positions.mean(0)
    assert np.linalg.norm(q, axis=1).max() < 1.1 * 0.1
    assert np.mean(sim.densities) == pytest.approx(1000.0, rel=0.02)


@pytest.mark.parametrize("solver", sorted(SOLVERS))
@pytest.mark.parametrize("dim", [2, 3])
def test_a_falling_blob_with_surface_tension_stays_sane(dim, solver):
    """Every solver, 2D and 3D: a blob falls onto the floor with strong surface tension;
    always finite, inside the box, slower than three times a fall from the top."""
    if dim == 2:
        sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.04, solver=solver)
        sim.add_block((0.3, 0.4), (0.6, 0.7))
    else:
        sim = Simulation(dim=3, domain=(0.6, 0.6, 0.6), spacing=0.06, solver=solver)
        sim.add_block((0.18, 0.24, 0.18), (0.42, 0.48, 0.42))
    sim.add_effect("surface_tension", sigma=20.0)
    n = sim.count
    lo, hi = sim.domain
    bound = 3.0 * math.sqrt(2 * 9.81 * float(hi[1]))
    for _ in range(30 if solver != "wcsph" else 12):
        sim.step(1 / 60)
        x, v = sim.positions, sim.velocities
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(v))
        assert np.all((x >= lo) & (x <= hi))
        assert np.linalg.norm(v, axis=1).max() < bound
    assert sim.count == n


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "strong", None, True, [1.0]])
def test_bad_sigma_is_refused_by_name(bad):
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, solver="dfsph")
    with pytest.raises(ValueError, match="sigma"):
        sim.add_effect("surface_tension", sigma=bad)
    assert sim.effects == [] or "surface_tension" not in sim.effects


def test_unknown_or_missing_parameters_are_refused():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, solver="dfsph")
    with pytest.raises(TypeError, match="strength"):
        sim.add_effect("surface_tension", sigma=1.0, strength=2.0)
    with pytest.raises(TypeError, match="sigma"):
        sim.add_effect("surface_tension")


def test_zero_sigma_is_no_force_and_an_absent_effect_costs_nothing():
    def run(sigma):
        sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.04, solver="dfsph")
        sim.add_block((0.2, 0.2), (0.6, 0.6))
        if sigma is not None:
            sim.add_effect("surface_tension", sigma=sigma)
        for _ in range(5):
            sim.step(1 / 60)
        return sim
    none, zero, some = run(None), run(0.0), run(5.0)
    assert np.array_equal(none.positions, zero.positions)
    assert not np.array_equal(none.positions, some.positions)
    assert "surface_tension" not in none.timings and "surface_tension" in some.timings


def test_the_same_whatever_the_thread_count_and_no_recompile_between_scenes():
    def run(threads):
        runtime.set_threads(threads)
        sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.02, solver="pbf", gravity=(0.0, 0.0))
        sim.add_particles(lattice_ball(0.1, 0.02, 2, 0.5))
        sim.add_effect("surface_tension", sigma=5.0)
        for _ in range(5):
            sim.step(1 / 60)
        return sim.positions
    previous = runtime.threads()
    try:
        one = run(1)
        compiled = len(st.surface_normals.signatures), len(st.curvature_force.signatures)
        two = run(min(2, numba.config.NUMBA_NUM_THREADS))
    finally:
        runtime.set_threads(previous)
    assert np.array_equal(one, two)
    assert (len(st.surface_normals.signatures), len(st.curvature_force.signatures)) == compiled
