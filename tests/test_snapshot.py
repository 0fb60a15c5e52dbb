"""Snapshots continue exactly: a simulation snapshotted or saved at frame N, restored or loaded
(in this process and in a fresh one), and run N more frames is bit-identical to the same
simulation run 2N frames without stopping — for every solver, with effects on, several
materials, implicit viscosity, 2D and 3D, float64 and float32. Plus what restoring in place
means: the same component objects (an embedding game world sees the restored state), any
capacity, the stirrer relinked, rollback repeatable, and a simulation built otherwise refused."""
import pathlib
import subprocess
import sys

import esper
import numpy as np
import pytest

from engine import Simulation, SnapshotError, embed, scenes
from engine.snapshot import Snapshot
from systems.core.components import Phase, Position, Stirrer
from systems.core.materials import FluidMaterial
from systems.core.regions import Box
from systems.viscosity_implicit import ImplicitViscosity

ROOT = pathlib.Path(__file__).resolve().parents[1]


def state(sim):
    """What must come out bit-identical."""
    return [sim.positions, sim.velocities, sim.densities, sim.pressures, sim.ids,
            np.array([sim.time])]


def identical(a, b):
    return len(a) == len(b) and all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a, b))


def small_pbf(**options):
    sim = Simulation(dim=2, domain=(1.0, 0.8), spacing=0.03, preset="fast", **options)
    sim.add_block((0.0, 0.0), (0.6, 0.5))
    return sim


def pool_with_game_effects():
    """The swept pool with a trigger, splash events and an impulse queued at the snapshot."""
    sim = scenes.build("pool", particles=400, preset="fast")
    sim.add_trigger(Box((0.2, 0.0), (0.6, 0.9)), threshold=0.05, name="basin")
    sim.add_effect("splash", speed=0.5)
    return sim


def stirred_wcsph():
    sim = scenes.build("dam_break", particles=200, solver="wcsph")
    sim.stir((0.3, 0.4), (1.5, 0.0), radius=0.3)
    return sim


def water_and_syrup():
    """Two materials in one DFSPH body, implicit viscosity doing real CG iterations (its warm
    start is not zero), the syrup a material no table names."""
    sim = Simulation(dim=2, domain=(1.0, 0.8), spacing=0.03, solver="dfsph", viscosity_solver="implicit")
    sim.add_block((0.0, 0.0), (0.5, 0.5))
    sim.add_block((0.6, 0.0), (0.9, 0.3), material=FluidMaterial("syrup", 1200.0, viscosity=100.0))
    return sim


def tiny_3d_float32():
    sim = Simulation(dim=3, domain=(0.5, 0.5, 0.3), spacing=0.05, solver="dfsph", dtype="float32")
    sim.add_block((0.0, 0.0, 0.0), (0.25, 0.3, 0.3))
    return sim


# name: (builder, N, what to do at the snapshot frame before taking it)
CASES = {
    "pbf_fast_100_frames": (small_pbf, 100, None),
    "wcsph_stirred": (stirred_wcsph, 4, None),
    "dfsph_two_materials_implicit_viscosity": (water_and_syrup, 8, None),
    "dfsph_fountain_emitter_drain": (lambda: scenes.build("fountain", particles=300), 15, None),
    "dfsph_moving_obstacle": (lambda: scenes.build("wave_maker", particles=700), 8, None),
    "dfsph_surface_tension": (lambda: scenes.build("drop", particles=200), 8, None),
    "dfsph_gravity_turn_viscosity": (lambda: scenes.build("tilt", particles=300), 8, None),
    "pbf_pool_sweep_trigger_splash_impulse": (
        pool_with_game_effects, 8,
        lambda sim: sim.apply_impulse(Box((0.0, 0.0), (1.0, 1.0)), (0.0, 1.5))),
    "dfsph_3d_float32": (tiny_3d_float32, 6, None),
}


class Run:
    """One case: run N frames, snapshot and save, run N more (the reference)."""

    def __init__(self, name, directory):
        build, self.frames, before = CASES[name]
        self.build = build
        self.sim = build()
        for _ in range(self.frames):
            self.sim.step()
        if before is not None:
            before(self.sim)
        self.snap = self.sim.snapshot()
        self.file = directory / f"{name}.npz"
        self.sim.save(self.file)
        for _ in range(self.frames):
            self.sim.step()
        self.reference = state(self.sim)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    directory = tmp_path_factory.mktemp("snapshots")
    return {name: Run(name, directory) for name in CASES}


@pytest.mark.parametrize("name", list(CASES))
def test_restoring_into_the_same_simulation_continues_exactly(runs, name):
    run = runs[name]
    run.sim.restore(run.snap)
    for _ in range(run.frames):
        run.sim.step()
    assert identical(state(run.sim), run.reference)


@pytest.mark.parametrize("name", list(CASES))
def test_a_loaded_file_continues_exactly(runs, name):
    run = runs[name]
    loaded = Simulation.load(run.file)
    assert loaded.effects == run.sim.effects and loaded.materials == run.sim.materials
    for _ in range(run.frames):
        loaded.step()
    assert identical(state(loaded), run.reference)
    loaded.close()


@pytest.mark.parametrize("name", ["pbf_fast_100_frames", "pbf_pool_sweep_trigger_splash_impulse"])
def test_the_reference_is_the_run_that_never_stopped(runs, name):
    """Taking a snapshot and saving changes nothing in the run: 2N frames straight through."""
    run = runs[name]
    build, frames, before = CASES[name]
    straight = build()
    for _ in range(frames):
        straight.step()
    if before is not None:
        before(straight)
    for _ in range(frames):
        straight.step()
    assert identical(state(straight), run.reference)


def test_a_fresh_process_continues_exactly(runs, tmp_path):
    """Every case's file loaded and run in a new interpreter (its own numba, its own esper)."""
    script = (
        "import sys, numpy as np\n"
        "from engine import Simulation\n"
        "for path, frames, out in zip(sys.argv[1::3], sys.argv[2::3], sys.argv[3::3]):\n"
        "    s = Simulation.load(path)\n"
        "    for _ in range(int(frames)): s.step()\n"
        "    np.savez(out, *[s.positions, s.velocities, s.densities, s.pressures, s.ids,"
        " np.array([s.time])])\n")
    args = []
    for name, run in runs.items():
        args += [str(run.file), str(run.frames), str(tmp_path / f"{name}.npz")]
    subprocess.run([sys.executable, "-c", script, *args], cwd=ROOT, check=True, timeout=600)
    for name, run in runs.items():
        with np.load(tmp_path / f"{name}.npz", allow_pickle=False) as out:
            got = [out[f"arr_{k}"] for k in range(6)]
        assert identical(got, run.reference), name


# --- rollback and restoring in place ---------------------------------------------------------
def test_rollback_replays_the_same_frames_and_a_snapshot_restores_any_number_of_times():
    sim = small_pbf()
    for _ in range(5):
        sim.step()
    snap = sim.snapshot()
    kept = {k: a.copy() for k, a in snap.arrays.items()}
    for _ in range(10):
        sim.step()
    first = state(sim)
    for _ in range(2):
        sim.restore(snap)
        assert sim.time == snap.time
        for _ in range(10):
            sim.step()
        assert identical(state(sim), first)
    assert all(np.array_equal(kept[k], a) for k, a in snap.arrays.items())   # untouched
    assert not any(a.flags.writeable for a in snap.arrays.values())
    twin = small_pbf()                                    # another one built the same way
    twin.restore(snap)
    for _ in range(10):
        twin.step()
    assert identical(state(twin), first)


def test_restore_keeps_the_component_objects_and_dtypes_and_undoes_growth():
    sim = small_pbf(dtype="float32")
    for _ in range(3):
        sim.step()
    snap = sim.snapshot()
    count, position = sim.count, sim.component(Position)
    capacity = sim._body.fluid.capacity
    sim.add_block((0.7, 0.0), (1.0, 0.7))                 # more rows: the arrays grow
    sim.add_block((0.0, 0.55), (0.6, 0.75), material="honey")    # a Phase, implicit viscosity
    assert sim._body.fluid.capacity > capacity and sim.components_of(Phase) is not None
    sim.restore(snap)
    assert sim.count == count and sim._body.fluid.capacity == capacity
    assert sim.component(Position) is position and position.data.dtype == np.float32
    assert sim.components_of(Phase) is None and sim.components_of(ImplicitViscosity) is None
    assert len(sim.materials) == 1 and "phase" not in sim._body.arrays


def test_restore_relinks_the_stirrer():
    sim = small_pbf()
    sim.stir((0.3, 0.3), (1.0, 0.0))
    sim.step()
    snap = sim.snapshot()
    sim.stop_stirring()
    sim.step()
    sim.restore(snap)
    assert sim.stirrer is not None and sim.stirrer.velocity.tolist() == [1.0, 0.0]
    with sim._body.in_world():
        (_, stirrer), = esper.get_component(Stirrer)
    assert stirrer is sim.stirrer
    sim.stop_stirring()                                   # the relinked entity is the live one
    with sim._body.in_world():
        assert esper.get_component(Stirrer) == []
    bare = sim.snapshot()
    sim.stir((0.3, 0.3))
    sim.restore(bare)
    assert sim.stirrer is None


def test_a_trigger_the_game_holds_is_restored_in_place():
    sim = pool_with_game_effects()
    trigger = sim.add_trigger(Box((0.0, 0.0), (0.3, 0.2)), threshold=1e-3, name="low")
    sim.step()
    snap, reading = sim.snapshot(), trigger.reading
    for _ in range(4):
        sim.step()
    sim.restore(snap)
    assert trigger.reading.count == reading.count and trigger.inside == (reading.volume >= 1e-3)
    sim.remove_trigger(trigger)                           # it is still this simulation's own



def test_an_embedded_simulation_restores_what_the_game_world_sees(game_world):
    sim = small_pbf()
    embed(sim)
    (mirror, position), = esper.get_component(Position)
    for _ in range(3):
        esper.process(1 / 60)
    snap = sim.snapshot()
    for _ in range(5):
        esper.process(1 / 60)
    first = state(sim)
    sim.add_block((0.7, 0.6), (0.95, 0.75), material="honey")   # a Phase, in the game world too
    assert esper.has_component(mirror, Phase)
    sim.restore(snap)
    assert esper.current_world == game_world
    assert not esper.has_component(mirror, Phase)
    assert esper.component_for_entity(mirror, Position) is position is sim.component(Position)
    assert np.array_equal(position.data[:sim.count], snap.arrays[_key(snap, Position)][:sim.count])
    for _ in range(5):
        esper.process(1 / 60)
    assert identical(state(sim), first)
    sim.close()


def _key(snap: Snapshot, kind):
    world = snap.meta["world"]
    fluid = dict(world["entities"])[world["fluid"]]
    name = f"{kind.__module__}:{kind.__qualname__}"
    (node,) = [n for _, n in fluid if n.get("$obj") == name]
    return node["f"]["data"]["$a"]


@pytest.mark.parametrize("other, field", [
    (lambda: Simulation(dim=2, domain=(1.0, 0.8), spacing=0.03, solver="dfsph"), "solver"),
    (lambda: Simulation(dim=2, domain=(1.0, 0.9), spacing=0.03, preset="fast"), "domain_hi"),
    (lambda: Simulation(dim=2, domain=(1.0, 0.8), spacing=0.03, preset="fast", dtype="float32"), "dtype"),
    (lambda: Simulation(dim=3, domain=(1.0, 0.8, 0.5), spacing=0.03, preset="fast"), "dim"),
])
def test_a_simulation_built_otherwise_is_refused_and_left_as_it_was(other, field):
    snap = small_pbf().snapshot()
    sim = other()
    sim.add_block((0.0,) * sim.dim, (0.3,) * sim.dim)
    before = state(sim)
    with pytest.raises(SnapshotError, match=field):
        sim.restore(snap)
    assert identical(state(sim), before)
    with pytest.raises(TypeError):
        sim.restore("not a snapshot")


def test_restoring_compiles_nothing_new():
    from systems.density import compute_density
    sim = small_pbf()
    sim.step()
    before = len(compute_density.signatures)
    snap = sim.snapshot()
    sim.add_block((0.7, 0.0), (1.0, 0.7))
    sim.restore(snap)
    sim.step()
    assert len(compute_density.signatures) == before


def test_entities_made_after_a_restore_get_the_ids_they_got_the_first_time():
    """esper's entity counter is part of the state: a trigger added after a rollback is the
    same entity as before it (triggers fire in entity order)."""
    from systems.trigger import Trigger
    sim = small_pbf()
    snap = sim.snapshot()

    def add():
        sim.add_trigger(Box((0.0, 0.0), (0.2, 0.2)), threshold=1e-3)
        with sim._body.in_world():
            return sorted(e for e, _ in esper.get_component(Trigger))

    first = add()
    sim.restore(snap)
    with sim._body.in_world():
        assert esper.get_component(Trigger) == []
    assert add() == first
