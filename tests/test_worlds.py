"""Simulations in a game's esper world: each steps once per frame, exactly as it would alone,
whatever else shares the world; a paused frame advances nothing; bad frame times are refused
by ``step`` and by the embedded processor alike."""
import math

import esper
import numpy as np
import pytest

from engine import embed, scenes
from systems.core.components import Position


def state(sim):
    return (sim.positions.tobytes(), sim.velocities.tobytes(), sim.densities.tobytes(), sim.time)


MAKERS = {
    "pbf": lambda: scenes.dam_break(spacing=0.1, solver="pbf"),
    "dfsph": lambda: scenes.dam_break(spacing=0.1, solver="dfsph", column_width=0.8),
    "wcsph": lambda: scenes.pool_at_rest(width=1.0, depth=0.4, spacing=0.1, solver="wcsph"),
}



@pytest.mark.parametrize("solvers", [("pbf", "pbf"), ("pbf", "dfsph"), ("pbf", "dfsph", "wcsph")])
def test_several_simulations_in_one_world_each_run_as_they_would_alone(game_world, solvers):
    alone = [MAKERS[s]() for s in solvers]
    shared = [MAKERS[s]() for s in solvers]
    for k, sim in enumerate(shared):
        embed(sim, priority=k)
    for _ in range(6):
        esper.process(1 / 60)
        for sim in alone:
            sim.step(1 / 60)
    for a, b in zip(alone, shared):
        assert state(a) == state(b)
    assert esper.current_world == game_world


def test_the_game_world_sees_the_fluids_own_arrays(game_world):
    sim = MAKERS["pbf"]()
    embed(sim)
    esper.process(1 / 60)
    (_, position), = esper.get_component(Position)
    assert np.array_equal(position.data[:sim.count], sim.positions)
    assert position is sim.component(Position)


def test_embedding_keeps_the_stirrer_and_the_effects(game_world):
    def stirred():
        sim = scenes.pool_at_rest(width=1.0, depth=0.4, spacing=0.05, solver="pbf")
        sim.add_effect("gravity", turn=0.3)
        sim.stir((0.5, 0.3), velocity=(1.5, 0.0), radius=0.2)
        return sim
    alone, shared = stirred(), stirred()
    embed(shared)
    assert shared.stirrer is not None and shared.effects == ["viscosity", "gravity"]
    for _ in range(5):
        esper.process(1 / 60)
        alone.step(1 / 60)
    assert state(alone) == state(shared)


def test_a_closed_simulation_leaves_the_game_world_and_the_others_run_on(game_world):
    first, second, alone = MAKERS["pbf"](), MAKERS["dfsph"](), MAKERS["dfsph"]()
    embed(first, priority=1)
    embed(second, priority=2)
    esper.process(1 / 60)
    alone.step(1 / 60)
    first.close()
    assert len(esper.get_component(Position)) == 1
    esper.process(1 / 60)
    alone.step(1 / 60)
    assert state(second) == state(alone)


def test_embedding_twice_in_one_world_is_refused(game_world):
    sim = MAKERS["pbf"]()
    embed(sim)
    with pytest.raises(ValueError, match="already embedded"):
        embed(sim)


def test_a_paused_frame_advances_nothing_and_carries_nothing(game_world):
    sim, twin = MAKERS["dfsph"](), MAKERS["dfsph"]()
    sim.step(0.0004)                 # shorter than DFSPH's min_dt: carried into the next frame
    twin.step(0.0004)
    before = state(sim)
    info = sim.step(0.0)
    assert info.simulated == 0.0 and info.substeps == 0 and not info.slow_motion
    assert state(sim) == before
    embed(sim)
    esper.process(0.0)
    assert state(sim) == before
    esper.process(1 / 60)
    twin.step(1 / 60)
    assert state(sim) == state(twin)


@pytest.mark.parametrize("bad", [-1 / 60, math.nan, math.inf, -math.inf])
def test_bad_frame_times_are_refused_by_step_and_by_the_embedded_processor(game_world, bad):
    sim, twin = MAKERS["pbf"](), MAKERS["pbf"]()
    with pytest.raises(ValueError, match="frame_dt"):
        sim.step(bad)
    embed(sim)
    with pytest.raises(ValueError, match="frame_dt"):
        esper.process(bad)
    assert esper.current_world == game_world
    esper.process(1 / 60)
    twin.step(1 / 60)
    assert state(sim) == state(twin)
