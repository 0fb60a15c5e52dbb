"""Hard cases stay numerically stable, for every solver (each key of engine.schedule.SOLVERS,
so a solver added later runs this suite too), in 2D and, where meaningful, 3D.

Each case runs seconds of simulated time at game frame rates and checks after every frame
(``watch``): no NaN/inf, every particle inside the domain, none lost or duplicated, speeds no
higher than the scene can produce, and — where the case is not violent by design — the mean
density error within the solver's bound. Scenes are small (10²–10³ particles) for CI.
"""
import math

import numpy as np
import pytest

from engine import Simulation, measures, scenes
from systems.core.materials import FluidMaterial
from systems.core.components import StepControl
from engine.schedule import SOLVERS

ALL = sorted(SOLVERS)
DIMS = (2, 3)
SPACING = 0.05
G = 9.81
# mean compression (percent) each solver holds in these small scenes; a later solver gets 5 %
DENSITY_BOUND = {"wcsph": 3.0, "dfsph": 2.0, "pbf": 5.0}


def domain(dim):
    return (1.6, 1.0) if dim == 2 else (0.8, 0.8, 0.3)


def column(dim):
    return (0.4, 0.7) if dim == 2 else (0.3, 0.6, 0.3)


def make(solver, dim, **options):
    return Simulation(dim=dim, domain=domain(dim), spacing=SPACING, solver=solver, **options)


def fall_speed(sim, extra=0.0):
    """The fastest the scene can make water move: twice the speed of a fall from the top of
    the domain (a jet or a splash concentrates the energy of a few particles), plus any speed
    put in from outside."""
    height = float(sim.domain[1][1] - sim.domain[0][1])
    return 2.0 * math.sqrt(2.0 * G * height) + extra


def signal_speed(sim):
    """The scene's sound speed: WCSPH's c, or the speed the incompressible solvers' pressure
    corrections are capped at (StepControl.correction_speed, the same 10·√(2 g H))."""
    return max(sim.sound_speed, sim.component(StepControl).correction_speed)


def energy_budget(sim):
    """The most kinetic energy the scene can hold (J, J/m in 2D): the potential energy of every
    particle above the floor plus the energy stored in its compression, Σ m c² (ln r + 1/r − 1)
    with r = ρ/ρ0 ≥ 1 (the linear state equation at the scene's sound speed)."""
    lo, _ = sim.domain
    m = sim.masses
    g = float(np.linalg.norm(sim.gravity))
    r = np.maximum(measures.densities_now(sim) / sim.rest_density, 1.0)
    stored = m * signal_speed(sim) ** 2 * (np.log(r) + 1.0 / r - 1.0)
    return float(np.sum(m * g * (sim.positions[:, 1] - lo[1])) + np.sum(stored))


def check(sim, count, speed_limit, density_bound=None):
    pos, vel, rho = sim.positions, sim.velocities, sim.densities
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(rho)), \
        f"non-finite state at t = {sim.time:.3f} s"
    lo, hi = sim.domain
    assert np.all(pos >= lo) and np.all(pos <= hi), f"a particle left the domain at t = {sim.time:.3f} s"
    assert sim.count == count and len(np.unique(sim.ids)) == count, "particles lost or duplicated"
    fastest = float(np.linalg.norm(vel, axis=1).max()) if count else 0.0
    assert fastest <= speed_limit, f"{fastest:.2f} m/s > {speed_limit:.2f} m/s at t = {sim.time:.3f} s"
    if density_bound is not None and count:
        mean, _ = measures.compression_pct(rho, sim.rest_density)
        assert mean <= density_bound, f"mean compression {mean:.2f} % at t = {sim.time:.3f} s"


def watch(sim, seconds, frame_dt=1 / 60, speed_limit=None, density=True, violent=False):
    """Step ``seconds`` of frames, checking the state after each. A ``violent`` case (released
    from far beyond rest density) may burst at up to a few times the sound speed, and must not
    gain kinetic energy beyond the energy it started with."""
    count = sim.count
    limit = fall_speed(sim) if speed_limit is None else speed_limit
    bound = DENSITY_BOUND.get(sim.solver, 5.0) if density and not violent else None
    budget = 0.0
    if violent:
        limit = max(limit, 5.0 * signal_speed(sim))
        budget = 1.5 * energy_budget(sim)     # WCSPH measured at up to 1.35×
    for _ in range(round(seconds / frame_dt)):
        sim.step(frame_dt)
        check(sim, count, limit, bound)
        if violent:
            energy = measures.kinetic_energy(sim)
            assert energy <= budget, f"kinetic energy {energy:.3g} J > {budget:.3g} J at t = {sim.time:.3f} s"


def dam_break(solver, dim, **options):
    sim = make(solver, dim, **options)
    sim.add_block((0.0,) * dim, column(dim), hydrostatic=True)
    return sim


# 1 -------------------------------------------------------------------------------------------
STIFF = {"wcsph": dict(state_equation="tait", sound_speed=60.0),   # 1.6× the automatic c
         "dfsph": dict(solver_options=dict(tolerance=0.01)),
         "pbf": dict(solver_options=dict(iterations=20))}


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_dam_break_with_a_very_stiff_state_equation(solver, dim):
    sim = dam_break(solver, dim, **STIFF.get(solver, {}))
    watch(sim, 1.5 if dim == 2 else 0.75)
    assert sim.positions[:, 0].max() > column(dim)[0] + 0.3     # it did break


# 2 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mu", [1e-3, 1.0, 100.0, 1e4])
@pytest.mark.parametrize("solver", ALL)
def test_viscous_falling_block_and_dam_break(solver, mu):
    fluid = FluidMaterial(f"mu={mu:g}", 1000.0, mu)
    fronts = []
    for shape in ("falling block", "dam break"):
        sim = make(solver, 2, material=fluid)
        if shape == "falling block":
            sim.add_block((0.6, 0.5), (1.0, 0.9))
        else:
            sim.add_block((0.0, 0.0), column(2), hydrostatic=True)
        watch(sim, 2.0)
        fronts.append(sim.positions[:, 0].max())
    # thicker fluid spreads less: honey's front barely moves, water's reaches the far wall
    assert fronts[1] > (1.4 if mu <= 1.0 else 0.4)
    if mu >= 1e4:
        assert fronts[1] < 1.0


def test_viscosity_solver_is_chosen_by_its_stability_limit():
    from systems.core.components import Viscosity
    from systems.viscosity_implicit import ImplicitViscosity
    for mu, kind in [(1e-3, Viscosity), (1.0, Viscosity), (1e4, ImplicitViscosity)]:
        sim = make("dfsph", 2, material=FluidMaterial("m", 1000.0, mu))
        assert [type(c) for c in sim.components if type(c) in (Viscosity, ImplicitViscosity)] == [kind]
    forced = make("dfsph", 2, material=FluidMaterial("m", 1000.0, 1e4), viscosity_solver="explicit")
    forced.add_block((0.0, 0.0), column(2))
    forced.step(1 / 60)         # stable only because the viscous limit shortens the substeps
    assert forced.last_step.substeps == forced.max_substeps and forced.last_step.slow_motion


@pytest.mark.parametrize("solver", ALL)
def test_honey_in_3d(solver):
    sim = dam_break(solver, 3, material=FluidMaterial("honey", 1420.0, 1e4))
    watch(sim, 1.0)
    assert sim.positions[:, 0].max() < column(3)[0] + 0.2


# 3 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_frame_hitches_run_in_bounded_slow_motion(solver, dim):
    sim = dam_break(solver, dim)
    count = sim.count
    for hitch in (0.5, 10.0):
        info = sim.step(hitch)
        assert info.substeps <= sim.max_substeps
        assert info.simulated <= hitch * (1 + 1e-12)
        assert info.slow_motion or info.simulated == pytest.approx(hitch)
        check(sim, count, fall_speed(sim))
    watch(sim, 0.5)


# 4 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("many", [2, 40])
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_particles_at_exactly_the_same_position(solver, dim, many):
    sim = make(solver, dim)
    sim.add_block((0.0,) * dim, (1.6, 0.2) + ((0.3,) if dim == 3 else ()))
    spot = np.array([0.8, 0.5] + ([0.15] if dim == 3 else []))
    sim.add_particles(np.tile(spot, (many, 1)))
    # piled up at one point the particles start at many times rest density: violent by design
    watch(sim, 1.0, violent=True)
    watch(sim, 1.0)
    assert len(np.unique(np.round(sim.positions, 9), axis=0)) == sim.count


# 5 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_a_block_overlapping_a_wall_is_clipped_and_one_outside_raises(solver, dim):
    sim = make(solver, dim)
    lo, hi = (-0.5, -0.2) + ((-0.1,) * (dim == 3)), (0.3, 0.4) + ((0.2,) * (dim == 3))
    added = sim.add_block(lo, hi)
    cells = [round(0.3 / SPACING), round(0.4 / SPACING)] + [round(0.2 / SPACING)] * (dim == 3)
    assert added == math.prod(cells)
    with pytest.raises(ValueError, match="outside the domain"):
        sim.add_block((2.0,) + (0.1,) * (dim - 1), (3.0,) + (0.3,) * (dim - 1))
    assert sim.count == added
    watch(sim, 1.0)


# 6 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_violent_stirring_at_50_metres_per_second(solver, dim):
    sim = make(solver, dim)
    sim.add_block((0.0,) * dim, (1.6, 0.4) + ((0.3,) if dim == 3 else ()))
    width = sim.domain[1][0]
    speed = 50.0
    limit = fall_speed(sim, extra=speed)
    count = sim.count
    x, direction = 0.1, 1.0
    for _ in range(60):
        x += direction * speed / 60.0
        if not 0.1 <= x <= width - 0.1:
            direction = -direction
            x = min(max(x, 0.1), width - 0.1)
        centre = [x, 0.2] + ([0.15] if dim == 3 else [])
        velocity = [direction * speed, 0.0] + ([0.0] if dim == 3 else [])
        sim.stir(centre, velocity, radius=0.2, strength=60.0)
        sim.step(1 / 60)
        check(sim, count, limit)
    sim.stop_stirring()
    watch(sim, 1.0, speed_limit=limit, density=False)


# 7 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_a_blob_at_twice_rest_density_is_released(solver, dim):
    sim = make(solver, dim)
    s = SPACING / 2.0 ** (1.0 / dim)          # same particle mass, half the volume each
    axes = [np.arange(6) * s + c for c in ((0.65, 0.3) if dim == 2 else (0.25, 0.3, 0.08))]
    blob = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    sim.add_particles(blob)
    assert measures.densities_now(sim).max() > 1.6 * sim.rest_density
    info = sim.step(1e-6)      # too short to simulate: carried into the next frame
    assert info.simulated == (0.0 if sim.component(StepControl).min_dt > 1e-6 else 1e-6)
    watch(sim, 1.5, violent=True)
    mean, _ = measures.compression_pct(sim.densities, sim.rest_density)
    assert mean < DENSITY_BOUND.get(solver, 5.0)


# 8 -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("solver", ALL)
def test_one_particle_and_no_particles(solver, dim):
    empty = make(solver, dim)
    watch(empty, 0.5)
    assert empty.time == pytest.approx(0.5)
    single = make(solver, dim)
    x = 0.5 * float(single.domain[1][0])
    single.add_particles([[x, 0.8] + ([0.15] if dim == 3 else [])])
    watch(single, 1.0, density=False)
    p = single.positions[0]
    assert p[1] == pytest.approx(single.domain[0][1], abs=SPACING)     # fell to the floor
    assert p[0] == pytest.approx(x)                                    # and only down


# 9 -------------------------------------------------------------------------------------------
# DFSPH's rest jitter is its density tolerance made visible (≈ tolerance × h / dt per step,
# measured: 1.7 cm/s at the default 0.1 %, below 1 mm/s at 0.01 %): a pool meant to lie still
# uses the tighter setting (README, "Stability").
POOL = {"dfsph": dict(solver_options=dict(tolerance=0.01))}


@pytest.mark.parametrize("solver", ALL)
def test_a_still_pool_comes_to_rest_and_stays_flat(solver):
    """2D only: 3D pools of this size still moved at 5–10 cm/s after 10 s (README, limits)."""
    width = 0.6
    sim = scenes.pool_at_rest(width=width, depth=0.3, spacing=SPACING, solver=solver,
                              **POOL.get(solver, {}))
    watch(sim, 30.0)
    start = sim.positions[np.argsort(sim.ids)]
    fastest = 0.0
    count = sim.count
    for _ in range(30 * 60):
        sim.step(1 / 60)
        check(sim, count, 0.1, DENSITY_BOUND.get(solver, 5.0))
        fastest = max(fastest, float(np.linalg.norm(sim.velocities, axis=1).max()))
    end = sim.positions[np.argsort(sim.ids)]
    assert fastest < 1e-2                                       # at rest, no jitter
    assert np.abs(end - start).max() < 0.1 * SPACING            # no creeping
    top = np.sort(end[:, 1])[-round(width / SPACING):]
    assert top.max() - top.min() < 0.5 * SPACING                # the surface is flat


# 10 ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("solver", ALL)
def test_float32_and_float64_agree_in_aggregate(solver):
    runs = {}
    for dtype in ("float32", "float64"):
        sim = dam_break(solver, 2, dtype=dtype)
        assert sim.positions.dtype == np.dtype(dtype)
        watch(sim, 1.5)
        energy = []                 # the last 0.5 s: one frame's energy is a phase of sloshing
        for _ in range(30):
            watch(sim, 1 / 60)
            energy.append(measures.kinetic_energy(sim) / sim.count)
        runs[dtype] = (float(np.mean(measures.densities_now(sim))),
                       float(np.mean(energy)),
                       float(np.percentile(sim.positions[:, 0], 95)),
                       float(sim.positions[:, 1].mean()))
    single, double = runs["float32"], runs["float64"]
    # SPH is chaotic: the particles differ, these aggregates must not (stated in the README)
    print(dict(float32=single, float64=double))
    assert single[0] == pytest.approx(double[0], rel=0.03)           # mean density within 3 %
    assert single[1] == pytest.approx(double[1], rel=0.1)   # energy per particle: 1–3 %
    assert single[2] == pytest.approx(double[2], abs=2 * SPACING)    # front
    assert single[3] == pytest.approx(double[3], abs=SPACING)        # centre of mass height
