"""The frame budget (engine/frame_budget.py): what it may change, what it reports, and that a
replay repeats its clock-driven decisions."""
import math

import esper
import numpy as np
import pytest

from engine import Simulation, embed, scenes
from engine.replay import replay, state_digest
from systems.dfsph import DFSPH
from systems.pbf import PBF


def pool(**options):
    return scenes.build("pool", particles=600, **options)


def test_a_budget_must_be_a_positive_number_of_milliseconds():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="budget_ms"):
            Simulation(budget_ms=bad)
    with pytest.raises(TypeError, match="budget_ms"):
        Simulation(budget_ms="8")
    sim = Simulation(budget_ms=8.0)
    assert sim.budget_ms == 8.0
    sim.budget_ms = None
    assert sim.budget_ms is None
    with pytest.raises(ValueError, match="quality"):
        sim.step(1 / 60, quality=-1)


def test_a_budget_that_fits_changes_nothing():
    free, budgeted = pool(), pool(budget_ms=1e6)
    for _ in range(12):
        free.step(1 / 60)
        assert budgeted.step(1 / 60).quality == 0
    assert np.array_equal(free.positions, budgeted.positions)
    assert np.array_equal(free.velocities, budgeted.velocities)


def test_a_budget_too_small_takes_the_cheapest_level_for_one_frame_at_a_time():
    sim = pool(budget_ms=1e-6)                   # the fast preset: PBF, 3 iterations, Chebyshev
    levels = [sim.step(1 / 60).quality for _ in range(4)]
    assert levels == [0, 0, 1, 1]                # two frames measured (the first compiles), then cheap
    settings = sim.component(PBF)
    assert (settings.iterations, settings.chebyshev) == (3, 0.8)   # configured again after it
    info = sim.last_step
    assert math.isfinite(info.density_error) and info.density_error >= 0.0
    assert not info.slow_motion                  # it gives up iterations, not time


def test_a_forced_level_is_the_ladders_settings_for_that_frame():
    forced, by_hand = pool(), pool()
    for _ in range(3):
        forced.step(1 / 60)
        by_hand.step(1 / 60)
    forced.step(1 / 60, quality=1)
    settings = by_hand.component(PBF)
    assert settings.quality_ladder()[1][0] == {"iterations": 2, "chebyshev": 0.0}
    settings.iterations, settings.chebyshev = 2, 0.0
    by_hand.step(1 / 60)
    settings.iterations, settings.chebyshev = 3, 0.8
    assert np.array_equal(forced.positions, by_hand.positions)
    assert forced.step(1 / 60, quality=99).quality == 1        # past the ladder: its last level


def test_dfsph_and_wcsph_ladders():
    sim = pool(preset="balanced")
    ladder = sim.component(DFSPH).quality_ladder()
    assert [values["tolerance"] for values, _ in ladder] == [1.0, 2.0, 3.0]
    assert [values["min_iterations"] for values, _ in ladder] == [2, 1, 1]
    sim.step(1 / 60, quality=2)
    assert sim.last_step.quality == 2 and sim.component(DFSPH).tolerance == 1.0
    water = Simulation(solver="wcsph", domain=(0.4, 0.4), spacing=0.02, budget_ms=1e-6)
    water.add_block((0.0, 0.0), (0.2, 0.2))
    for _ in range(3):
        info = water.step(1 / 600)
    assert info.quality == 0 and math.isnan(info.density_error)   # nothing to give up


def test_a_replay_repeats_the_budgets_decisions_not_its_clock():
    sim = pool(budget_ms=1e-6)
    sim.step(1 / 60)
    log = sim.record_inputs()
    levels = [sim.step(1 / 60).quality for _ in range(5)]
    assert levels[-1] == 1
    assert [c[2].get("quality") for c in log.calls if c[0] == "step"] == levels
    again = replay(log, Simulation)              # no budget of its own: the log's levels
    assert again.budget_ms is None
    assert state_digest(again) == state_digest(sim)


def test_max_substeps_caps_one_frame():
    sim = pool()
    info = sim.step(1 / 60, max_substeps=1)        # the pool takes 2 a frame
    assert (info.substeps, info.slow_motion) == (1, True)
    assert info.simulated < 1 / 60
    assert sim.step(1 / 60).substeps == 2           # the configured cap again
    with pytest.raises(ValueError, match="max_substeps"):
        sim.step(1 / 60, max_substeps=0)


def test_the_budget_holds_in_a_games_own_world(game_world):
    sim = pool(budget_ms=1e-6)
    embed(sim)
    for _ in range(3):
        esper.process(1 / 60)                       # the game's loop, not sim.step
    assert sim.last_step.quality == 1
    assert sim.component(PBF).iterations == 3
