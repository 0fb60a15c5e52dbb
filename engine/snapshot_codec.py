"""The generic half of snapshots: any component object of the project's own classes turned
into a JSON-able tree plus a dict of array copies, and put back — into the very objects a
simulation (and an embedding game world) already holds, where they still exist.

Why generic: every system and effect keeps its state in its own component (the solvers'
warm starts, an emitter's travel, a trigger's state, a queued impulse), and new ones keep
coming; walking the objects' attributes captures them all without a list to keep up to date.

A tree node is one of: ``None``, a bool, int, float or str (itself); a list (a JSON list);
``{"$a": key}`` an array, by its key in the arrays (a key used twice: one array shared by two
fields); ``{"$np": dtype, "v": value}`` a numpy scalar; ``{"$tuple": [...]}``; ``{"$dict":
[[key, value], ...]}`` (in order); ``{"$cache": true}`` a cache (``CACHES``), reset empty on
restore; ``{"$obj": "module:Class", "id": n, "f": {attribute: node}}`` an object of a
whitelisted class, or ``{"$obj": ..., "id": n, "t": [...]}`` a NamedTuple; ``{"$ref": n}``
the object numbered n again (the sweep's Stirrer is both its field and another entity's
component). Classes are only those the project defines in ``systems.core`` (every module)
and the registry's system modules (``classes()``): nothing is imported by a name read from a
file. Objects are made with ``cls.__new__`` and their attributes set, so no constructor runs,
except a NamedTuple's and a frozen dataclass's (a value such as FluidMaterial, whose
constructor checks the fields).
"""
import dataclasses
import importlib
import pkgutil
import re
import types
import typing

import esper
import numpy as np

import systems.core
from systems.registry import MODULES


class SnapshotError(ValueError):
    """A file or snapshot that is not a valid Flot snapshot; the message names the field."""


ARRAY_DTYPES = ("bool", "uint8", "int32", "int64", "float32", "float64")
MAX_DEPTH = 40
# dict attributes that are scratch or memo (rebuilt on demand): not saved, emptied on restore
CACHES = {("systems.core.components:CellGrid", "spares"),
          ("systems.core.components:Domain", "_inner"),
          ("systems.viscosity_implicit:ImplicitViscosity", "scratch"),
          ("systems.pbf:PBF", "pass_seconds"), ("systems.pbf:PBF", "pair_data_scratch"),
          ("systems.dfsph:DFSPH", "pair_data_scratch"), ("systems.dfsph:DFSPH", "pass_seconds")}
_CLASSES: dict[str, type] = {}


def classes() -> dict[str, type]:
    """{"module:Class": class} of every class a snapshot may hold (see the module docstring)."""
    if not _CLASSES:
        core = [f"systems.core.{m.name}" for m in pkgutil.iter_modules(systems.core.__path__)]
        names = [*core, *(f"systems.{m}" for m in MODULES)]
        for name in names:
            for obj in vars(importlib.import_module(name)).values():
                if (isinstance(obj, type) and obj.__module__ == name
                        and not issubclass(obj, (esper.Processor, BaseException))):
                    _CLASSES[f"{name}:{obj.__qualname__}"] = obj
    return _CLASSES


def class_key(cls: type, path: str) -> str:
    key = f"{cls.__module__}:{cls.__qualname__}"
    if classes().get(key) is not cls:
        raise SnapshotError(f"{path}: a {key} cannot be snapshotted (not a component class of "
                            "systems.core or a registered system module)")
    return key


def _is_namedtuple(cls) -> bool:
    return issubclass(cls, tuple) and hasattr(cls, "_fields")


def _frozen(cls) -> bool:
    params = getattr(cls, "__dataclass_params__", None)
    return bool(params is not None and params.frozen)


class Encoder:
    """Builds trees; ``arrays`` collects a read-only copy of each distinct array."""

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self._array_keys: dict[int, str] = {}
        self._objects: dict[int, int] = {}
        self._alive: list = []        # what was numbered, so no id() is reused meanwhile

    def value(self, v, path: str, depth: int = 0):
        if depth > MAX_DEPTH:
            raise SnapshotError(f"{path}: nested too deep to snapshot")
        if isinstance(v, np.ndarray):
            if v.dtype.name not in ARRAY_DTYPES or not v.dtype.isnative:
                raise SnapshotError(f"{path}: an array of dtype {v.dtype} cannot be snapshotted")
            key = self._array_keys.get(id(v))
            if key is None:
                key = re.sub(r"[^A-Za-z0-9_.#/\[\]-]", "_", path)[:400]     # a plain member name
                key = key if key not in self.arrays else f"{key}#{len(self.arrays)}"
                self._array_keys[id(v)] = key
                copy = np.array(v, copy=True, order="K")
                copy.flags.writeable = False
                self.arrays[key] = copy
                self._alive.append(v)
            return {"$a": key}
        if isinstance(v, np.generic):
            if v.dtype.name not in ARRAY_DTYPES:
                raise SnapshotError(f"{path}: a numpy {v.dtype} cannot be snapshotted")
            return {"$np": v.dtype.name, "v": v.item()}
        if v is None or isinstance(v, (bool, int, float, str)):
            return v
        if type(v) is list:
            return [self.value(x, f"{path}[{k}]", depth + 1) for k, x in enumerate(v)]
        if type(v) is tuple:
            return {"$tuple": [self.value(x, f"{path}[{k}]", depth + 1) for k, x in enumerate(v)]}
        if type(v) is dict:
            return {"$dict": [[self.value(k, f"{path}.key", depth + 1),
                               self.value(x, f"{path}[{k}]", depth + 1)] for k, x in v.items()]}
        name = class_key(type(v), path)
        number = self._objects.get(id(v))
        if number is not None:
            return {"$ref": number}
        number = self._objects[id(v)] = len(self._objects)
        self._alive.append(v)
        if _is_namedtuple(type(v)):
            return {"$obj": name, "id": number,
                    "t": [self.value(x, f"{path}.{f}", depth + 1) for f, x in zip(v._fields, v)]}
        if not hasattr(v, "__dict__"):
            raise SnapshotError(f"{path}: a {name} keeps no attributes to snapshot")
        fields = {}
        for attr, x in vars(v).items():
            if (name, attr) in CACHES:
                fields[attr] = {"$cache": True}
            else:
                fields[attr] = self.value(x, f"{path}.{attr}", depth + 1)
        return {"$obj": name, "id": number, "f": fields}


class ArrayRef:
    """An array field of an existing object, written at ``apply`` (in place where it fits)."""
    __slots__ = ("key",)

    def __init__(self, key) -> None:
        self.key = key


_MISSING = object()


class Decoder:
    """Turns trees back into objects. Nothing the simulation holds is changed until
    ``apply``: every check runs first, so a bad snapshot leaves the simulation as it was.
    ``current`` (the value now at the node's place) is reused for an ``$obj`` of its exact
    class — updated in place, so esper, ``FluidBody.mirrors`` and the game keep their objects."""

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays = arrays
        self.memo: dict[int, object] = {}
        self.claimed: set[int] = set()
        self.ops: list[tuple[object, str, object]] = []
        self.fresh: dict[str, np.ndarray] = {}
        self._written: set[int] = set()

    def array(self, key, path):
        if not isinstance(key, str) or key not in self.arrays:
            raise SnapshotError(f"{path}: missing array {key!r}")
        if key not in self.fresh:
            self.fresh[key] = np.array(self.arrays[key], copy=True, order="K")
        return self.fresh[key]

    def value(self, node, current, path, depth=0, in_place=False):
        """The object ``node`` describes; with ``in_place`` (a field of an object being
        updated) an array comes back as an ArrayRef for ``apply``."""
        if depth > MAX_DEPTH:
            raise SnapshotError(f"{path}: nested too deep")
        if node is None or isinstance(node, (bool, int, float, str)):
            return node
        if isinstance(node, list):
            old = current if isinstance(current, list) else []
            return [self.value(x, old[k] if k < len(old) else _MISSING, f"{path}[{k}]", depth + 1)
                    for k, x in enumerate(node)]
        if not isinstance(node, dict) or len(node) == 0:
            raise SnapshotError(f"{path}: not a snapshot value ({type(node).__name__})")
        tag = next(iter(node))
        if tag == "$a" and len(node) == 1:
            key = node["$a"]
            self.array(key, path)
            if isinstance(current, np.ndarray) and current.size:    # (an empty default commits to nothing)
                have = self.arrays[key]
                if have.dtype != current.dtype or have.ndim != current.ndim:
                    raise SnapshotError(f"{path}: a {have.ndim}-D {have.dtype} array, the "
                                        f"simulation's is {current.ndim}-D {current.dtype}")
            return ArrayRef(key) if in_place else self.array(key, path)
        if tag == "$np" and set(node) == {"$np", "v"}:
            if node["$np"] not in ARRAY_DTYPES or not isinstance(node["v"], (bool, int, float)):
                raise SnapshotError(f"{path}: bad numpy scalar {node!r}")
            return np.dtype(node["$np"]).type(node["v"])
        if tag == "$tuple" and len(node) == 1 and isinstance(node["$tuple"], list):
            old = current if isinstance(current, tuple) else ()
            return tuple(self.value(x, old[k] if k < len(old) else _MISSING, f"{path}[{k}]", depth + 1)
                         for k, x in enumerate(node["$tuple"]))
        if tag == "$dict" and len(node) == 1 and isinstance(node["$dict"], list):
            out = {}
            for pair in node["$dict"]:
                if not (isinstance(pair, list) and len(pair) == 2):
                    raise SnapshotError(f"{path}: bad dict entry")
                key = self.value(pair[0], _MISSING, f"{path}.key", depth + 1)
                try:
                    hash(key)
                except TypeError:
                    raise SnapshotError(f"{path}: unhashable dict key") from None
                out[key] = self.value(pair[1], _MISSING, f"{path}[{key!r}]", depth + 1)
            return out
        if tag == "$cache" and node == {"$cache": True}:
            return {}
        if tag == "$ref" and len(node) == 1:
            ref = node["$ref"]
            if not isinstance(ref, int) or isinstance(ref, bool) or ref not in self.memo:
                raise SnapshotError(f"{path}: reference to an unknown object {ref!r}")
            return self.memo[ref]
        if tag == "$obj":
            return self._object(node, current, path, depth)
        raise SnapshotError(f"{path}: not a snapshot value (tag {tag!r})")

    def _object(self, node, current, path, depth):
        name, number = node.get("$obj"), node.get("id")
        cls = classes().get(name) if isinstance(name, str) else None
        if cls is None:
            raise SnapshotError(f"{path}: class {name!r} is not a Flot component class")
        if (not isinstance(number, int) or isinstance(number, bool) or number in self.memo
                or set(node) - {"$obj", "id", "f", "t"}):
            raise SnapshotError(f"{path}: bad object header for {name}")
        if _is_namedtuple(cls):
            items = node.get("t")
            if not isinstance(items, list) or len(items) != len(cls._fields) or "f" in node:
                raise SnapshotError(f"{path}: {name} wants {len(cls._fields)} items")
            obj = cls._make(self.value(x, _MISSING, f"{path}.{f}", depth + 1)
                            for f, x in zip(cls._fields, items))
            self.memo[number] = obj
            return obj
        fields = node.get("f")
        if not isinstance(fields, dict) or "t" in node:
            raise SnapshotError(f"{path}: {name} without its attributes")
        declared = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else {}
        defaults = {}
        for attr, spec in declared.items():
            if attr in fields:
                continue
            if spec.default_factory is not dataclasses.MISSING:    # a field added since
                defaults[attr] = spec.default_factory()
            elif spec.default is not dataclasses.MISSING:
                defaults[attr] = spec.default
            else:
                raise SnapshotError(f"{path}: missing field {attr!r} of {name}")
        for attr in fields:
            if (not isinstance(attr, str) or not attr.isidentifier() or attr.startswith("__")
                    or (attr not in declared and hasattr(cls, attr))):
                raise SnapshotError(f"{path}: {attr!r} is not an attribute of {name}")
        if _frozen(cls):        # a value (FluidMaterial): built by its class, which checks it
            kwargs = {a: self.value(x, _MISSING, f"{path}.{a}", depth + 1) for a, x in fields.items()}
            for attr in fields:
                if attr in declared:
                    check_type(fields[attr], declared[attr], f"{path}.{attr}")
            try:
                obj = cls(**kwargs)
            except (TypeError, ValueError) as error:
                raise SnapshotError(f"{path}: {error}") from None
            self.memo[number] = obj
            return obj
        reuse = type(current) is cls and id(current) not in self.claimed
        obj = current if reuse else cls.__new__(cls)
        if reuse:
            self.claimed.add(id(obj))
        self.memo[number] = obj
        for attr, value in defaults.items():
            if reuse:
                self.ops.append((obj, attr, value))
            else:
                object.__setattr__(obj, attr, value)
        for attr, sub in fields.items():
            if attr in declared:
                check_type(sub, declared[attr], f"{path}.{attr}")
            old = getattr(current, attr, _MISSING) if reuse else _MISSING
            decoded = self.value(sub, old, f"{path}.{attr}", depth + 1, in_place=reuse)
            if reuse:
                self.ops.append((obj, attr, decoded))
            else:
                object.__setattr__(obj, attr, decoded)
        return obj

    def apply(self):
        """Write every field of the reused objects: an array into the one there when its
        shape, dtype and layout match (no allocation, views stay valid), a cache emptied in
        place."""
        for obj, attr, value in self.ops:
            old = getattr(obj, attr, None)
            if isinstance(value, ArrayRef):
                src = self.arrays[value.key]
                if value.key in self.fresh:
                    value = self.fresh[value.key]
                elif (isinstance(old, np.ndarray) and old.shape == src.shape
                      and old.dtype == src.dtype and old.strides == src.strides
                      and old.flags.writeable and id(old) not in self._written):
                    np.copyto(old, src)
                    self._written.add(id(old))
                    self.fresh[value.key] = old
                    continue
                else:
                    value = self.array(value.key, attr)
            elif type(value) is dict and not value and isinstance(old, dict):
                old.clear()
                continue
            object.__setattr__(obj, attr, value)


def check_type(node, spec: dataclasses.Field, path: str):
    """SnapshotError unless ``node`` can be a value of the field's declared type."""
    if not _fits(node, spec.type, spec.default):
        raise SnapshotError(f"{path}: {_describe(node)} where {spec.type} is declared")


def _fits(node, kind, default) -> bool:
    if isinstance(kind, types.UnionType) or typing.get_origin(kind) is typing.Union:
        return any(_fits(node, k, default) for k in typing.get_args(kind))
    if node is None:
        return kind is type(None) or default is None
    tag = next(iter(node)) if isinstance(node, dict) and node else None
    np_kind = np.dtype(node["$np"]).kind if tag == "$np" and node.get("$np") in ARRAY_DTYPES else ""
    number = isinstance(node, (int, float)) and not isinstance(node, bool)
    checks = {float: number or np_kind in "fiu" and np_kind != "",
              int: (isinstance(node, int) and not isinstance(node, bool)) or np_kind in ("i", "u"),
              bool: isinstance(node, bool) or np_kind == "b",
              str: isinstance(node, str),
              np.ndarray: tag == "$a",
              list: isinstance(node, list),
              dict: tag in ("$dict", "$cache"),
              tuple: tag in ("$tuple", "$obj", "$ref")}
    if kind in checks:
        return checks[kind]
    if isinstance(kind, type) and kind.__module__.startswith("systems"):
        return tag in ("$obj", "$ref")
    return True


def _describe(node) -> str:
    if isinstance(node, dict) and node:
        return f"a {next(iter(node))} node"
    return f"a {type(node).__name__}"
