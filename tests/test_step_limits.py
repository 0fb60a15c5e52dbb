"""The step limit (engine.schedule.substep_limit), term by term: for each term a scene in which
it is the smallest, and the substeps the schedule then takes are that term — CFL, force,
explicit viscosity, the capillary limit, ``max_dt`` and a stirrer's. Each case runs one frame
much longer than its substeps with a small ``max_substeps`` (slow motion), so every substep is
the full limit, and reads each substep's dt and the step control's |v|max and |a + g|max it was
chosen from (those of the previous substep, as Integrate left them). Each term taken out of
substep_limit, or the force term's a = max(|g|, |a + g|max) cut to |g|, fails its test here."""
import math

import numpy as np
import pytest

from engine import Simulation
from systems.core.components import StepControl
from systems.core.materials import FluidMaterial

LONG = 10.0           # s: a frame no capped run of these substeps gets to the end of
MARGIN = 0.9          # the term under test is below this fraction of every other term


def run_frame(sim, frame_dt=LONG, capped=True):
    """Step one frame; returns (dt, |v|max, |a + g|max) per substep, the last two as the step
    control held them when the substep's length was chosen. ``capped``: the frame is cut
    short at ``max_substeps`` (slow motion), so no substep was shortened to end it."""
    control = sim.component(StepControl)
    first = next(s for s in sim.processor.systems if s.name == "neighbour_grid")
    log = []

    def process(dt, _original=first.process):
        log.append((dt, control.max_speed, control.max_acceleration))
        _original(dt)
    first.process = process
    try:
        info = sim.step(frame_dt)
    finally:
        del first.process
    assert info.substeps == len(log)
    assert not capped or (info.substeps == sim.max_substeps and info.slow_motion)
    assert info.simulated == pytest.approx(sum(dt for dt, _, _ in log), rel=1e-12)
    return log


def terms(sim, speed, acceleration, signal=0.0, stirrer=None, viscous=math.inf):
    """Every term of the limit, from the documented formulas and what the test set up:
    ``signal`` the sound speed (WCSPH) or √(2 g H) (DFSPH), ``stirrer`` its strength (1/s),
    ``viscous`` the explicit-viscosity limit."""
    h, lam = sim.h, sim.cfl
    a = max(float(np.linalg.norm(sim.gravity)), acceleration)
    return dict(cfl=lam * h / (signal + speed) if signal + speed > 0 else math.inf,
                force=lam * math.sqrt(h / a) if a > 0 else math.inf,
                viscous=viscous, max_dt=sim.max_dt, stirrer=0.5 / stirrer if stirrer else math.inf)


def assert_limited_by(name, log, sim, expected=None, **known):
    """Every substep in ``log`` is the term ``name`` (``expected`` if given: the value the
    test computed), and that term is below MARGIN of every other term."""
    for k, (dt, speed, acceleration) in enumerate(log):
        limits = terms(sim, speed, acceleration, **known)
        formula = limits.pop(name)
        want = formula if expected is None else expected
        assert dt == pytest.approx(want, rel=1e-12), (k, name, dt, want)
        assert want < MARGIN * min(limits.values()), (k, name, want, limits)


def block(solver, gravity=(0.0, -9.81), velocity=None, **options):
    """A 0.5 m square of 5 cm particles (100) in a 3 × 2 m box, away from the walls."""
    sim = Simulation(domain=(3.0, 2.0), spacing=0.05, solver=solver, gravity=gravity, **options)
    sim.add_block((0.5, 0.5), (1.0, 1.0), velocity=velocity)
    return sim


@pytest.mark.parametrize("solver", ["wcsph", "dfsph", "pbf"])
def test_the_cfl_limit_is_the_signal_speed_plus_the_flow(solver):
    """λ h / (c + |v|max): c the fixed sound speed (WCSPH), √(2 g H) with H = 1 m the height
    of the top row above the floor plus half a spacing and g = 9.81 m/s² even with gravity off
    (DFSPH), 0 (PBF); a block at 3 m/s, no gravity, so nothing else limits."""
    sim = block(solver, gravity=(0.0, 0.0), velocity=(3.0, 0.0), max_dt=1.0, max_substeps=6,
                viscosity=False, **(dict(sound_speed=20.0) if solver == "wcsph" else {}))
    signal = {"wcsph": 20.0, "dfsph": math.sqrt(2 * 9.81 * 1.0), "pbf": 0.0}[solver]
    log = run_frame(sim)
    assert log[0][1] == pytest.approx(3.0, rel=1e-12)         # the first step sees the block's speed
    assert_limited_by("cfl", log, sim, signal=signal)


def test_an_emitters_jet_counts_in_the_cfl_from_the_first_substep():
    """A still pool (PBF: no signal speed) and a 10 m/s nozzle: every substep, the first
    included, is λ h / 10 m/s, though no particle has moved yet."""
    sim = block("pbf", gravity=(0.0, 0.0), max_dt=1.0, max_substeps=4)
    sim.add_effect("emitter", position=(2.0, 1.5), direction=(1.0, 0.0), speed=10.0)
    log = run_frame(sim)
    assert log[0][1] == 0.0
    for dt, speed, acceleration in log:
        assert dt == pytest.approx(sim.cfl * sim.h / max(10.0, speed), rel=1e-12)
        others = terms(sim, speed, acceleration)
        assert dt < MARGIN * min(others["force"], others["max_dt"])


def test_the_force_limit_takes_the_last_substeps_acceleration_over_gravity():
    """λ √(h / a), a = max(|g|, |a + g|max of the previous substep). PBF (no signal speed),
    λ = 0.1, a stirrer pulling the block to its centre: the first substep knows only gravity
    (λ √(h / g)); every later one is limited by the stirrer's pull, 3–7 g (without PBF's
    stiffness memory the squeeze escalated to 26 g within the frame)."""
    sim = block("pbf", max_dt=1.0, max_substeps=8, cfl=0.1)
    sim.stir((0.75, 0.75), radius=0.6, strength=20.0, mode="attract")
    log = run_frame(sim)
    assert log[0][2] == 0.0
    assert log[0][0] == pytest.approx(0.1 * math.sqrt(sim.h / 9.81), rel=1e-12)
    assert all(a > 2 * 9.81 for _, _, a in log[1:])         # so gravity alone would not do
    assert_limited_by("force", log, sim, stirrer=20.0)


def test_explicit_viscosity_limits_the_step_to_its_stability_bound():
    """0.125 h² ρ0 / μ (2.5 ms for μ = 500 Pa·s at h = 0.1 m): a still block of syrup, PBF."""
    mu = 500.0
    sim = block("pbf", material=FluidMaterial("syrup", 1000.0, mu), viscosity_solver="explicit",
                max_substeps=4)
    bound = 0.125 * sim.h ** 2 * 1000.0 / mu
    assert_limited_by("viscous", run_frame(sim), sim, viscous=bound)


def test_surface_tension_caps_the_step_at_brackbills_capillary_limit():
    """√(ρ0 Δx³ / (2π σ)) (4.5 ms for σ = 1000 N/m at Δx = 5 cm, under PBF's 1/120 s max_dt):
    surface tension lowers the body's max_dt to it, and the substeps keep to it."""
    sigma = 1000.0
    sim = block("pbf", gravity=(0.0, 0.0), max_substeps=4)
    sim.add_effect("surface_tension", sigma=sigma)
    capillary = math.sqrt(1000.0 * 0.05 ** 3 / (2 * math.pi * sigma))
    assert capillary < MARGIN / 120.0
    assert_limited_by("max_dt", run_frame(sim), sim, expected=capillary)


@pytest.mark.parametrize("solver", ["dfsph", "pbf"])
def test_max_dt_caps_the_substep(solver):
    """A still block, max_dt 2 ms: every substep is 2 ms, exactly."""
    sim = block(solver, max_dt=2e-3, max_substeps=4)
    log = run_frame(sim)
    assert [dt for dt, _, _ in log] == [2e-3] * 4
    assert_limited_by("max_dt", log, sim, signal=sim.component(StepControl).signal_speed)


def test_a_stirrer_limits_the_step_to_half_over_its_strength():
    """dt ≤ 0.5 / s for a stirrer relaxing velocities at rate s = 200/s: 2.5 ms, exactly."""
    sim = block("pbf", gravity=(0.0, 0.0), max_substeps=4)
    sim.stir((0.75, 0.75), radius=0.2, strength=200.0)
    log = run_frame(sim)
    assert [dt for dt, _, _ in log] == [0.5 / 200.0] * 4
    assert_limited_by("stirrer", log, sim, stirrer=200.0)


def test_a_frame_ends_on_time_in_equal_substeps():
    """max_dt 2 ms, a 1/60 s frame: nine equal substeps of 1.85 ms (⌈8.33⌉ = 9), not eight of
    2 ms and a short last one, whose DFSPH solve stops with less pressure; the frame ends on
    time, no slow motion."""
    sim = block("pbf", max_dt=2e-3, max_substeps=20)
    steps = [dt for dt, _, _ in run_frame(sim, 1 / 60, capped=False)]
    assert steps == pytest.approx([1 / 60 / 9] * 9, rel=1e-12)
    assert not sim.last_step.slow_motion and sim.time == pytest.approx(1 / 60, rel=1e-12)


def test_a_whole_number_of_limits_is_that_many_substeps():
    """A 1/60 s frame at max_dt 1/240 s (the accurate preset's): four substeps of 1/240 s;
    what is left after two rounds to just over two limits, and that does not make a fifth."""
    sim = block("pbf", max_dt=1 / 240, max_substeps=20)
    steps = [dt for dt, _, _ in run_frame(sim, 1 / 60, capped=False)]
    assert steps == pytest.approx([1 / 240] * 4, rel=1e-12)


def test_a_frame_that_cannot_end_takes_full_substeps():
    """A 1/60 s frame at max_dt 2 ms capped at five substeps (nine needed): five full 2 ms
    substeps in slow motion, none shortened towards an end the frame never reaches."""
    sim = block("pbf", max_dt=2e-3, max_substeps=5)
    steps = [dt for dt, _, _ in run_frame(sim, 1 / 60)]
    assert steps == [2e-3] * 5
