"""Snapshots: the whole state of a Simulation, in memory (rollback, checkpoints) or in a
versioned ``.npz`` file (saved games), from which it continues bit for bit.

What is captured, and why it is complete: every entity of the simulation's own esper world
with every component on it — the fluid entity (particle rows, neighbour lists, grid, walls and
obstacles' boundary particles, the solver's settings and warm-start arrays, each effect's
component), the stirrers' entities, triggers, queued impulses, the event outbox, and whatever
entity a future effect (floating bodies) puts there — walked generically by
``engine.snapshot_codec``, plus esper's entity counter; and the façade's own state: the
clock (time, carried frame time, last step), the effect names, the materials and their
masses, the planned fluid height, the viscosity choice, the stirrer's entity.

A ``Snapshot`` is ``meta`` (a JSON-able dict: format, version, the constructor settings, the
build signature, the clock, the façade state and the world's tree) and ``arrays`` ({key:
read-only array copy}). ``restore`` writes it back in place: the same component objects keep
their identity (esper's queries, a game world the fluid is embedded in, the game's own
references to a trigger all see the restored state), arrays are copied into the ones there
when they fit and replaced by copies of the same dtype otherwise (no recompilation), caches
are emptied. A file is ``meta`` as UTF-8 JSON in a uint8 array plus every array, written
uncompressed (``np.savez``: the float state barely compresses, and speed matters more) and
read back with ``engine.snapshot_files``, which checks all of it before anything is built.
"""
import itertools
import math
import os
import re

import esper
import numpy as np

from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles,
                                     CellGrid, Density, Domain, Fluid, FluidNeighbours, Gravity,
                                     Kernel, ListSkin, Mass, ParticleId, Phase, Position, Pressure,
                                     StepControl, Stirrer, Velocity, WCSPH, Walls)
from systems.core.kernels import DENSITY_KERNELS
from systems.core.materials import FluidMaterial
from systems.xsph import XSPH

from . import snapshot_files
from .schedule import StepInfo
from .snapshot_codec import Decoder, Encoder, SnapshotError, class_key, classes
from .world import WorldSwitch

FORMAT = "flot-snapshot"
VERSION = 1
# the fluid entity's components that FluidBody names as attributes (relinked on restore)
_BODY = {"fluid": Fluid, "kernel": Kernel, "domain": Domain, "gravity": Gravity,
         "control": StepControl, "grid": CellGrid, "neighbours": FluidNeighbours,
         "boundary_neighbours": BoundaryNeighbours, "boundary": BoundaryParticles}
_ARRAYS = {"position": Position, "velocity": Velocity, "mass": Mass, "ids": ParticleId,
           "density": Density, "pressure": Pressure, "acceleration": Acceleration}

__all__ = ["SnapshotError", "Snapshot", "take", "restore", "save", "load", "save_snapshot",
           "load_snapshot", "build", "FORMAT", "VERSION"]


class Snapshot:
    """The whole state of one simulation at one instant: ``meta`` (JSON-able) and ``arrays``
    (read-only copies). Immutable by convention: ``sim.restore`` reads it and never changes it,
    so one snapshot restores any number of times."""
    __slots__ = ("meta", "arrays")

    def __init__(self, meta: dict, arrays: dict[str, np.ndarray]) -> None:
        self.meta = meta
        self.arrays = arrays

    nbytes = property(lambda self: sum(a.nbytes for a in self.arrays.values()),
                      doc="Bytes held by the snapshot's arrays.")
    time = property(lambda self: self.meta["clock"]["time"], doc="Simulated seconds at the snapshot.")

    def __repr__(self):
        return (f"Snapshot(time={self.time:.4f} s, entities={len(self.meta['world']['entities'])}, "
                f"arrays={len(self.arrays)}, {self.nbytes / 1e6:.2f} MB)")


# --- taking ----------------------------------------------------------------------------------
def take(sim) -> Snapshot:
    """Copy the whole state of ``sim`` (see the module docstring)."""
    encoder = Encoder()
    body = sim._body
    with body.in_world():
        entities = []
        for eid, comps in esper._entities.items():
            row = []
            for k, (key, obj) in enumerate(comps.items()):
                alias = None if key is type(obj) else class_key(key, f"entity {eid}")
                row.append([alias, encoder.value(obj, f"e{eid}/{k}.{type(obj).__name__}")])
            entities.append([eid, row])
        world = {"fluid": body.entity, "next_entity": _peek(esper._entity_count),
                 "dead": sorted(esper._dead_entities), "entities": entities}
    p = sim._processor
    clock = {"time": p.time, "carried": p.carried, "frame_dt": p.frame_dt,
             # the first four fields: quality and density_error are the frame budget's, which
             # belongs to the machine (engine/frame_budget.py)
             "last_step": list(p.last_step)[:4], "timings": [[k, v] for k, v in p.timings.items()]}
    facade = {"effects": list(sim._effects.names),
              "stirrer_entity": sim._effects._stirrer_entity,
              "materials": [_material(m) for m in sim._materials.list],
              "masses": [float(m) for m in sim._materials.masses],
              "planned_height": sim._signal.planned_height,
              "viscosity_choice": sim._viscosity_choice,
              "scene_name": getattr(sim, "scene_name", None)}
    meta = {"format": FORMAT, "version": VERSION, "settings": _settings(sim),
            "signature": _signature(sim), "clock": clock, "facade": facade, "world": world}
    return Snapshot(meta, encoder.arrays)


def _peek(counter) -> int:
    """The next id an ``itertools.count`` gives, without taking it."""
    match = re.fullmatch(r"count\((\d+)\)", repr(counter))
    if match is None:
        raise SnapshotError(f"esper's entity counter {counter!r} is not an itertools.count")
    return int(match.group(1))


def _material(m: FluidMaterial) -> dict:
    return {"name": m.name, "rest_density": m.rest_density, "viscosity": m.viscosity,
            "stiffness": m.stiffness}


def _signature(sim) -> dict:
    """What a simulation must share with the snapshot's to take it: how it was built."""
    domain = sim._body.domain
    return {"dim": sim.dim, "solver": sim.solver, "dtype": np.dtype(sim.dtype).name,
            "spacing": sim.spacing, "h": sim.h, "domain_lo": domain.lo.tolist(),
            "domain_hi": domain.hi.tolist(), "density_code": sim._body.kernel.density_code,
            "material": _material(sim._materials.own), "sound_speed": sim._signal.given}


def _settings(sim) -> dict:
    """The ``Simulation(...)`` arguments that rebuild ``sim`` as built (its state then
    comes from the snapshot)."""
    body = sim._body
    lo, hi = body.domain.lo, body.domain.hi
    eos, control = sim._eos, body.control
    walls = body.try_component(Walls)
    xsph = body.try_component(XSPH)
    skin = body.try_component(ListSkin)
    solver_settings = sim._settings if sim.solver != "wcsph" else None
    options = {k: getattr(solver_settings, k) for k in getattr(solver_settings, "OPTIONS", ())}
    kernels = {code: name for name, code in DENSITY_KERNELS.items()}
    return {"dim": sim.dim, "domain": (hi - lo).tolist(), "spacing": sim.spacing,
            "solver": sim.solver, "preset": sim.preset, "h": sim.h,
            "material": _material(sim._materials.own),
            "gravity": body.gravity.vector.tolist(), "cfl": control.cfl,
            "max_substeps": control.max_substeps,
            "max_dt": control.max_dt if math.isfinite(control.max_dt) else None,
            "state_equation": "tait" if eos is not None and eos.gamma == 7.0 else "linear",
            "sound_speed": sim._signal.given,
            "artificial_viscosity": eos.artificial_viscosity if eos is not None else 0.02,
            "restitution": walls.restitution if walls is not None else 0.0,
            "friction": walls.friction if walls is not None else 0.0,
            "density_kernel": kernels[body.kernel.density_code],
            "solver_options": options or None,
            "xsph": xsph.strength if xsph is not None else 0.0,
            "viscosity": sim._viscosity_choice is not None,
            "viscosity_solver": sim._viscosity_choice or "auto",
            "dtype": np.dtype(sim.dtype).name,
            "list_skin": skin.skin / sim.h if skin is not None else 0.0,
            "lattice": body.lattice}


# --- restoring -------------------------------------------------------------------------------
def restore(sim, snap: Snapshot):
    """Put ``snap``'s state into ``sim`` (built the same way: else SnapshotError naming what
    differs). Everything is decoded and checked before anything is written."""
    if not isinstance(snap, Snapshot):
        raise TypeError(f"restore takes a Snapshot, got {type(snap).__name__}")
    meta = snap.meta
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise SnapshotError(f"version: not a version {VERSION} Flot snapshot")
    mine = _signature(sim)
    for key, value in meta["signature"].items():
        if mine.get(key) != value:
            raise SnapshotError(f"{key}: the snapshot's is {value!r}, this simulation's "
                                f"{mine.get(key)!r} (restore into a simulation built the same way)")
    body, world = sim._body, meta["world"]
    if world["fluid"] != body.entity:
        raise SnapshotError(f"world.fluid: entity {world['fluid']}, this simulation's is {body.entity}")
    decoder = Decoder(snap.arrays)
    plan: list[tuple[int, dict]] = []
    with body.in_world():
        for eid, comps in world["entities"]:
            now = esper._entities.get(eid, {})
            table: dict = {}
            for k, (alias, node) in enumerate(comps):
                name = alias if alias is not None else (node.get("$obj") if isinstance(node, dict) else None)
                path = f"entity {eid} {name.rpartition(':')[2] if isinstance(name, str) else k}"
                key = classes().get(name) if isinstance(name, str) else None
                obj = decoder.value(node, now.get(key) if key is not None else None, path)
                key = key or type(obj)
                class_key(type(obj), path)
                if not isinstance(obj, key) or key in table:
                    raise SnapshotError(f"{path}: a {type(obj).__name__} under {key.__name__}")
                table[key] = obj
            plan.append((eid, table))
    tables = dict(plan)
    fluid = tables[body.entity]
    for attr, kind in {**_BODY, **_ARRAYS}.items():
        if not isinstance(fluid.get(kind), kind):
            raise SnapshotError(f"world: the fluid entity has no {kind.__name__} ({attr})")
    stirrer = meta["facade"]["stirrer_entity"]
    if stirrer is not None and Stirrer not in tables.get(stirrer, {}):
        raise SnapshotError(f"facade.stirrer_entity: entity {stirrer} holds no Stirrer")
    materials = _materials(meta["facade"])
    last = StepInfo(*meta["clock"]["last_step"])
    decoder.apply()                                     # from here on nothing can fail
    with body.in_world():
        _install(plan, world["next_entity"], world["dead"])
    _mirror(body, fluid)
    _relink(sim, meta, fluid, tables, materials)
    p, clock = sim._processor, meta["clock"]
    p.time, p.carried, p.frame_dt, p.last_step = clock["time"], clock["carried"], clock["frame_dt"], last
    p.timings = {k: v for k, v in clock["timings"]}


def _materials(facade) -> list[FluidMaterial]:
    try:
        return [FluidMaterial(**m) for m in facade["materials"]]
    except (TypeError, ValueError) as error:
        raise SnapshotError(f"facade.materials: {error}") from None


def _install(plan: list, next_entity: int, dead: list) -> None:
    """Make the current world's entity tables exactly ``plan`` (in its order); keep a
    component type's entity set where its members did not change."""
    entities, components = esper._entities, esper._components
    members: dict[type, list[int]] = {}
    for eid, table in plan:
        for key in table:
            members.setdefault(key, []).append(eid)
    old = dict(components)
    entities.clear()
    entities.update(plan)
    components.clear()
    for key, ids in members.items():
        same = old.get(key)
        components[key] = same if same is not None and same == set(ids) else set(ids)
    esper._dead_entities.clear()
    esper._dead_entities.update(dead)
    esper._entity_count = itertools.count(next_entity)
    esper.clear_cache()


def _mirror(body, fluid: dict):
    """Give each game world the fluid is embedded in the fluid entity's components."""
    for world, entity in body.mirrors:
        if world not in esper.list_worlds():        # the game deleted its world meanwhile
            continue
        with WorldSwitch(world):
            have = esper._entities.get(entity)
            if have is None:
                continue
            for key in [k for k in have if k not in fluid]:
                esper.remove_component(entity, key)
            for key, obj in fluid.items():
                if have.get(key) is not obj:
                    esper.add_component(entity, obj, type_alias=key)


def _relink(sim, meta, fluid: dict, tables: dict, materials):
    """Point the façade's parts at the restored components and set their own state."""
    body, facade = sim._body, meta["facade"]
    for attr, kind in _BODY.items():
        setattr(body, attr, fluid[kind])
    for name, kind in _ARRAYS.items():
        body.arrays[name] = fluid[kind]
    phase = fluid.get(Phase)
    body.arrays.pop("phase", None)
    if phase is not None:
        body.arrays["phase"] = phase
    sim._materials.phase = phase
    sim._materials.list = materials
    sim._materials.masses = list(facade["masses"])
    sim._effects.names = list(facade["effects"])
    stirrer = facade["stirrer_entity"]
    sim._effects._stirrer_entity = stirrer
    sim._effects.stirrer = tables[stirrer][Stirrer] if stirrer is not None else None
    sim._eos = fluid.get(WCSPH)
    if sim.solver == "wcsph":
        sim._settings = sim._eos
    else:
        sim._settings = fluid.get(type(sim._settings), sim._settings)
    sim._signal.eos, sim._signal.solver_settings = sim._eos, sim._settings
    sim._signal.planned_height = facade["planned_height"]
    sim._viscosity_choice = facade["viscosity_choice"]
    if facade["scene_name"] is not None:
        sim.scene_name = facade["scene_name"]


# --- files -----------------------------------------------------------------------------------
def save(sim, path):
    """Write the whole state of ``sim`` to ``path`` (see ``save_snapshot``)."""
    save_snapshot(take(sim), path)


def save_snapshot(snap: Snapshot, path, extra: dict[str, str] | None = None):
    """Write ``snap`` (and the ``extra`` texts, e.g. a replay's input log) to ``path``, an
    .npz (see the module docstring), atomically: a temporary file beside it, renamed over it
    once complete."""
    path = os.fspath(path)
    temporary = f"{path}.{os.getpid()}.tmp"
    try:
        with open(temporary, "wb") as out:
            snapshot_files.write(out, snap.meta, snap.arrays, extra)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def load_snapshot(path, extra: tuple[str, ...] = ()) -> tuple[Snapshot, dict[str, str]]:
    """(the Snapshot in the file ``path``, {name: text} of the ``extra`` texts asked for and
    present), the file read and checked whole (engine.snapshot_files): SnapshotError for
    anything wrong with it. Nothing is built."""
    meta, arrays, texts = snapshot_files.read(os.fspath(path), FORMAT, VERSION, extra)
    return Snapshot(meta, arrays), texts


def build(cls, snap: Snapshot):
    """A new ``cls`` (Simulation) built from ``snap``'s settings with its state restored."""
    settings = dict(snap.meta["settings"])
    settings.setdefault("list_skin", 0.0)      # saved before lists lasted: rebuilt every substep
    settings.setdefault("lattice", "cubic")    # saved before the hexagonal lattice
    try:
        settings["material"] = FluidMaterial(**settings["material"])
        sim = cls(**settings)
    except (TypeError, ValueError) as error:
        raise SnapshotError(f"settings: {error}") from None
    try:
        restore(sim, snap)
    except BaseException:
        sim.close()
        raise
    return sim


def load(cls, path):
    """A ``cls`` (Simulation) continued from the file ``path``: the file is read and checked
    whole before the simulation is built from its settings and its state restored. Anything
    wrong with the file raises SnapshotError."""
    return build(cls, load_snapshot(path)[0])
