"""Splash events: particles that leave the surface faster than a speed, clustered into cells,
at most ``max_events`` a frame and one per cell per ``cooldown``, dispatched after the frame
in the caller's world; none for still water."""
import esper
import numpy as np
import pytest

from engine import Simulation, embed, scenes
from systems.core.components import Position, Velocity
from systems.splash import EVENT, Splash, SplashEvent

FRAME = 1 / 60



class Log:
    def __init__(self):
        self.frames: list[list] = [[]]
        self.worlds: set[str] = set()
        esper.set_handler(EVENT, self.splash)

    def splash(self, source, event):
        self.frames[-1].append((source, event))
        self.worlds.add(esper.current_world)

    def next_frame(self):
        self.frames.append([])

    @property
    def events(self):
        return [e for frame in self.frames for _, e in frame]


def cell(point, splash):
    return tuple(np.floor(np.asarray(point) / splash.cluster).astype(int))


def dam_break(**splash):
    sim = scenes.dam_break(spacing=0.04, column_width=0.6, column_height=1.2, tank_width=1.6,
                           tank_height=1.4, preset="fast")
    return sim, sim.add_effect("splash", **splash)


def run(sim, log, frames, step=None):
    for _ in range(frames):
        log.next_frame()
        (step or sim.step)(FRAME)


def test_still_water_makes_no_splash(game_world):
    sim = scenes.pool_at_rest(width=0.8, depth=0.3, spacing=0.025, preset="fast")
    splash = sim.add_effect("splash", speed=0.5)
    log = Log()
    run(sim, log, 60)
    assert log.events == [] and splash.events == 0
    assert "splash" in sim.timings


def test_water_thrown_up_splashes_in_the_game_world_with_positions_and_speeds(game_world):
    sim = scenes.pool_at_rest(width=1.0, depth=0.3, spacing=0.025, preset="fast")
    splash = sim.add_effect("splash", speed=1.5, cooldown=0.0, max_events=100)
    embed(sim)
    for _ in range(10):
        esper.process(FRAME)
    v = sim.component(Velocity).data[:sim.count]
    x = sim.positions
    v[(np.abs(x[:, 0] - 0.5) < 0.1) & (x[:, 1] > 0.2)] = (0.0, 3.0)    # a patch thrown up
    log = Log()
    run(sim, log, 30, step=esper.process)
    events = log.events
    assert len(events) >= 3 and splash.events == len(events)
    assert log.worlds == {game_world}
    for source, event in (pair for frame in log.frames for pair in frame):
        assert source is splash and isinstance(event, SplashEvent)
        assert event.count == len(event.positions) == len(event.speeds) >= 1
        assert np.all(event.speeds > 1.5) and event.max_speed == event.speeds.max()
        np.testing.assert_allclose(event.position, event.positions.mean(axis=0))
        assert {cell(p, splash) for p in event.positions} == {cell(event.position, splash)}
    for frame in log.frames:                  # one event per cell per frame
        cells = [cell(e.position, splash) for _, e in frame]
        assert len(cells) == len(set(cells))
    # the first splashes come from the thrown patch, going up
    first = next(frame for frame in log.frames if frame)
    assert all(abs(e.position[0] - 0.5) < 0.3 and e.velocity[1] > 1.0 for _, e in first)


def test_a_drop_in_flight_splashes_once_when_it_leaves_not_every_frame(game_world):
    sim = Simulation(dim=2, domain=(2.0, 2.0), spacing=0.04, preset="fast")
    sim.add_particles([[0.2, 0.2]], velocities=[[3.0, 3.0]])
    splash = sim.add_effect("splash", speed=2.0, cooldown=0.0, max_events=100)
    log = Log()
    run(sim, log, 30)                               # it crosses many cells, fast and alone
    assert [len(frame) for frame in log.frames[1:4]] == [1, 0, 0]
    assert len(log.events) == 1 and splash.leaving == 0
    assert log.events[0].count == 1 and log.events[0].speeds[0] > 2.0


def test_an_impact_is_throttled_to_max_events_a_frame_and_one_per_cell_per_cooldown(game_world):
    free, _ = dam_break(speed=1.0, max_events=1000, cooldown=0.0)
    log_free = Log()
    run(free, log_free, 75)
    throttled, splash = dam_break(speed=1.0, max_events=2, cooldown=0.2)
    log = Log()
    run(throttled, log, 75)
    assert max(len(f) for f in log_free.frames) > 2            # the impact splashes widely
    assert max(len(f) for f in log.frames) <= 2
    assert 0 < len(log.events) < len(log_free.events)
    last = {}
    for frame, events in enumerate(log.frames):
        for _, event in events:
            key = cell(event.position, splash)
            assert frame - last.get(key, -1000) >= 12          # 0.2 s = 12 frames
            last[key] = frame
    assert free.positions.tobytes() == throttled.positions.tobytes()   # it only watches


def test_splash_events_are_the_same_run_after_run(game_world):
    def events():
        sim, _ = dam_break(speed=1.5)
        log = Log()
        run(sim, log, 45)
        return [(len(f), [(e.count, e.position.tobytes(), e.speeds.tobytes()) for _, e in f])
                for f in log.frames]

    first = events()
    assert sum(n for n, _ in first) > 0
    assert events() == first


@pytest.mark.parametrize("params, error, match", [
    (dict(speed=0.0), ValueError, "speed must be > 0"),
    (dict(speed="fast"), TypeError, "speed"),
    (dict(cluster=-0.1), ValueError, "cluster must be > 0"),
    (dict(max_events=0), ValueError, "max_events must be ≥ 1"),
    (dict(max_events=2.5), TypeError, "max_events"),
    (dict(cooldown=-1.0), ValueError, "cooldown must be ≥ 0"),
    (dict(neighbour_fraction=0.0), ValueError, "neighbour_fraction must be > 0"),
    (dict(neighbour_fraction=1.5), ValueError, "neighbour_fraction must be ≤ 1"),
    (dict(spead=2.0), TypeError, "spead"),
])
def test_bad_splash_parameters_are_refused(game_world, params, error, match):
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, preset="fast")
    with pytest.raises(error, match=match):
        sim.add_effect("splash", **params)
    assert sim.components_of(Splash) is None and "splash" not in sim.effects


@pytest.mark.parametrize("dim, full", [(2, 13), (3, 33)])
def test_the_bulk_count_is_the_rest_lattices(game_world, dim, full):
    sim = Simulation(dim=dim, domain=(1.0,) * dim, spacing=0.05, preset="fast")
    assert sim.add_effect("splash").full == full


def test_plain_pbf_lists_in_sorted_order_are_read_for_their_rows(game_world):
    """Plain PBF leaves lists of its sort of x* (grid.indirect): list k is row order[k]'s and
    its entries are sorted rows too. Spray is read through that map, the same as from the
    lists carried over to rows by hand."""
    from systems.core.components import BoundaryNeighbours, CellGrid, FluidNeighbours
    from systems.splash import NO_ORDER, spray_rows
    sim = scenes.dam_break(spacing=0.04, column_width=0.6, column_height=1.2, tank_width=1.6,
                           tank_height=1.4, solver="pbf")
    splash = sim.add_effect("splash", speed=0.5, neighbour_fraction=1.0)   # the surface, moving
    for _ in range(20):
        sim.step(FRAME)
    grid, n = sim.component(CellGrid), sim.count
    assert grid.indirect
    nbrs, walls = sim.component(FluidNeighbours), sim.component(BoundaryNeighbours)
    order = grid.order[:n].astype(np.int64)
    count, wall_count = np.empty(n, np.int32), np.empty(n, np.int32)
    count[order], wall_count[order] = nbrs.count[:n], walls.count[:n]
    index = np.empty_like(nbrs.index[:n])
    index[order] = grid.order[nbrs.index[:n]]
    args = (splash.neighbour_fraction * splash.full, splash.speed ** 2)
    pos, vel = sim.component(Position).data, sim.component(Velocity).data
    by_hand = spray_rows(pos, vel, n, index, count, wall_count, NO_ORDER, False, *args)
    mapped = np.sort(spray_rows(pos, vel, n, nbrs.index, nbrs.count, walls.count, grid.order,
                                True, *args))
    assert len(by_hand) > 0 and np.array_equal(mapped, by_hand)
    unmapped = spray_rows(pos, vel, n, nbrs.index, nbrs.count, walls.count, NO_ORDER, False,
                          *args)
    assert not np.array_equal(unmapped, by_hand)      # reading list k as row k's is wrong
