"""Scenes as data: a TOML file (read with the standard library's ``tomllib``) declares a scene.

::

    # fountain.toml
    [simulation]                 # keyword arguments of engine.Simulation
    dim = 2
    domain = [3.0, 2.0]
    spacing = 0.04
    preset = "balanced"

    [[block]]                    # Simulation.add_block, once per table
    lo = [0.0, 0.0]
    hi = [3.0, 0.3]
    hydrostatic = true

    [effects.emitter]            # Simulation.add_effect(name, **table), one table per effect
    position = [0.2, 0.9]
    direction = [1.0, 0.5]
    speed = 3.0

    [effects.drain]
    lo = [2.7, 0.0]
    hi = [3.0, 0.5]

An effect used more than once (obstacles) is an array of tables, ``[[effects.obstacle]]``.
Floating bodies (docs/bodies.md) are ``[[body]]`` tables, the keyword arguments of
``Simulation.add_body``, added after the blocks (so the water inside them is removed)::

    [[body]]
    shape = "box"
    size = [0.5, 0.25]
    density = 500.0
    position = [1.5, 0.3]

Only the effects listed run: a scene without ``[effects.viscosity]`` simulates no viscosity,
whatever its material. Every unknown table or key and every bad value raises a ``SceneError``
naming the file, the table and the key. The built-in scenes are such files in
``engine/scene_files/``; ``engine.scenes.build(name_or_path, **overrides)`` loads them, and
``overrides`` replace ``[simulation]`` keys (``particles=N`` picks the spacing that fills the
blocks with about N particles).
"""
import inspect
import math
import pathlib
import tomllib

from systems.registry import EFFECTS

from .simulation import Simulation

BUILT_IN = pathlib.Path(__file__).with_name("scene_files")
TABLES = ("simulation", "block", "body", "effects", "scene")


class SceneError(ValueError):
    """A scene file that cannot be built: says which file, table and key."""


def _parameters(function):
    return [p for p in inspect.signature(function).parameters if p != "self"]


def built_in() -> dict[str, pathlib.Path]:
    """{name: path} of the scene files shipped in engine/scene_files."""
    return {p.stem: p for p in sorted(BUILT_IN.glob("*.toml"))}


def read(path):
    """The scene file's tables, checked for unknown tables and keys."""
    path = pathlib.Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror})") from None
    except tomllib.TOMLDecodeError as error:
        raise SceneError(f"{path}: not valid TOML ({error})") from None
    for table in data:
        if table not in TABLES:
            raise SceneError(f"{path}: unknown table [{table}]; known: {list(TABLES)}")
    sim = data.get("simulation", {})
    if not isinstance(sim, dict):
        raise SceneError(f"{path}: [simulation] must be a table")
    known = _parameters(Simulation.__init__)
    for key in sim:
        if key not in known:
            raise SceneError(f"{path}: [simulation] unknown key {key!r}; known: {known}")
    scene = data.get("scene", {})
    if not isinstance(scene, dict):
        raise SceneError(f"{path}: [scene] must be a table")
    for key, value in scene.items():
        if key != "name":
            raise SceneError(f"{path}: [scene] unknown key {key!r}; known: ['name']")
        if not isinstance(value, str):
            raise SceneError(f"{path}: [scene] name must be a string, got {value!r}")
    blocks = data.get("block", [])
    if not isinstance(blocks, list) or not blocks:
        raise SceneError(f"{path}: needs at least one [[block]] table")
    block_keys = _parameters(Simulation.add_block)
    for k, block in enumerate(blocks):
        if not isinstance(block, dict):
            raise SceneError(f"{path}: [[block]] #{k + 1} must be a table, got {block!r}")
        for key in block:
            if key not in block_keys:
                raise SceneError(f"{path}: [[block]] #{k + 1} unknown key {key!r}; known: {block_keys}")
        for key in ("lo", "hi"):
            if key not in block:
                raise SceneError(f"{path}: [[block]] #{k + 1} needs {key!r}")
            corner = block[key]
            if not (isinstance(corner, list) and corner
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in corner)):
                raise SceneError(f"{path}: [[block]] #{k + 1} {key} must be a list of numbers, got {corner!r}")
    bodies = data.get("body", [])
    if not isinstance(bodies, list) or not all(isinstance(b, dict) for b in bodies):
        raise SceneError(f"{path}: [[body]] must be tables")
    body_keys = _parameters(Simulation.add_body)
    for k, body in enumerate(bodies):
        for key in body:
            if key not in body_keys:
                raise SceneError(f"{path}: [[body]] #{k + 1} unknown key {key!r}; known: {body_keys}")
        if "shape" not in body:
            raise SceneError(f"{path}: [[body]] #{k + 1} needs 'shape'")
    effects = data.get("effects", {})
    if not isinstance(effects, dict):
        raise SceneError(f"{path}: [effects] must be a table of [effects.<name>] tables")
    for name, tables in effects.items():
        if name not in EFFECTS:
            raise SceneError(f"{path}: unknown effect [effects.{name}]; known: {sorted(EFFECTS)}")
        if isinstance(tables, dict):
            tables = [tables]
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise SceneError(f"{path}: [effects.{name}] must be a table (or [[effects.{name}]] tables)")
        keys = [p for p in inspect.signature(EFFECTS[name].attach).parameters if p != "sim"]
        for params in tables:
            for key in params:
                if key not in keys:
                    raise SceneError(f"{path}: [effects.{name}] unknown key {key!r}; known: {keys}")
    return data


def load(path: str | pathlib.Path, **overrides) -> Simulation:
    """Build the Simulation a scene file describes; ``overrides`` replace [simulation] keys."""
    path = pathlib.Path(path)
    data = read(path)
    options = dict(data.get("simulation", {}))
    particles = overrides.pop("particles", None)
    options.update(overrides)
    if particles is not None:
        options["spacing"] = _spacing_for(particles, data["block"], options, path)
    effects = data.get("effects", {})
    options.setdefault("viscosity", "viscosity" in effects)
    if "viscosity" in effects:            # attached by Simulation itself, with its solver
        if isinstance(effects["viscosity"], list):
            raise SceneError(f"{path}: [effects.viscosity] can be given once")
        if "solver" in effects["viscosity"]:
            options.setdefault("viscosity_solver", effects["viscosity"]["solver"])
    sim = _build(path, "[simulation]", lambda: Simulation(**options))
    for k, block in enumerate(data["block"]):
        _build(path, f"[[block]] #{k + 1}", lambda block=block: sim.add_block(**block))
    for k, body in enumerate(data.get("body", [])):
        _build(path, f"[[body]] #{k + 1}", lambda body=body: sim.add_body(**body))
    for name, tables in effects.items():
        if name == "viscosity":
            continue
        for params in [tables] if isinstance(tables, dict) else tables:
            _build(path, f"[effects.{name}]", lambda name=name, params=params: sim.add_effect(name, **params))
    sim.scene_name = data.get("scene", {}).get("name", path.stem)
    return sim


def _build(path, table, make):
    try:
        return make()
    except (ValueError, TypeError) as error:
        raise SceneError(f"{path}: {table}: {error}") from None


def _spacing_for(particles, blocks, options, path):
    if isinstance(particles, bool) or not isinstance(particles, int) or particles < 1:
        raise SceneError(f"{path}: particles must be a positive int, got {particles!r}")
    extents = [[high - low for low, high in zip(b["lo"], b["hi"])] for b in blocks]
    volume = sum(math.prod(e) for e in extents)
    dim = len(extents[0])
    s = (volume / particles) ** (1.0 / dim)
    while sum(math.prod(math.floor(x / s + 1e-9) for x in e) for e in extents) < particles:
        s *= 0.998
    return s
