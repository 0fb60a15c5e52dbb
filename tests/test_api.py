"""The public API: stable names, accessors, and a clear exception for every bad argument that
leaves the simulation exactly as it was."""
import math

import numpy as np
import pytest

import engine
from engine import Simulation, materials, presets, scenes


def snapshot(sim):
    return (sim.count, sim.time, sim.positions.tobytes(), sim.velocities.tobytes(),
            sim.ids.tobytes(), sim.sound_speed)


def test_the_documented_api():
    sim = Simulation(dim=2, domain=(4.0, 3.0), spacing=0.02, solver="wcsph")
    n = sim.add_block(lo=(0.0, 0.0), hi=(1.0, 2.0), material="water")
    assert n == 50 * 100 == sim.count
    sim.step(1 / 60)
    assert sim.time == pytest.approx(1 / 60)
    for arr, shape in ((sim.positions, (n, 2)), (sim.velocities, (n, 2)),
                       (sim.densities, (n,)), (sim.pressures, (n,)), (sim.ids, (n,))):
        assert arr.shape == shape
    sim.positions[:] = -1                     # a copy: the simulation is untouched
    assert sim.positions.min() >= 0
    assert set(scenes.SCENES) >= {"dam_break", "pool_at_rest"}
    assert scenes.build("dam_break", spacing=0.1, solver="wcsph").count == 10 * 20
    assert scenes.dam_break(dim=3, spacing=0.1, solver="wcsph").count == 10 * 20 * 6


def test_particles_sets_the_spacing_for_about_that_many():
    sim = scenes.build("dam_break", particles=5000, solver="wcsph")
    assert 5000 <= sim.count < 1.03 * 5000
    sim = scenes.build("dam_break", particles=8000, dim=3, solver="wcsph")
    assert 8000 <= sim.count < 1.1 * 8000


def test_the_default_is_the_game_preset_and_a_named_solver_keeps_its_own_defaults():
    sim = Simulation()
    assert (sim.preset, sim.solver) == (presets.DEFAULT_PRESET, "pbf") == ("fast", "pbf")
    assert (sim.cfl, sim.max_substeps) == (0.5, 4)
    assert (sim.solver_settings.iterations, sim.solver_settings.chebyshev) == (3, 0.8)
    assert (Simulation(solver="pbf").solver_settings.iterations,
            Simulation(solver="pbf").solver_settings.chebyshev) == (4, 0.0)
    dfsph = Simulation(solver="dfsph")          # not the fast preset's, nor balanced's
    assert dfsph.preset is None
    assert (dfsph.cfl, dfsph.max_substeps) == (presets.SOLVER_DEFAULTS["dfsph"]["cfl"],
                                               presets.SOLVER_DEFAULTS["dfsph"]["max_substeps"])
    assert Simulation(solver="wcsph").solver == "wcsph"
    assert scenes.build("dam_break", spacing=0.1).solver == "pbf"


def test_water_is_the_default_material_with_viscosity_on():
    sim = Simulation()
    assert sim.material == materials.MATERIALS["water"]
    assert sim.rest_density == 1000.0 and sim.material.viscosity == 1e-3


def test_custom_stiffness_fixes_the_sound_speed():
    honey = materials.FluidMaterial("stiff", 1400.0, viscosity=1.0, stiffness=400.0)
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, material=honey, solver="wcsph")
    sim.add_block((0, 0), (0.5, 0.5))
    assert sim.sound_speed == pytest.approx(20.0)


def test_a_block_partly_outside_is_clipped_and_one_wholly_outside_raises():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.1, solver="wcsph")
    assert sim.add_block((-0.5, -0.5), (0.5, 0.5)) == 25
    assert sim.positions.min() > 0
    before = snapshot(sim)
    with pytest.raises(ValueError, match="outside the domain"):
        sim.add_block((2.0, 2.0), (3.0, 3.0))
    assert snapshot(sim) == before


BAD_CONSTRUCTORS = [
    (dict(dim=4), "dim"), (dict(dim=True), "dim"), (dict(domain=(1.0,)), "domain"),
    (dict(domain=(1.0, -2.0)), "domain"), (dict(domain=(1.0, math.nan)), "domain"),
    (dict(spacing=0.0), "spacing"), (dict(spacing=-0.1), "spacing"),
    (dict(spacing=math.inf), "spacing"), (dict(spacing="0.1"), "spacing"),
    (dict(h=0.0), "h"), (dict(h=-1.0), "h"), (dict(h=0.001), "h"),
    (dict(solver="sph9000"), "solver"), (dict(material="lava"), "material"),
    (dict(gravity=(0.0, math.nan)), "gravity"), (dict(gravity=(0.0, 1.0, 2.0)), "gravity"),
    (dict(cfl=0.0), "cfl"), (dict(cfl=2.0), "cfl"), (dict(max_substeps=0), "max_substeps"),
    (dict(max_substeps=2.5), "max_substeps"), (dict(state_equation="ideal_gas"), "state_equation"),
    (dict(sound_speed=-3.0), "sound_speed"), (dict(artificial_viscosity=-1.0), "artificial_viscosity"),
    (dict(restitution=1.5), "restitution"), (dict(friction=-0.1), "friction"),
    (dict(density_kernel="gauss"), "density_kernel"), (dict(capacity=-1), "capacity"),
    (dict(max_dt=0.0), "max_dt"), (dict(xsph=-0.1), "xsph"), (dict(preset="warp"), "preset"),
    (dict(solver="pbf", solver_options=dict(iterations=0)), "iterations"),
    (dict(solver="dfsph", solver_options=dict(tolerance=-1.0)), "tolerance"),
    (dict(solver_options=[1, 2]), "solver_options"),
    (dict(dtype="float16"), "dtype"), (dict(dtype=int), "dtype"),
    (dict(viscosity_solver="magic"), "viscosity_solver"),
]


@pytest.mark.parametrize("kwargs,name", BAD_CONSTRUCTORS)
def test_bad_constructor_arguments_name_the_problem(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=name):
        Simulation(**kwargs)


def bad_calls(sim):
    return [
        (lambda: sim.add_block((0, 0), (0.5,)), "hi"),
        (lambda: sim.add_block((0.5, 0.5), (0.2, 0.9)), "hi"),
        (lambda: sim.add_block((0, 0), (math.nan, 0.5)), "hi"),
        (lambda: sim.add_block((0, 0), (0.5, 0.5), material="lava"), "material"),
        (lambda: sim.add_block((0, 0), (0.5, 0.5), material=materials.FluidMaterial("oil", 900.0)), "material"),
        (lambda: sim.add_block((0, 0), (0.5, 0.5), velocity=(1.0,)), "velocity"),
        (lambda: sim.add_block((0, 0), (0.01, 0.5)), "thinner"),
        (lambda: sim.add_particles(np.zeros((3, 3))), "positions"),
        (lambda: sim.add_particles([[0.5, math.nan]]), "NaN"),
        (lambda: sim.add_particles([[0.5, 2.0]]), "outside the domain"),
        (lambda: sim.add_particles([[0.5, 0.5]], [[0.0, 0.0], [1.0, 1.0]]), "velocities"),
        (lambda: sim.add_particles([[0.5, 0.5]], [[0.0, math.inf]]), "velocities"),
        (lambda: sim.step(math.inf), "frame_dt"), (lambda: sim.step(-1 / 60), "frame_dt"),
        (lambda: sim.step(math.nan), "frame_dt"), (lambda: sim.step("fast"), "frame_dt"),
        (lambda: sim.tick("teleport"), "system"), (lambda: sim.tick("density", -1.0), "dt"),
        (lambda: sim.tick("density", math.nan), "dt"),
        (lambda: sim.add_block((0, 0), (0.5, 0.5), hydrostatic="yes"), "hydrostatic"),
        (lambda: sim.add_particles([0.5, 0.5]), "positions"),
        (lambda: sim.add_particles([["a", "b"]]), "positions"),
        (lambda: sim.component(int), "no int"), (lambda: sim.component("Position"), "component"),
        (lambda: engine.embed(sim, "first"), "priority"), (lambda: engine.embed(42), "Simulation"),
        (lambda: sim.stir((math.nan, 0.5)), "position"),
        (lambda: sim.stir((0.5, 0.5), radius=0.0), "radius"),
        (lambda: sim.stir((0.5, 0.5), velocity=(1.0,)), "velocity"),
        (lambda: sim.stir((0.5, 0.5), mode="swirl"), "mode"),
        (lambda: sim.stir((0.5, 0.5), strength=-1.0), "strength"),
        (lambda: scenes.build("atlantis"), "scene"),
        (lambda: scenes.build("dam_break", particles=-5), "particles"),
        (lambda: materials.FluidMaterial("neg", -1.0), "rest_density"),
        (lambda: materials.FluidMaterial("neg", 1000.0, viscosity=-1.0), "viscosity"),
    ]


def test_bad_calls_name_the_problem_and_change_nothing():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, solver="wcsph")
    sim.add_block((0.0, 0.0), (0.5, 0.5))
    sim.step(1 / 60)
    before = snapshot(sim)
    for call, name in bad_calls(sim):
        with pytest.raises((ValueError, TypeError), match=name):
            call()
        assert snapshot(sim) == before, name
    assert sim.stirrer is None
