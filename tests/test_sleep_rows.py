"""Per-particle sleep (``add_effect("sleep", particles=True)``, systems/sleep.py): still water
sleeps particle by particle beside water that moves, keeps its state bit for bit while it
sleeps, carries the water above it, and wakes when something within reach moves."""
import numpy as np
import pytest

from engine import Simulation
from systems.core.components import BoundaryParticles, CellGrid, Fluid, SleepRows
from systems.core.regions import Box
from systems.obstacle import ObstacleMotion
from systems.pbf import PBF

SETTINGS = dict(speed=0.03, after=0.25, particles=True)
FRAME = 1 / 60
SPACING = 0.02
WALL_X = (0.94, 1.06)          # a wall of boundary particles between two basins


def basins(solver=None):
    """Two basins 0.3 m deep on either side of a wall: the left one is stirred, the right
    one left alone (the fast preset unless a solver is named)."""
    options = dict(solver=solver) if solver else dict(preset="fast")
    sim = Simulation(dim=2, domain=(2.0, 0.8), spacing=SPACING, **options)
    sim.add_block((0.0, 0.0), (0.9, 0.3))
    sim.add_block((1.1, 0.0), (2.0, 0.3))
    xs = np.arange(WALL_X[0], WALL_X[1] + 1e-9, SPACING)
    ys = np.arange(0.0, 0.7, SPACING)
    sim.add_boundary(np.array([(x, y) for x in xs for y in ys]))
    sim.add_effect("sleep", **SETTINGS)
    return sim


def stir_left(sim, frame):
    phase = 0.1 * frame
    sim.stir((0.45 + 0.2 * np.cos(phase), 0.2), (2.0 * np.sin(phase), 0.0), radius=0.1)


def sleeping_ids(sim):
    rows = sim.component(SleepRows).data[:sim.count]
    return set(sim.ids[rows[:, 1] != 0.0].tolist())


def by_id(sim):
    order = np.argsort(sim.ids)
    return {k: getattr(sim, k)[order] for k in ("positions", "velocities", "densities",
                                                "pressures")}, sim.ids[order]


@pytest.fixture(scope="module")
def half_asleep():
    """The two basins, the left one stirred, until the right one has fallen asleep: the
    snapshot and the frame it was taken at."""
    sim = basins()
    for frame in range(900):
        stir_left(sim, frame)
        sim.step(FRAME)
        right = sim.positions[:, 0] > WALL_X[1]
        asleep = np.isin(sim.ids, list(sleeping_ids(sim)))
        if np.count_nonzero(asleep & right) > 0.95 * np.count_nonzero(right):
            return sim.snapshot(), frame
    pytest.fail("the still basin did not fall asleep within 15 s")


def restored(snap):
    sim = basins()
    sim.restore(snap)
    return sim


def test_the_still_basin_sleeps_while_the_stirred_one_is_computed(half_asleep):
    snap, frame = half_asleep
    sim = restored(snap)
    stir_left(sim, frame + 1)
    sim.step(FRAME)
    fluid = sim.component(Fluid)
    left = sim.positions[:, 0] < WALL_X[0]
    asleep = np.isin(sim.ids, list(sleeping_ids(sim)))
    assert 0 < fluid.asleep < fluid.count and fluid.awake == fluid.count - fluid.asleep
    assert fluid.asleep == np.count_nonzero(asleep)      # every sleeping row sorted last
    assert np.all(asleep[fluid.awake:]) and not np.any(asleep[:fluid.awake])
    assert np.count_nonzero(asleep & left) < 0.2 * np.count_nonzero(left)
    # the solver computed the awake rows only: its passes counted them, not all
    pbf = sim.components_of(PBF)
    pbf.pass_seconds.clear()
    stir_left(sim, frame + 2)
    info = sim.step(FRAME)
    passes = pbf.pass_seconds["pbf: density + constraint gradients"][2]
    assert passes == info.substeps * pbf.iterations * sim.component(Fluid).awake
    assert sim.component(CellGrid).layers == 2


def test_sleeping_particles_keep_their_state_bit_for_bit(half_asleep):
    snap, frame = half_asleep
    sim = restored(snap)
    first, ids = by_id(sim)
    before = sleeping_ids(sim)
    for k in range(30):
        stir_left(sim, frame + 1 + k)
        sim.step(FRAME)
        before &= sleeping_ids(sim)           # those asleep all along
    assert len(before) > 0.3 * sim.count
    last, ids_after = by_id(sim)
    assert np.array_equal(ids, ids_after)
    kept = np.isin(ids, list(before))
    for key in first:
        assert np.array_equal(first[key][kept], last[key][kept]), key
    moved = np.linalg.norm(last["positions"][~kept] - first["positions"][~kept], axis=1)
    assert moved.max() > SPACING                # the stirred water went on moving


def test_the_water_stands_on_sleeping_water(half_asleep):
    """The right basin's surface and density stay where they were while rows sleep beneath
    awake ones and wake again (within half a spacing, 0.5 %)."""
    snap, frame = half_asleep
    sim = restored(snap)
    right = sim.positions[:, 0] > WALL_X[1]
    top0 = sim.positions[right, 1].max()
    rho0 = sim.densities[right].mean()
    sim.step(FRAME)
    sim.add_particles([[1.5, 0.45]])           # a drop: its basin wakes around it
    for k in range(120):
        stir_left(sim, frame + 2 + k)
        sim.step(FRAME)
    right = sim.positions[:, 0] > WALL_X[1]
    middle = right & (np.abs(sim.positions[:, 0] - 1.5) > 0.2)
    assert abs(sim.positions[middle, 1].max() - top0) < 0.5 * SPACING
    assert abs(sim.densities[right].mean() / rho0 - 1.0) < 0.005
    assert np.all(np.isfinite(sim.velocities)) and np.abs(sim.velocities[right]).max() < 0.5


def test_a_stirrer_wakes_the_water_it_reaches_in_the_frame_it_arrives(half_asleep):
    snap, _ = half_asleep
    sim = restored(snap)
    centre = np.array([1.5, 0.2])
    near = np.linalg.norm(sim.positions - centre, axis=1) < 0.1
    assert np.all(np.isin(sim.ids[near], list(sleeping_ids(sim))))
    start = {i: p for i, p in zip(sim.ids[near], sim.positions[near])}
    sim.stir(centre, (1.0, 0.0), radius=0.1)
    sim.step(FRAME)
    awake = set(sim.ids.tolist()) - sleeping_ids(sim)
    assert set(start) <= awake
    moved = [np.linalg.norm(sim.positions[sim.ids == i][0] - p) for i, p in start.items()]
    assert max(moved) > 1e-4                     # pushed within that frame


def test_a_restored_snapshot_goes_on_bit_for_bit(half_asleep):
    snap, frame = half_asleep
    runs = []
    for _ in range(2):
        sim = restored(snap)
        for k in range(20):
            stir_left(sim, frame + 1 + k)
            sim.step(FRAME)
        runs.append((by_id(sim)[0], sim.component(Fluid).asleep))
    assert runs[0][1] == runs[1][1]
    for key in runs[0][0]:
        assert np.array_equal(runs[0][0][key], runs[1][0][key]), key


def test_removing_sleep_wakes_every_particle(half_asleep):
    snap, frame = half_asleep
    sim = restored(snap)
    sim.remove_effect("sleep")
    grid, fluid = sim.component(CellGrid), sim.component(Fluid)
    assert grid.layers == 1 and fluid.asleep == 0 and sim.components_of(SleepRows) is None
    before = sim.positions[sim.positions[:, 0] > WALL_X[1]].copy()
    stir_left(sim, frame + 1)
    sim.step(FRAME)
    after = sim.positions[sim.positions[:, 0] > WALL_X[1]]
    assert fluid.asleep == 0 and not np.array_equal(before, after)


def test_an_effect_that_computes_every_row_keeps_every_particle_awake(half_asleep):
    snap, frame = half_asleep
    sim = restored(snap)
    sim.add_effect("surface_tension", sigma=0.0728)
    stir_left(sim, frame + 1)
    sim.step(FRAME)
    assert sim.component(Fluid).asleep == 0 and not sleeping_ids(sim)


def test_wcsph_water_sleeps_row_by_row_and_keeps_its_surface():
    sim = Simulation(dim=2, domain=(0.6, 0.4), spacing=SPACING, solver="wcsph")
    sim.add_block((0.0, 0.0), (0.6, 0.16))
    sim.add_effect("sleep", **SETTINGS)
    tops, fluid = [], sim.component(Fluid)
    for _ in range(400):
        tops.append(sim.positions[:, 1].max())
        sim.step(FRAME)
        if fluid.asleep:
            break
    assert fluid.asleep, "no particle fell asleep within 400 frames"
    before = tops[-1]
    for _ in range(60):
        sim.step(FRAME)
    assert abs(sim.positions[:, 1].max() - before) < 0.5 * SPACING
    assert np.all(np.isfinite(sim.positions))


@pytest.mark.parametrize("bad, message", [
    (dict(particles="yes"), "particles"),
    (dict(particles=True, solver="dfsph"), "dfsph"),
])
def test_per_particle_sleep_refuses_what_it_cannot_do(bad, message):
    sim = Simulation(dim=2, domain=(0.4, 0.4), spacing=0.04, solver=bad.pop("solver", "pbf"))
    with pytest.raises((ValueError, TypeError), match=message):
        sim.add_effect("sleep", **bad)


def test_queries_read_sleeping_water_as_water(half_asleep):
    """A game asking about the water gets the same answers from sleeping rows as from any
    (the queries sort privately: the grid's two layers of cells are not theirs)."""
    snap, _ = half_asleep
    sim = restored(snap)
    right = Box((WALL_X[1], 0.0), (2.0, 0.8))
    inside = np.count_nonzero(sim.positions[:, 0] > WALL_X[1])
    assert sim.amount_in(right).count == inside
    x = np.array([1.3, 1.5, 1.7])
    top = sim.positions[sim.positions[:, 0] > WALL_X[1], 1].max()
    assert np.all(np.abs(sim.surface_height(x) - top) < 2 * SPACING)
    sample = sim.sample([[1.5, 0.1]])
    assert 900.0 < sample.density[0] < 1100.0 and sample.wetness[0] > 0.9


def far_from(sim, centre, distance):
    return np.linalg.norm(sim.positions - np.asarray(centre), axis=1) > distance


KICKS = {
    "impulse": lambda sim: sim.apply_impulse(Box((1.45, 0.05), (1.55, 0.25)), (0.0, 0.4)),
    "blast": lambda sim: sim.blast((1.5, 0.15), 0.1, 0.4),
}


@pytest.mark.parametrize("kind", sorted(KICKS))
def test_a_kick_wakes_the_water_it_reaches_and_no_more(half_asleep, kind):
    """An impulse or a blast wakes the particles in its region before it kicks them; the
    rest of the sleeping basin sleeps on, bit for bit."""
    snap, frame = half_asleep
    sim = restored(snap)
    first, ids = by_id(sim)
    centre = np.array([1.5, 0.15])
    kicked = ~far_from(sim, centre, 0.08)
    assert np.all(np.isin(sim.ids[kicked], list(sleeping_ids(sim))))
    start = {i: p for i, p in zip(sim.ids[kicked], sim.positions[kicked])}
    KICKS[kind](sim)
    stir_left(sim, frame + 1)
    sim.step(FRAME)
    assert set(start) <= set(sim.ids.tolist()) - sleeping_ids(sim)
    moved = [np.linalg.norm(sim.positions[sim.ids == i][0] - p) for i, p in start.items()]
    assert max(moved) > 1e-3                     # kicked at up to 0.4 m/s within that frame
    last, _ = by_id(sim)
    still = np.isin(ids, list(sleeping_ids(sim))) & (first["positions"][:, 0] > 1.8)
    assert np.count_nonzero(still) > 50
    for key in first:
        assert np.array_equal(first[key][still], last[key][still]), key


def test_an_emitter_wakes_the_water_its_jet_falls_into(half_asleep):
    """A jet poured into the sleeping basin wakes the water it falls into by the frame it
    reaches it, not the far side of the basin (which wakes as the waves spread)."""
    snap, frame = half_asleep
    sim = restored(snap)
    emitter = sim.add_effect("emitter", position=(1.5, 0.5), direction=(0.0, -1.0), speed=1.0,
                             width=0.06)
    jet = sim.component(Fluid).next_id         # the ids from here on are the jet's
    for k in range(30):                       # until the jet reaches the water
        stir_left(sim, frame + 1 + k)
        sim.step(FRAME)
        if np.any(sim.positions[sim.ids >= jet, 1] < 0.3):
            break
    assert emitter.emitted > 0 and sim.component(Fluid).asleep > 0
    asleep = np.isin(sim.ids, list(sleeping_ids(sim)))
    x, y = sim.positions[:, 0], sim.positions[:, 1]
    assert not np.any(asleep & (np.abs(x - 1.5) < 0.04) & (y > 0.2))     # under the jet
    assert np.count_nonzero(asleep & (x > 1.75)) > 100                   # the far side


def test_a_drain_wakes_the_water_in_it_before_it_takes_it(half_asleep):
    """The water in a drain wakes and goes; the rest of the basin wakes as it flows after it
    (the whole basin drains), not before: the far side sleeps on, bit for bit, in that frame."""
    snap, frame = half_asleep
    sim = restored(snap)
    first, ids = by_id(sim)
    drain = sim.add_effect("drain", lo=(1.9, 0.0), hi=(2.0, 0.08))
    stir_left(sim, frame + 1)
    sim.step(FRAME)
    assert drain.removed > 0 and sim.component(Fluid).asleep > 0
    last, after = by_id(sim)
    gone = ~np.isin(ids, after)
    assert np.all(first["positions"][gone, 0] > 1.85)
    kept = np.isin(ids, list(sleeping_ids(sim))) & (first["positions"][:, 0] < 1.6)
    kept &= first["positions"][:, 0] > WALL_X[1]
    assert np.count_nonzero(kept) > 100
    for key in first:
        assert np.array_equal(first[key][kept], last[key][np.isin(after, ids[kept])]), key


def right_basin_sleeps_again(sim, frame, frames=200):
    """Step (stirring the left basin) until 95 % of the right basin sleeps again: the frames
    it took, or None."""
    for k in range(frames):
        stir_left(sim, frame + 1 + k)
        sim.step(FRAME)
        right = sim.positions[:, 0] > WALL_X[1]
        asleep = np.isin(sim.ids, list(sleeping_ids(sim)))
        if np.count_nonzero(asleep & right) > 0.95 * np.count_nonzero(right):
            return k
    return None


def test_a_still_obstacle_and_the_splash_effect_let_water_sleep(half_asleep):
    """Neither keeps every particle awake: after the new obstacle's walls woke everything,
    the still basin falls asleep again beside the stirred one."""
    snap, frame = half_asleep
    sim = restored(snap)
    sim.add_effect("obstacle", shape="circle", centre=(0.45, 0.1), radius=0.05)
    sim.add_effect("splash")
    assert right_basin_sleeps_again(sim, frame) is not None


def test_a_moving_obstacle_wakes_the_water_in_its_way_only(half_asleep):
    """A paddle in the stirred basin lets the still one sleep again; the water it may reach
    within a frame (its boundary particles, and as far as its script moves them) wakes."""
    snap, frame = half_asleep
    sim = restored(snap)
    obstacles = sim.add_effect("obstacle", shape="box", lo=(0.2, 0.15), hi=(0.26, 0.4),
                               amplitude=(0.05, 0.0), period=1.0)
    assert right_basin_sleeps_again(sim, frame) is not None
    motion = ObstacleMotion()
    with sim._body.in_world():
        (lo, hi), = motion.wake_boxes(FRAME)
    sites = sim.component(BoundaryParticles)
    paddle = sites.position[sites.owner == 0]
    reach = 0.05 * 2.0 * np.pi * FRAME           # its top speed over a frame, along x
    assert np.allclose(lo, paddle.min(axis=0) - [reach, 0.0])
    assert np.allclose(hi, paddle.max(axis=0) + [reach, 0.0])
    asleep = np.isin(sim.ids, list(sleeping_ids(sim)))
    beside = np.all((sim.positions > lo - sim.h) & (sim.positions < hi + sim.h), axis=1)
    assert np.any(beside) and not np.any(asleep & beside)
    assert np.all(np.isfinite(sim.velocities)) and obstacles.kinds.tolist() == [1]


def test_water_sleeps_beside_a_floating_body_and_holds_it_up(half_asleep):
    """A crate floating in the still basin keeps the water it floats on awake (only awake
    particles push on bodies) and lets the rest of the basin sleep; it stays afloat."""
    snap, frame = half_asleep
    sim = restored(snap)
    box = sim.add_body("box", size=(0.12, 0.06), density=500.0, position=(1.5, 0.3))
    heights = []
    for k in range(300):
        stir_left(sim, frame + 1 + k)
        sim.step(FRAME)
        heights.append(box.position[1])
    right = sim.positions[:, 0] > WALL_X[1]
    asleep = np.isin(sim.ids, list(sleeping_ids(sim)))
    near = np.linalg.norm(sim.positions - box.position, axis=1) < 0.12
    assert np.count_nonzero(asleep & right) > 0.5 * np.count_nonzero(right)
    assert np.any(near) and not np.any(asleep & near)
    last = np.array(heights[-60:])
    assert last.max() - last.min() < 0.5 * SPACING and 0.25 < last.mean() < 0.3     # afloat


def test_a_turning_gravity_wakes_every_particle(half_asleep):
    snap, frame = half_asleep
    sim = restored(snap)
    sim.add_effect("gravity", turn=0.5)
    sim.step(FRAME)
    assert sim.component(Fluid).asleep == 0 and not sleeping_ids(sim)
