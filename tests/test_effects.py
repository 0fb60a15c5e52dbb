"""Effects and scene files: a scene simulates only the effects it asks for; each effect does
what it says; scene files are checked key by key."""
import json

import numpy as np
import pytest

import systems.density
import systems.viscosity_force
from engine import Simulation, scenes
from engine.scene_file import SceneError, built_in, load
from systems.core.stages import FRAME
from systems.registry import EFFECTS, REGISTRY


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


BASE = """
[simulation]
dim = 2
domain = [1.0, 1.0]
spacing = 0.05
solver = "dfsph"

[[block]]
lo = [0.0, 0.0]
hi = [0.5, 0.5]
"""


def counting(monkeypatch, module, name):
    """Replace ``module.name`` (a kernel a system calls) by a wrapper that counts calls."""
    calls = []
    original = getattr(module, name)

    def wrapper(*args):
        calls.append(1)
        return original(*args)
    monkeypatch.setattr(module, name, wrapper)
    return calls


def test_an_effect_the_scene_does_not_ask_for_does_no_work(tmp_path, monkeypatch):
    calls = counting(monkeypatch, systems.viscosity_force, "explicit_viscosity")
    dry = load(write(tmp_path, BASE))                       # water, but no [effects.viscosity]
    for _ in range(5):
        dry.step(1 / 60)
    assert calls == []
    assert not {"viscosity_force", "viscosity_implicit", "emit", "drain", "gravity_turn",
                "stir"} & set(dry.timings)
    wet = load(write(tmp_path, BASE + "\n[effects.viscosity]\n", "wet.toml"))
    wet.step(1 / 60)
    assert calls and "viscosity_force" in wet.timings and wet.effects == ["viscosity"]


# one [effects.<name>] table per effect, for the BASE scene; an effect added later needs one
EFFECT_TABLES = {
    "viscosity": {},
    "stir": dict(position=[0.25, 0.25], strength=10.0),
    "sweep": dict(points=[[0.1, 0.25], [0.4, 0.25]], speed=1.0, radius=0.15),
    "emitter": dict(position=[0.75, 0.8], direction=[0.0, -1.0], speed=1.0),
    "drain": dict(lo=[0.0, 0.0], hi=[0.2, 0.2]),
    "gravity": dict(vector=[2.0, -9.81], turn=0.5),
    "obstacle": dict(shape="circle", centre=[0.5, 0.25], radius=0.15),
    "surface_tension": dict(sigma=5.0),
    "impulse": dict(region={"lo": [0.0, 0.0], "hi": [0.3, 0.3]}, delta_v=[1.0, 0.0]),
    "blast": dict(centre=[0.25, 0.25], radius=0.3, strength=2.0),
    "trigger": dict(region={"lo": [0.0, 0.0], "hi": [0.5, 0.5]}, threshold=0.01),
    "splash": dict(speed=0.5),
    "sleep": dict(speed=0.05, after=0.5),
}


def toml_value(v):
    """JSON's numbers, strings and arrays are TOML's; a dict is an inline table."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    return json.dumps(v)


def toml_table(name, params):
    """``params`` as an [effects.<name>] table."""
    return f"\n[effects.{name}]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in params.items())


def test_every_effect_has_a_scene_file_table_here():
    assert set(EFFECT_TABLES) == set(EFFECTS)


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_every_effect_names_its_system_and_attaches_from_a_scene_file(tmp_path, name):
    """The effect's table in a scene file attaches it: the scene lists it, its system runs
    (and does not without the table), and three frames give the state bit for bit that
    ``add_effect(name, **table)`` on the same scene built in code gives."""
    cls = EFFECTS[name]
    assert REGISTRY[cls.name] is cls and callable(cls.attach)
    params = EFFECT_TABLES[name]
    from_file = load(write(tmp_path, BASE + toml_table(name, params)))
    dry = load(write(tmp_path, BASE, "dry.toml"))
    in_code = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, solver="dfsph", viscosity=False)
    in_code.add_block((0.0, 0.0), (0.5, 0.5))
    in_code.add_effect(name, **params)
    # a one-shot effect (a kick) acts once and is not kept in the list of what the body simulates
    assert from_file.effects == in_code.effects == ([] if getattr(cls, "one_shot", False) else [name])
    assert dry.effects == []
    for sim in (from_file, dry, in_code):
        sim.step(1 / 60)
    assert cls.name in from_file.timings and cls.name not in dry.timings
    for sim in (from_file, dry, in_code):
        for _ in range(2):
            sim.step(1 / 60)
    assert from_file.count == in_code.count
    for state in ("positions", "velocities", "ids", "gravity"):
        assert np.array_equal(getattr(from_file, state), getattr(in_code, state)), state
    if getattr(cls, "stage", None) == FRAME:              # it reads the water once a frame and changes nothing
        assert np.array_equal(from_file.positions, dry.positions)
    else:                               # it did something
        assert not np.array_equal(from_file.positions, dry.positions)


def test_the_emitter_delivers_its_rate_and_the_drain_removes_what_enters(tmp_path):
    sim = Simulation(dim=2, domain=(2.0, 1.0), spacing=0.05, solver="dfsph")
    sim.add_block((0.0, 0.0), (0.5, 0.2))
    n0 = sim.count
    nozzle = sim.add_effect("emitter", position=(0.3, 0.6), direction=(1.0, 0.0), speed=2.0,
                            width=0.2)
    drain = sim.add_effect("drain", lo=(1.6, 0.0), hi=(2.0, 1.0))
    sim.step(1 / 60)
    compiled = len(systems.density.compute_density.signatures)
    seconds = 1.0 + 1 / 60
    for _ in range(60):
        sim.step(1 / 60)
    rate = nozzle.rate(sim.spacing, 2)                      # 2 m/s × 0.2 m / 0.05² m² = 160 /s
    assert rate == pytest.approx(160.0)
    assert nozzle.emitted == pytest.approx(rate * seconds, abs=4 * 4)    # within a row or so
    assert sim.count == n0 + nozzle.emitted - drain.removed
    assert len(np.unique(sim.ids)) == sim.count
    for _ in range(120):
        sim.step(1 / 60)
    assert drain.removed > 0                                # the jet reached the drain
    x = sim.positions
    inside = np.all((x >= drain.lo) & (x <= drain.hi), axis=1)
    assert inside.sum() < 2 * 4           # at most what one substep's motion carried in
    assert np.all(np.isfinite(x))
    assert len(systems.density.compute_density.signatures) == compiled    # no recompile


def test_turning_gravity_turns_at_its_rate():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, solver="pbf")
    sim.add_block((0.0, 0.0), (1.0, 0.3))
    sim.add_effect("gravity", vector=(0.0, -9.81), turn=0.5)
    for _ in range(60):
        sim.step(1 / 60)
    g = sim.gravity
    assert np.linalg.norm(g) == pytest.approx(9.81)
    angle = np.arctan2(g[1], g[0]) - np.arctan2(-1.0, 0.0)
    assert angle == pytest.approx(0.5 * sim.time, rel=1e-6)


@pytest.mark.parametrize("name", sorted(built_in()))
def test_built_in_scene_files_run(name):
    sim = scenes.build(name)
    for _ in range(10):
        sim.step(1 / 60)
    assert np.all(np.isfinite(sim.positions)) and sim.count > 0


BAD = [
    ("[wat]\n" + BASE, "unknown table [wat]"),
    (BASE.replace("spacing = 0.05", "spacing = 0.05\nspeling = 1"), "[simulation] unknown key 'speling'"),
    (BASE.replace("spacing = 0.05", "spacing = -0.05"), "[simulation]: spacing must be > 0"),
    (BASE.replace('solver = "dfsph"', 'solver = "magic"'), "[simulation]: unknown solver 'magic'"),
    (BASE.replace("hi = [0.5, 0.5]", "hi = [0.5, 0.5]\nsize = 3"), "[[block]] #1 unknown key 'size'"),
    (BASE.replace("lo = [0.0, 0.0]\n", ""), "[[block]] #1 needs 'lo'"),
    (BASE.replace("hi = [0.5, 0.5]", "hi = [5.5, 5.5]\nlo = [3.0, 3.0]").replace("lo = [0.0, 0.0]\n", ""),
     "[[block]] #1: block"),
    (BASE + "\n[effects.fairy_dust]\n", "unknown effect [effects.fairy_dust]"),
    (BASE + "\n[effects.drain]\nlo = [0.0, 0.0]\nhi = [0.1, 0.1]\nsize = 2\n", "[effects.drain] unknown key 'size'"),
    (BASE + "\n[effects.drain]\nlo = [0.5, 0.5]\nhi = [0.1, 0.1]\n", "[effects.drain]: drain hi"),
    (BASE + "\n[effects.emitter]\nposition = [5.0, 5.0]\n", "[effects.emitter]: emitter position"),
    ("[simulation\n", "not valid TOML"),
    ("block = [1]\n" + BASE.replace("[[block]]\nlo = [0.0, 0.0]\nhi = [0.5, 0.5]\n", ""),
     "[[block]] #1 must be a table"),
    ("effects = 3\n" + BASE, "[effects] must be a table"),
    (BASE.replace("[[block]]", "[scene]\nname = 1\n\n[[block]]"), "[scene] name must be a string"),
    (BASE.replace("[[block]]", "[scene]\ntitle = 'x'\n\n[[block]]"), "[scene] unknown key 'title'"),
    (BASE.replace("lo = [0.0, 0.0]", 'lo = "ab"'), "[[block]] #1 lo must be a list of numbers"),
    (BASE + "\n[effects.emitter]\nposition = [0.5, 0.8]\non = 'no'\n", "on must be True or False"),
    (BASE + "\n[effects.obstacle]\nshape = 'polygon'\npoints = [[0.6, 0.6], [0.6, 0.6], [0.61, 0.61]]\n",
     "3 distinct points"),
    (BASE + "\n[effects.obstacle]\nshape = 'circle'\ncentre = [0.7, 0.7]\nradius = 0.02\n",
     "thinner than the kernel radius"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_scene_files_name_the_file_table_and_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as error:
        load(path)
    assert str(path) in str(error.value) and message in str(error.value)


@pytest.mark.parametrize("shape", ["box", "polygon"])
@pytest.mark.parametrize("solver", ["wcsph", "dfsph", "pbf"])
def test_no_leak_through_an_obstacle_wall_from_a_fast_jet(solver, shape):
    """A wall one kernel radius thick spans the tank floor to ceiling; a 15 m/s jet and a dam
    break hit it; no particle ever gets inside it or past it."""
    sim = Simulation(dim=2, domain=(2.0, 1.0), spacing=0.05, solver=solver)
    sim.add_block((0.0, 0.0), (0.5, 0.8))
    wall = dict(lo=(1.2, 0.0), hi=(1.2 + sim.h, 1.0))
    if shape == "box":
        obstacles = sim.add_effect("obstacle", shape="box", **wall)
    else:       # the same wall as an outline whose corners lie on the floor and the ceiling
        x0, x1 = wall["lo"][0], wall["hi"][0]
        obstacles = sim.add_effect("obstacle", shape="polygon",
                                   points=[(x0, 0.0), (x1, 0.0), (x1, 1.0), (x0, 1.0)])
    sim.add_effect("emitter", position=(0.3, 0.9), direction=(1.0, -0.2), speed=15.0, width=0.1)
    from systems.obstacle import signed_distances
    for _ in range(90):
        sim.step(1 / 60)
        x = sim.positions
        assert np.all(np.isfinite(x))
        assert x[:, 0].max() < wall["lo"][0] + 1e-9                  # nobody past the wall
        d = np.empty(len(x))
        signed_distances(x, len(x), obstacles.kinds, obstacles.params, obstacles.first,
                         obstacles.last, obstacles.vertices, d)
        assert d.min() > -1e-9                                        # nobody inside


def test_obstacles_remove_the_fluid_they_cover_and_the_water_flows_around():
    sim = scenes.build("obstacles")
    from systems.obstacle import Obstacles, signed_distances
    obstacles = sim.components_of(Obstacles)
    assert len(obstacles.kinds) == 3
    d = np.empty(sim.count)
    x = sim.positions
    signed_distances(x, len(x), obstacles.kinds, obstacles.params, obstacles.first,
                     obstacles.last, obstacles.vertices, d)
    assert d.min() >= 0.0
    for _ in range(90):
        sim.step(1 / 60)
    assert sim.positions[:, 0].max() > 1.8          # past the rock (centre 1.5, radius 0.2)


@pytest.mark.parametrize("shape", [dict(shape="circle", centre=(0.5, 0.15), radius=0.1),
                                   dict(shape="box", lo=(0.4, 0.0), hi=(0.6, 0.2)),
                                   dict(shape="polygon", points=[(0.4, 0.0), (0.6, 0.0), (0.5, 0.25)])])
def test_obstacles_keep_a_float32_body_out_as_they_keep_a_float64_one(shape):
    """The game pool is float32: its obstacles compile, and the water stays out of them."""
    from systems.obstacle import Obstacles, signed_distances
    sims = {}
    for dtype in ("float32", "float64"):
        sim = Simulation(dim=2, domain=(1.0, 0.6), spacing=0.025, solver="pbf", dtype=dtype)
        sim.add_block((0.0, 0.0), (0.3, 0.4))
        sim.add_effect("obstacle", **shape)
        for _ in range(30):
            sim.step(1 / 60)
        obstacles = sim.components_of(Obstacles)
        d = np.empty(sim.count)
        signed_distances(sim.positions.astype(np.float64), sim.count, obstacles.kinds,
                         obstacles.params, obstacles.first, obstacles.last, obstacles.vertices, d)
        assert d.min() >= -0.1 * sim.spacing, dtype
        sims[dtype] = sim
    assert sims["float32"].positions[:, 0].max() > 0.65      # it flowed past


def test_bad_obstacles_are_refused():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, solver="wcsph")
    for params, message in [(dict(shape="blob"), "shape"),
                            (dict(shape="circle", centre=(0.5, 0.5), radius=-1.0), "radius"),
                            (dict(shape="box", lo=(0.5, 0.5), hi=(0.4, 0.9)), "hi"),
                            (dict(shape="polygon", points=[(0, 0), (1, 1)]), "3 distinct points"),
                            (dict(shape="polygon", points=[(0.2, 0.2), (0.4, 0.4), (0.6, 0.6)]), "area"),
                            (dict(shape="polygon", points=[(0.5, 0.0), (0.53, 0.0), (0.53, 1.0),
                                                           (0.5, 1.0)]), "thinner")]:
        with pytest.raises((ValueError, TypeError), match=message):
            sim.add_effect("obstacle", **params)


def test_a_moving_paddle_makes_waves_and_lets_nobody_inside():
    sim = scenes.build("wave_maker")
    from systems.obstacle import Obstacles, signed_distances
    obstacles = sim.components_of(Obstacles)
    calm = sim.positions[:, 1].max()
    highest = moved = 0.0
    for _ in range(120):
        sim.step(1 / 60)
        x = sim.positions
        d = np.empty(len(x))
        signed_distances(x, len(x), obstacles.kinds, obstacles.params, obstacles.first,
                         obstacles.last, obstacles.vertices, d)
        assert d.min() > -1e-9 and np.all(np.isfinite(x))
        highest = max(highest, x[x[:, 0] > 1.0, 1].max())
        moved = max(moved, abs(obstacles.offset[0, 0]))
    assert moved > 0.19                               # the paddle swung its 0.2 m
    assert highest > calm + 0.05                      # a wave ran down the tank


def test_a_moving_obstacle_added_later_starts_from_its_own_rest_position():
    sim = Simulation(dim=2, domain=(2.0, 1.0), spacing=0.05, solver="pbf")
    sim.add_block((0.0, 0.0), (2.0, 0.3))
    first = sim.add_effect("obstacle", shape="circle", centre=(0.5, 0.6), radius=0.1,
                           amplitude=(0.2, 0.0), period=1.0)
    for _ in range(50):
        sim.step(1 / 60)
    sim.add_effect("obstacle", shape="circle", centre=(1.5, 0.6), radius=0.1,
                   amplitude=(0.2, 0.0), period=1.0)
    sim.step(1 / 60)
    assert abs(first.offset[1, 0]) < 0.2 * 2 * np.pi / 60 * 1.01     # one frame of motion
