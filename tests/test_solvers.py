"""Every pressure solver (each key of engine.schedule.SOLVERS, so a solver added later is
tested too): a still pool stays at rest with hydrostatic pressure, a dam break stays behind
Ritter's bound, and switching solver changes nothing else. DFSPH and PBF specifics below."""
import math

import numpy as np
import pytest

from engine import Simulation, measures, scenes
from systems.core.components import BoundaryParticles
from systems.core.kernels import constants
from engine.reference import dam_break_time_scale, ritter_front_bound
from engine.schedule import SOLVERS

ALL = sorted(SOLVERS)
# how close each solver's still-pool pressure is to ρ0·g·depth (band means); a solver added
# later is held to 10 %
HYDROSTATIC_TOLERANCE = {"wcsph": 0.05, "dfsph": 0.1, "pbf": 0.15}


@pytest.mark.parametrize("solver", ALL)
def test_a_still_pool_stays_at_rest_with_hydrostatic_pressure(solver):
    depth = 0.8
    sim = scenes.pool_at_rest(width=1.0, depth=depth, spacing=0.05, solver=solver)
    for _ in range(180):
        sim.step(1 / 60)
    start = sim.positions[np.argsort(sim.ids)]
    com0 = start.mean(axis=0)
    bands = [(0.2, 0.4), (0.4, 0.55), (0.55, 0.7)]    # clear of surface and floor layers
    ratios = np.zeros(len(bands))
    fastest = 0.0
    for _ in range(60):
        sim.step(1 / 60)
        fastest = max(fastest, float(np.abs(sim.velocities).max()))
        d = depth - sim.positions[:, 1]
        for k, (a, b) in enumerate(bands):
            inside = (d > a * depth) & (d < b * depth)
            ratios[k] += sim.pressures[inside].mean() / (1000.0 * 9.81 * d[inside].mean()) / 60
    end = sim.positions[np.argsort(sim.ids)]
    np.testing.assert_allclose(ratios, 1.0, atol=HYDROSTATIC_TOLERANCE.get(solver, 0.1))
    assert fastest < 0.2                                   # at rest: no splashing
    assert np.abs(end.mean(axis=0) - com0).max() < 0.005   # no creeping of the body
    assert np.ptp(end[end[:, 1] > end[:, 1].max() - 0.05, 1]) < 0.1   # surface stays flat


@pytest.mark.parametrize("solver", ALL)
def test_dam_break_front_stays_behind_ritters_bound(solver):
    sim = scenes.dam_break(spacing=0.05, column_width=0.5, column_height=1.0, tank_width=2.0,
                           tank_height=1.5, solver=solver)
    scale = dam_break_time_scale(0.5)
    while sim.time < 1.0 - 1e-9:
        sim.step(1 / 60)
        p = sim.positions
        assert np.all(np.isfinite(p))
        assert p[:, 0].max() / 0.5 <= ritter_front_bound(sim.time * scale)
    assert measures.surge_front(sim, 0.5) > 2.0


@pytest.mark.parametrize("solver", ALL)
def test_switching_solver_changes_nothing_else(solver):
    """Same particles, materials and walls; the only difference in the state is WCSPH's
    hydrostatic start, which compresses the column's rows (by under a tenth of a spacing)."""
    base = scenes.dam_break(spacing=0.1, solver="wcsph")
    other = scenes.dam_break(spacing=0.1, solver=solver)
    for name in ("velocities", "masses", "ids"):
        np.testing.assert_array_equal(getattr(base, name), getattr(other, name))
    np.testing.assert_array_equal(base.positions[:, 0], other.positions[:, 0])
    np.testing.assert_allclose(base.positions, other.positions, atol=0.1 * base.spacing)
    assert (base.h, base.spacing, base.rest_density, base.material) == \
           (other.h, other.spacing, other.rest_density, other.material)
    np.testing.assert_array_equal(base.gravity, other.gravity)
    settings = type(other.solver_settings)
    kinds = lambda sim: {type(c) for c in sim.components} - {type(sim.solver_settings)}  # noqa: E731
    own = {type(a) for a in getattr(settings, "particle_arrays", lambda d: [])(2)}
    assert kinds(other) - kinds(base) <= {__import__("systems.xsph").xsph.XSPH} | own
    assert settings.__name__.lower() == solver


@pytest.mark.parametrize("tolerance", [1.0, 0.1])
def test_dfsph_keeps_the_mean_density_error_within_its_tolerance_in_a_dam_break(tolerance):
    sim = scenes.dam_break(spacing=0.05, solver="dfsph",
                           solver_options=dict(tolerance=tolerance, max_iterations=200))
    worst = 0.0
    while sim.time < 1.0 - 1e-9:
        sim.step(1 / 60)
        s = sim.solver_settings
        assert s.iterations < s.max_iterations
        assert s.density_error_pct <= tolerance
        worst = max(worst, measures.compression_pct(measures.densities_now(sim), 1000.0)[0])
    # measured again from the positions reached (not the solver's linear prediction): within
    # the tolerance plus the prediction's second-order error
    assert worst <= tolerance + 0.15


def test_pbf_is_stable_at_game_frames_with_its_default_substeps():
    sim = scenes.dam_break(spacing=0.05, solver="pbf")
    assert sim.last_step.substeps == 0
    while sim.time < 3.0 - 1e-9:
        info = sim.step(1 / 60)
        assert info.substeps <= 8 and not info.slow_motion
        p = sim.positions
        assert np.all(np.isfinite(p)) and np.all(np.abs(sim.velocities) < 30.0)
    assert measures.compression_pct(measures.densities_now(sim), 1000.0)[0] < 3.0


def test_pbf_softens_when_the_substep_shrinks_and_forgets_it_over_its_memory():
    from systems.pbf import PBF
    s = PBF(stiffness_memory=0.2)
    assert [s.stiffness_ratio(dt) for dt in (0.01, 0.01, 0.02)] == [1.0, 1.0, 1.0]
    assert s.stiffness_ratio(0.005) == pytest.approx(16.0 * math.exp(-0.005 / 0.2) ** 2)
    ratios = [s.stiffness_ratio(0.005) for _ in range(200)]      # 1 s at the short substep
    assert all(a > b for a, b in zip(ratios, ratios[1:] + [0.0]) if a > 1.0)
    assert ratios[-1] == 1.0                                      # back to full stiffness
    off = PBF(stiffness_memory=0.0)
    assert [off.stiffness_ratio(dt) for dt in (0.02, 0.005)] == [1.0, 1.0]


def test_pbf_stiffness_dt_softens_the_whole_denominator_and_never_stiffens():
    from systems.pbf import PBF
    s = PBF(relaxation=0.15, stiffness_dt=0.01, stiffness_scale=2.0)
    assert s.epsilon(0.01) == pytest.approx(0.3) and s.epsilon(0.02) == pytest.approx(0.3)
    # (D0 + ε) × (0.01 / 0.005)²: four times the whole denominator, not four times ε
    assert s.epsilon(0.005) == pytest.approx(2.0 * (1.15 * 4.0 - 1.0))
    memory, twin = (PBF(relaxation=0.15, stiffness_scale=2.0) for _ in range(2))
    assert memory.epsilon(0.01) == pytest.approx(0.3)
    twin.stiffness_ratio(0.01)
    assert memory.epsilon(0.005) == pytest.approx(0.3 * twin.stiffness_ratio(0.005))
    with pytest.raises(ValueError, match="stiffness_dt"):
        Simulation(solver="pbf", solver_options=dict(stiffness_dt=-0.01))


@pytest.mark.parametrize("stiffness_dt", [1 / 120, 0.0])
def test_pbf_with_stiffness_dt_keeps_a_still_pools_surface_when_its_substeps_shorten(stiffness_dt):
    """``python -m demo.frame_rate_drop``'s basin (fast preset, 2 cm), calmed at 60 fps (2
    substeps of 1/120 s a frame), then run at 50 fps (3 of 1/150 s) as a game whose frame rate
    drops does, and at 60 again. PBF's compression at rest goes as dt² at fixed iterations:
    without ``stiffness_dt`` the water expands and its surface rises by a tenth of a spacing
    and more; with it the surface holds within a 20th, both ways."""
    from demo.frame_rate_drop import SPACING, run
    _, (drop, _, substeps), (back, _, _) = run(stiffness_dt, 50.0, 0.5, calm=2.0)
    assert substeps == 3
    if stiffness_dt > 0.0:
        assert max(drop, back) < 0.05 * SPACING
    else:
        assert drop > 0.1 * SPACING


def test_pbf_chebyshev_weights_follow_wang_2015_and_one_is_plain_jacobi():
    from systems.pbf import PBF
    s = PBF(chebyshev=0.8)
    omegas = [s.chebyshev_omega(k) for k in range(4)]
    w2 = 2.0 / (2.0 - 0.64)
    w3 = 4.0 / (4.0 - 0.64 * w2)
    assert omegas == pytest.approx([1.0, w2, w3, 4.0 / (4.0 - 0.64 * w3)], rel=1e-14)
    assert [PBF().chebyshev_omega(k) for k in range(4)] == [1.0] * 4
    for value in (1.0, -0.1):
        with pytest.raises(ValueError, match="chebyshev"):
            Simulation(solver="pbf", solver_options=dict(chebyshev=value))


def test_pbf_chebyshev_leaves_the_stirred_pool_less_compressed_at_the_same_iterations():
    """The fast preset's reason for Chebyshev (engine/presets.py): 3 iterations at ρ = 0.8
    hold the stirred pool below 4 plain ones' compression, 3 plain ones well above it."""
    def compression(**options):
        sim = scenes.pool(particles=2000, solver_options=dict(options, relaxation=0.15))
        errors = []
        for k in range(90):
            sim.step(1 / 60)
            assert np.all(np.abs(sim.velocities) < 5.0)        # the stirrer sweeps at 2 m/s
            if k >= 30 and k % 10 == 0:
                errors.append(measures.compression_pct(measures.densities_now(sim), 1000.0)[0])
        return np.mean(errors)
    chebyshev = compression(iterations=3, chebyshev=0.8)
    assert chebyshev < compression(iterations=4, chebyshev=0.0)
    assert chebyshev < 0.8 * compression(iterations=3, chebyshev=0.0)


def test_dfsph_warm_start_saves_density_iterations_and_its_share_is_checked():
    def iterations(**options):
        sim = scenes.dam_break(particles=500, solver="dfsph", solver_options=options)
        total = 0
        for _ in range(6):
            sim.step(1 / 60)
            total += sim.solver_settings.iterations
        return total
    assert iterations(warm_start=0.5) < iterations(warm_start=0.0)
    for value in (-0.1, 1.5):
        with pytest.raises(ValueError, match="warm_start"):
            Simulation(solver="dfsph", solver_options=dict(warm_start=value))
    with pytest.raises(ValueError, match="min_iterations"):
        Simulation(solver="dfsph", solver_options=dict(min_iterations=-1))


def brute_force_density(sim):
    pos, m = sim.positions, sim.masses
    k = constants(sim.h, sim.dim)
    b = sim.component(BoundaryParticles)

    def spiky(a, c, w):
        r = np.sqrt(((a[:, None, :] - c[None, :, :]) ** 2).sum(-1))
        return (np.clip(sim.h - r, 0, None) ** 3 * w[None, :]).sum(1) * k.spiky

    return spiky(pos, pos, m) + sim.rest_density * spiky(pos, b.position, b.volume)


@pytest.mark.parametrize("solver", ALL)
def test_density_error_measure_matches_a_direct_recomputation(solver):
    sim = scenes.dam_break(spacing=0.05, solver=solver)
    for _ in range(20):
        sim.step(1 / 60)
    before = sim.positions.copy()
    rho = measures.densities_now(sim)
    np.testing.assert_array_equal(sim.positions, before)            # measuring moves nothing
    np.testing.assert_allclose(rho, brute_force_density(sim), rtol=1e-10)
    mean, most = measures.compression_pct(rho, 1000.0)
    over = np.maximum(brute_force_density(sim) / 1000.0 - 1.0, 0.0)
    assert mean == pytest.approx(100 * over.mean()) and most == pytest.approx(100 * over.max())


@pytest.mark.parametrize("preset, max_dt", [("fast", 1 / 120), ("balanced", 1 / 120),
                                            ("accurate", 1 / 240)])
def test_each_preset_keeps_its_substeps_within_its_max_dt(preset, max_dt):
    """engine/presets.py's "substeps ≤ 1/120 s" (fast, balanced) and "≤ 1/240 s" (accurate):
    a shallow still pool, whose CFL step is longer than either, takes 1/60 s ÷ max_dt
    substeps a frame, exactly: 2 and 4 (1/60 ÷ 1/240 rounds to just over 4, not a fifth)."""
    sim = scenes.pool_at_rest(width=0.5, depth=0.2, spacing=0.05, preset=preset)
    for _ in range(5):
        info = sim.step(1 / 60)
        assert info.substeps == round(1 / 60 / max_dt) and not info.slow_motion
        assert info.simulated == pytest.approx(1 / 60, rel=1e-12)


def test_the_fast_preset_takes_two_substeps_a_frame_in_the_game_pool():
    """engine/presets.py: the stirred game pool (5 cm spacing, here 2,010 particles: the
    flow, and so the step, does not depend on the width) takes 2 substeps every 1/60 s frame,
    each max_dt = 1/120 s, and never runs in slow motion."""
    sim = scenes.pool(particles=2000)
    assert sim.solver == "pbf"
    for _ in range(30):
        info = sim.step(1 / 60)
        assert info.substeps == 2 and not info.slow_motion


def test_the_fast_preset_takes_at_most_4_substeps_a_frame_then_slow_motion():
    """engine/presets.py: a dam break at 2 cm (a 0.5 × 1 m column, 1,250 particles) starts at
    2 substeps a frame; once its surge outruns 4 CFL steps a frame (|v| > 4 × 0.5 h × 60/s =
    4.8 m/s, from the 24th frame) each frame takes 4 and simulates less than the frame."""
    sim = scenes.dam_break(spacing=0.02, column_width=0.5, column_height=1.0, tank_width=2.0,
                           tank_height=1.5, preset="fast")
    counts, slow = [], []
    for _ in range(30):
        info = sim.step(1 / 60)
        counts.append(info.substeps)
        slow.append(info.slow_motion)
        assert info.substeps <= 4
        assert info.slow_motion == (info.simulated < 1 / 60 * (1 - 1e-12))
        assert not info.slow_motion or info.substeps == 4
    assert counts[0] == 2 and any(slow)


def test_the_dfsph_presets_hold_their_density_tolerance_and_accurate_is_the_tighter():
    """balanced (1 %, substeps ≤ 1/120 s) and accurate (0.1 %, CFL 0.2, ≤ 1/240 s) in a dam
    break: the solver's error after every frame within the preset's tolerance, the error
    measured from the positions reached within it plus the prediction's second-order error
    (as above), accurate's worst under half of balanced's, every frame simulated in full."""
    worst = {}
    for preset, tolerance, max_dt in [("balanced", 1.0, 1 / 120), ("accurate", 0.1, 1 / 240)]:
        sim = scenes.dam_break(spacing=0.05, preset=preset)
        worst[preset] = 0.0
        while sim.time < 0.5 - 1e-9:
            info = sim.step(1 / 60)
            assert not info.slow_motion and info.substeps >= round(1 / 60 / max_dt)
            assert sim.solver_settings.density_error_pct <= tolerance
            error = measures.compression_pct(measures.densities_now(sim), 1000.0)[0]
            worst[preset] = max(worst[preset], error)
        assert worst[preset] <= tolerance + 0.15
    assert worst["accurate"] < 0.5 * worst["balanced"]


def test_any_knob_given_overrides_the_preset():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, preset="accurate", cfl=0.3,
                     solver_options=dict(tolerance=0.5))
    assert sim.cfl == 0.3 and sim.solver_settings.tolerance == 0.5
    assert sim.solver_settings.divergence_tolerance == 0.1           # the rest of the preset
    with pytest.raises(ValueError, match="preset"):
        Simulation(preset="ludicrous")
    with pytest.raises(ValueError, match="dfsph option"):
        Simulation(solver="dfsph", solver_options=dict(iterations=3))
    with pytest.raises(ValueError, match="wcsph takes no solver_options"):
        Simulation(solver_options=dict(tolerance=1.0), solver="wcsph")
