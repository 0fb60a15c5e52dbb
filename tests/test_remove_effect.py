"""``sim.remove_effect(name)``: an effect taken off stops running and costs nothing again, the
water keeps its state, and what the effect changed besides its own components is undone."""
import numpy as np
import pytest

from engine import Simulation
from engine.replay import replay
from systems.core.components import BoundaryParticles, StepControl
from systems.core.regions import Box
from systems.registry import EFFECTS

# each effect a scene keeps (one-shot kicks are never kept), with parameters for a 1.2 × 1 m pool
KEPT = {
    "viscosity": {},
    "emitter": dict(position=(0.2, 0.8), direction=(1.0, 0.0), speed=1.5),
    "drain": dict(lo=(1.0, 0.0), hi=(1.2, 0.3)),
    "gravity": dict(turn=0.5),
    "surface_tension": dict(sigma=0.07),
    "obstacle": dict(shape="circle", centre=(0.6, 0.25), radius=0.1),
    "splash": dict(speed=0.5),
    "trigger": dict(region=Box((0.0, 0.0), (0.4, 0.4)), threshold=0.01),
    "sweep": dict(points=[(0.3, 0.3), (0.9, 0.3)], speed=1.0, radius=0.15),
    "stir": dict(position=(0.6, 0.3)),
    "sleep": {},
}


def pool():
    sim = Simulation(2, domain=(1.2, 1.0), spacing=0.04, solver="dfsph")
    sim.add_block((0.0, 0.0), (1.2, 0.4))
    return sim


def test_every_effect_a_scene_keeps_is_in_the_table():
    kept = {name for name, cls in EFFECTS.items() if not getattr(cls, "one_shot", False)}
    assert kept == set(KEPT)


@pytest.mark.parametrize("name", sorted(KEPT))
def test_a_removed_effect_stops_running(name):
    sim = pool()
    if name != "viscosity":                        # on by default
        sim.add_effect(name, **KEPT[name])
    system = EFFECTS[name].name
    sim.step(1 / 60)
    assert system in sim.timings and name in sim.effects
    sim.remove_effect(name)
    assert name not in sim.effects
    sim.step(1 / 60)
    assert system not in sim.timings
    assert np.all(np.isfinite(sim.positions))
    sim.add_effect(name, **KEPT[name])             # and it can come back
    sim.step(1 / 60)
    assert system in sim.timings


def test_removing_obstacles_takes_their_boundary_and_keeps_the_walls_and_bodies():
    sim = pool()
    boundary = sim.component(BoundaryParticles)
    walls = boundary.position.copy()
    sim.add_effect("obstacle", shape="box", lo=(0.2, 0.1), hi=(0.4, 0.3))
    sim.add_effect("obstacle", shape="circle", centre=(0.8, 0.25), radius=0.1)
    crate = sim.add_body("box", size=(0.3, 0.15), density=500.0, position=(0.6, 0.6))
    sim.remove_effect("obstacle")
    boundary = sim.component(BoundaryParticles)
    assert set(np.unique(boundary.owner)) == {-1, -2}
    kept = boundary.position[boundary.owner == -1]
    assert sorted(map(tuple, kept)) == sorted(map(tuple, walls))
    sim.step(1 / 60)
    assert crate.position[1] < 0.6                 # the body still falls and floats


def test_removing_an_emitter_or_viscosity_gives_back_their_time_step_limits():
    sim = pool()
    control = sim.component(StepControl)
    assert control.viscous_dt < float("inf")
    sim.remove_effect("viscosity")
    assert control.viscous_dt == float("inf")
    sim.add_effect("emitter", **KEPT["emitter"])
    assert control.source_speed == 1.5
    sim.remove_effect("emitter")
    assert control.source_speed == 0.0


def test_removing_an_unknown_or_absent_effect_names_it():
    sim = pool()
    with pytest.raises(ValueError, match="fog"):
        sim.remove_effect("fog")
    with pytest.raises(ValueError, match="drain"):
        sim.remove_effect("drain")
    assert sim.effects == ["viscosity"]


def test_a_replay_repeats_a_removed_effect():
    sim = pool()
    sim.record_inputs()
    sim.add_effect("drain", **KEPT["drain"])
    sim.step(1 / 60)
    sim.remove_effect("drain")
    sim.step(1 / 60)
    again = replay(sim.stop_recording(), Simulation)
    assert again.effects == sim.effects and np.array_equal(again.positions, sim.positions)
