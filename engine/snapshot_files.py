"""Snapshot files: writing one, and reading one back with every check made before anything is
built from it.

A file is an uncompressed ``.npz`` (a zip of ``.npy`` members): ``meta`` — the snapshot's
metadata as UTF-8 JSON in a uint8 array — and one member per array, named by its key (e.g.
``e1/11.Position/data``). Reading never unpickles (``allow_pickle=False``), imports nothing and
evaluates nothing: every member's header is read and checked (dtype on an allow-list, no
object arrays, shape and byte count consistent with the member's size, under the size caps)
before its data is; the JSON is checked field by field against what ``Simulation(...)`` and
the façade take (``check_meta``), and the component tree and the arrays against the rules of
``engine.snapshot_rules``. Any violation raises ``SnapshotError`` naming the field.
"""
import json
import math
import re
import zipfile
import zlib
from typing import Any

import numpy as np

from systems.core.kernels import DENSITY_KERNELS
from systems.core.lattice import LATTICES
from systems.registry import EFFECTS
from systems.viscosity_force import VISCOSITY_SOLVERS

from . import snapshot_rules
from .presets import PRESETS
from .schedule import SOLVERS
from .settings import STATE_EQUATIONS
from .snapshot_codec import ARRAY_DTYPES, SnapshotError

MAX_META_BYTES = 64 << 20
MAX_ARRAY_BYTES = 16 << 30         # one array: far above 100 M particles' positions
MAX_TOTAL_BYTES = 64 << 30
MAX_MEMBERS = 100_000
MAX_CELLS = 1 << 28                 # the neighbour grid a file's settings may ask for
MAX_MATERIALS = 256
KEY = re.compile(r"e[0-9]{1,18}/[A-Za-z0-9_.#/\[\]-]{1,500}")
EXTRA = re.compile(r"extra\.[A-Za-z0-9_]{1,64}")
META_FIELDS = ("format", "version", "settings", "signature", "clock", "facade", "world")


def _text(text: str) -> np.ndarray:
    return np.frombuffer(text.encode("utf-8"), np.uint8)


def write(out, meta: dict, arrays: dict[str, np.ndarray], extra: dict[str, str] | None = None):
    """Write ``meta``, ``arrays`` and the ``extra`` texts (members ``extra.<name>``, e.g. a
    replay's input log) to the open binary file ``out``."""
    payload: dict[str, Any] = {"meta": _text(json.dumps(meta, separators=(",", ":"))), **arrays}
    for name, text in (extra or {}).items():
        if not EXTRA.fullmatch(f"extra.{name}") or not isinstance(text, str):
            raise ValueError(f"extra {name!r}: a text under a plain name (letters, digits, _)")
        payload[f"extra.{name}"] = _text(text)
    np.savez(out, **payload)


def read(path: str, fmt: str, version: int,
         extra: tuple[str, ...] = ()) -> tuple[dict, dict[str, np.ndarray], dict[str, str]]:
    """(meta, arrays, {name: text} of the ``extra`` texts asked for and present) of the
    snapshot file ``path``, checked whole (extra texts not asked for are not read)."""
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as error:
        raise SnapshotError(f"{path}: not a Flot snapshot (not a readable .npz: {error})") from None
    with archive:
        infos = archive.infolist()
        if len(infos) > MAX_MEMBERS:
            raise SnapshotError(f"file: {len(infos)} members, more than {MAX_MEMBERS}")
        members = {}
        texts = {}
        for info in infos:
            key = info.filename[:-4] if info.filename.endswith(".npy") else None
            if key is not None and EXTRA.fullmatch(key):
                if key[6:] in extra:
                    texts[key[6:]] = _decode(_array(archive, info, key, MAX_META_BYTES), key)
                continue
            if key is None or (key != "meta" and not KEY.fullmatch(key)):
                raise SnapshotError(f"{info.filename!r}: not a member of a Flot snapshot")
            if key in members:
                raise SnapshotError(f"{key}: twice in the file")
            members[key] = info
        if sum(i.file_size for i in infos) > MAX_TOTAL_BYTES:
            raise SnapshotError(f"file: more than {MAX_TOTAL_BYTES} bytes of arrays")
        if "meta" not in members:
            raise SnapshotError("meta: missing (not a Flot snapshot)")
        text = _decode(_array(archive, members.pop("meta"), "meta", MAX_META_BYTES), "meta")
        try:
            meta = json.loads(text)
        except (ValueError, RecursionError) as error:
            raise SnapshotError(f"meta: not JSON ({error})") from None
        check_meta(meta, fmt, version)
        wanted = snapshot_rules.array_keys(meta["world"])
        for key in sorted(set(members) - wanted):
            raise SnapshotError(f"{key}: an array no field refers to")
        for key in sorted(wanted - set(members)):
            raise SnapshotError(f"{key}: missing array")
        arrays = {key: _array(archive, members[key], key, MAX_ARRAY_BYTES) for key in sorted(wanted)}
    snapshot_rules.check(meta, arrays)
    return meta, arrays, texts


def _decode(raw: np.ndarray, key: str) -> str:
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise SnapshotError(f"{key}: a {raw.ndim}-D {raw.dtype} array, not 1-D uint8 text")
    try:
        return raw.tobytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise SnapshotError(f"{key}: not UTF-8 text ({error})") from None


def _array(archive, info, key, limit) -> np.ndarray:
    """One member, its header checked before its data is read; read-only."""
    if info.file_size > limit:
        raise SnapshotError(f"{key}: {info.file_size} bytes, more than {limit}")
    fmt = np.lib.format
    try:
        with archive.open(info) as f:
            magic = fmt.read_magic(f)
            if magic == (1, 0):
                shape, _, dtype = fmt.read_array_header_1_0(f)
            elif magic == (2, 0):
                shape, _, dtype = fmt.read_array_header_2_0(f)
            else:
                raise SnapshotError(f"{key}: .npy format {magic} (1.0 or 2.0 expected)")
            offset = f.tell()
        if dtype.hasobject:
            raise SnapshotError(f"{key}: an object array (not allowed: no pickles)")
        if dtype.name not in ARRAY_DTYPES or not dtype.isnative:
            raise SnapshotError(f"{key}: dtype {dtype.str}, not one of {', '.join(ARRAY_DTYPES)}")
        if len(shape) > 4 or any(not isinstance(n, int) or n < 0 for n in shape):
            raise SnapshotError(f"{key}: bad shape {shape}")
        if offset + math.prod(shape) * dtype.itemsize != info.file_size:
            raise SnapshotError(f"{key}: shape {shape} {dtype} does not match the member's "
                                f"{info.file_size} bytes (truncated or forged)")
        with archive.open(info) as f:
            array = fmt.read_array(f, allow_pickle=False)
    except SnapshotError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, SyntaxError,
            TypeError, NotImplementedError) as error:
        raise SnapshotError(f"{key}: unreadable ({error})") from None
    array.flags.writeable = False
    return array


# --- the metadata ----------------------------------------------------------------------------
def _fail(path, what, value):
    raise SnapshotError(f"{path}: {what}, got {type(value).__name__} {value!r:.80}")


def _int(path, v, lo=None, hi=None):
    if not isinstance(v, int) or isinstance(v, bool):
        _fail(path, "must be an int", v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        _fail(path, f"must be in [{lo}, {hi}]", v)
    return v


def _num(path, v, lo=-math.inf, hi=math.inf, positive=False, finite=True):
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        _fail(path, "must be a number", v)
    if (finite and not math.isfinite(v)) or math.isnan(v) or v < lo or v > hi or (positive and v <= 0):
        _fail(path, f"must be a{' finite' if finite else ''} number in [{lo}, {hi}]"
              f"{' above 0' if positive else ''}", v)
    return v


def _choice(path, v, options, none=False):
    if (v is None and none) or (isinstance(v, str) and v in options):
        return v
    _fail(path, f"must be one of {sorted(options)}", v)


def _fields(path, d, required, optional=()):
    if not isinstance(d, dict):
        _fail(path, "must be an object", d)
    for key in required:
        if key not in d:
            raise SnapshotError(f"{path}.{key}: missing field")
    for key in d:
        if key not in required and key not in optional:
            raise SnapshotError(f"{path}.{key}: unknown field")
    return d


def _list(path, v, length=None, most=1_000_000):
    if not isinstance(v, list) or (length is not None and len(v) != length) or len(v) > most:
        _fail(path, f"must be a list{f' of {length}' if length is not None else ''}", v)
    return v


def _material(path, m):
    _fields(path, m, ("name", "rest_density", "viscosity", "stiffness"))
    if not isinstance(m["name"], str) or not m["name"]:
        _fail(f"{path}.name", "must be a non-empty str", m["name"])
    _num(f"{path}.rest_density", m["rest_density"], positive=True)
    _num(f"{path}.viscosity", m["viscosity"], lo=0.0)
    if m["stiffness"] is not None:
        _num(f"{path}.stiffness", m["stiffness"], positive=True)


def _vector(path, v, dim, positive=False):
    for k, x in enumerate(_list(path, v, dim)):
        _num(f"{path}[{k}]", x, positive=positive)


def check_meta(meta, fmt, version):
    """SnapshotError unless ``meta`` has every field the façade reads, of the right type and
    in range (the component tree is ``engine.snapshot_rules``' to check)."""
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise SnapshotError(f"format: not a Flot snapshot ({fmt!r} expected)")
    if meta.get("version") != version or isinstance(meta.get("version"), bool):
        raise SnapshotError(f"version: {meta.get('version')!r}, this Flot reads version {version}")
    _fields("meta", meta, META_FIELDS)
    s = _fields("settings", meta["settings"], (
        "dim", "domain", "spacing", "solver", "preset", "h", "material", "gravity", "cfl",
        "max_substeps", "max_dt", "state_equation", "sound_speed", "artificial_viscosity",
        "restitution", "friction", "density_kernel", "solver_options", "xsph", "viscosity",
        "viscosity_solver", "dtype"), ("list_skin", "lattice"))
    dim = _int("settings.dim", s["dim"], 2, 3)
    _vector("settings.domain", s["domain"], dim, positive=True)
    spacing = _num("settings.spacing", s["spacing"], positive=True)
    h = _num("settings.h", s["h"], lo=spacing)
    if math.prod(x / h + 3 for x in s["domain"]) > MAX_CELLS:
        raise SnapshotError(f"settings.domain: {s['domain']} m at h = {h} m needs more than "
                            f"{MAX_CELLS} grid cells")
    _choice("settings.solver", s["solver"], SOLVERS)
    _choice("settings.preset", s["preset"], PRESETS, none=True)
    _material("settings.material", s["material"])
    _vector("settings.gravity", s["gravity"], dim)
    _num("settings.cfl", s["cfl"], hi=1.0, positive=True)
    _int("settings.max_substeps", s["max_substeps"], 1, 1_000_000)
    if s["max_dt"] is not None:
        _num("settings.max_dt", s["max_dt"], positive=True)
    _choice("settings.state_equation", s["state_equation"], STATE_EQUATIONS)
    if s["sound_speed"] is not None:
        _num("settings.sound_speed", s["sound_speed"], positive=True)
    _num("settings.artificial_viscosity", s["artificial_viscosity"], lo=0.0)
    _num("settings.restitution", s["restitution"], lo=0.0, hi=1.0)
    _num("settings.friction", s["friction"], lo=0.0)
    _choice("settings.density_kernel", s["density_kernel"], DENSITY_KERNELS)
    options = s["solver_options"]
    if options is not None:
        for key, value in _fields("settings.solver_options", options, (), tuple(options)).items():
            if not isinstance(value, bool):      # a switch (PBF's pair_data) or a number
                _num(f"settings.solver_options.{key}", value)
    _num("settings.xsph", s["xsph"], lo=0.0)
    if "list_skin" in s:           # files from before lasting lists: the solver's default
        _num("settings.list_skin", s["list_skin"], lo=0.0, hi=1.0)
    if "lattice" in s:             # files from before the hexagonal lattice: cubic
        _choice("settings.lattice", s["lattice"], LATTICES)
    if not isinstance(s["viscosity"], bool):
        _fail("settings.viscosity", "must be true or false", s["viscosity"])
    _choice("settings.viscosity_solver", s["viscosity_solver"], VISCOSITY_SOLVERS)
    _choice("settings.dtype", s["dtype"], ("float32", "float64"))
    _fields("signature", meta["signature"], ("dim", "solver", "dtype", "spacing", "h", "domain_lo",
                                              "domain_hi", "density_code", "material", "sound_speed"))
    c = _fields("clock", meta["clock"], ("time", "carried", "frame_dt", "last_step", "timings"))
    _num("clock.time", c["time"], lo=0.0)
    _num("clock.carried", c["carried"], lo=0.0)
    _num("clock.frame_dt", c["frame_dt"], lo=0.0)
    last = _list("clock.last_step", c["last_step"], 4)
    _num("clock.last_step[0]", last[0], lo=0.0)
    _num("clock.last_step[1]", last[1], lo=0.0)
    _int("clock.last_step[2]", last[2], 0)
    if not isinstance(last[3], bool):
        _fail("clock.last_step[3]", "must be true or false", last[3])
    for k, pair in enumerate(_list("clock.timings", c["timings"], most=10_000)):
        if not (isinstance(pair, list) and len(pair) == 2 and isinstance(pair[0], str)):
            _fail(f"clock.timings[{k}]", "must be [name, ms]", pair)
        _num(f"clock.timings[{k}]", pair[1], lo=0.0)
    f = _fields("facade", meta["facade"], ("effects", "stirrer_entity", "materials", "masses",
                                            "planned_height", "viscosity_choice", "scene_name"))
    for k, name in enumerate(_list("facade.effects", f["effects"], most=10_000)):
        _choice(f"facade.effects[{k}]", name, EFFECTS)
    if f["stirrer_entity"] is not None:
        _int("facade.stirrer_entity", f["stirrer_entity"], 1)
    materials = _list("facade.materials", f["materials"], most=MAX_MATERIALS)
    if not materials:
        raise SnapshotError("facade.materials: empty (the body's own material comes first)")
    for k, m in enumerate(materials):
        _material(f"facade.materials[{k}]", m)
    if materials[0] != s["material"]:
        raise SnapshotError("facade.materials[0]: not settings.material (the body's own comes first)")
    for k, m in enumerate(_list("facade.masses", f["masses"], len(materials))):
        _num(f"facade.masses[{k}]", m, positive=True)
    _num("facade.planned_height", f["planned_height"], lo=0.0)
    _choice("facade.viscosity_choice", f["viscosity_choice"], VISCOSITY_SOLVERS, none=True)
    if f["scene_name"] is not None and not isinstance(f["scene_name"], str):
        _fail("facade.scene_name", "must be a str or null", f["scene_name"])
    w = _fields("world", meta["world"], ("fluid", "next_entity", "dead", "entities"))
    entities = _list("world.entities", w["entities"], most=1_000_000)
    ids = set()
    for k, entry in enumerate(entities):
        if not (isinstance(entry, list) and len(entry) == 2 and isinstance(entry[1], list)):
            _fail(f"world.entities[{k}]", "must be [entity, components]", entry)
        eid = _int(f"world.entities[{k}]", entry[0], 1, 1 << 62)
        if eid in ids:
            raise SnapshotError(f"world.entities[{k}]: entity {eid} twice")
        ids.add(eid)
        for j, comp in enumerate(_list(f"world.entities[{k}]", entry[1], most=10_000)):
            if not (isinstance(comp, list) and len(comp) == 2
                    and (comp[0] is None or isinstance(comp[0], str))
                    and isinstance(comp[1], dict) and next(iter(comp[1]), None) in ("$obj", "$ref")):
                _fail(f"world.entities[{k}][{j}]", "must be [alias, component object]", comp)
    _int("world.next_entity", w["next_entity"], max(ids, default=0) + 1, 1 << 62)
    if _int("world.fluid", w["fluid"], 1) not in ids:
        raise SnapshotError(f"world.fluid: entity {w['fluid']} is not in world.entities")
    for k, eid in enumerate(_list("world.dead", w["dead"])):
        if _int(f"world.dead[{k}]", eid, 1) not in ids:
            _fail(f"world.dead[{k}]", "must be an entity of world.entities", eid)
    if f["stirrer_entity"] is not None and f["stirrer_entity"] not in ids:
        raise SnapshotError(f"facade.stirrer_entity: entity {f['stirrer_entity']} is not in world.entities")
