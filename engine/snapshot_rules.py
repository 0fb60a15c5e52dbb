"""What a snapshot file's component tree and arrays must satisfy before a simulation is built
from it: the class of every object on the whitelist (``engine.snapshot_codec.classes``), and
for the classes whose data the numba kernels index — the particle rows, the neighbour lists,
the grid, the walls and obstacles, the effects' arrays — each array's dtype and shape
consistent with the dimension and the counts, the floats that must be finite finite, the
values in bounds (positions in the domain, masses > 0, every index within the array it
indexes). A kernel trusts these (numba does not check bounds), so a forged file is refused
here rather than read out of bounds later. Classes without a rule here (new effects) get the
generic checks only: whitelisted class, declared fields present and of the declared type (at
decoding, engine.snapshot_codec), arrays of an allowed dtype under the size caps
(engine.snapshot_files).
"""
import math

import numpy as np

from systems.core.components import (WCSPH, BoundaryNeighbours, BoundaryParticles, CellGrid,
                                     Density, Domain, Fluid, Gravity, Kernel, Mass,
                                     NeighbourList, ParticleArray, ParticleId, Phase, Position,
                                     SleepRows, StepControl, Stirrer)
from systems.core.grid import grid_shape
from systems.core.sleeping import COLUMNS
from systems.core.kernels import DENSITY_KERNELS
from systems.core.regions import Ball, Box
from systems.dfsph import DFSPH
from systems.drain import Drain
from systems.emit import Emitter
from systems.obstacle import Obstacles
from systems.pbf import PBF
from systems.rigid_body import RigidBodies
from systems.stir import MODES
from systems.stir_sweep import StirPath

from .snapshot_codec import MAX_DEPTH, SnapshotError, classes
from .snapshot_rules_boundary import F64, FLOATS, bodies_rule, obstacles_rule, walls_rule

MAX_ROWS = 1 << 28          # particle rows a file may hold
MAX_STRIDE = 4096           # neighbours a list may hold


def array_keys(world) -> set[str]:
    """Every array key the tree refers to; SnapshotError for a node that is not a snapshot
    value or names a class off the whitelist (checked before any array is read)."""
    keys: set[str] = set()

    def walk(node, path, depth):
        if depth > MAX_DEPTH:
            raise SnapshotError(f"{path}: nested too deep")
        if node is None or isinstance(node, (bool, int, float, str)):
            return
        if isinstance(node, list):
            for k, x in enumerate(node):
                walk(x, f"{path}/{k}", depth + 1)
            return
        if not isinstance(node, dict) or not node:
            raise SnapshotError(f"{path}: not a snapshot value")
        tag = next(iter(node))
        if tag == "$a":
            if not isinstance(node["$a"], str):
                raise SnapshotError(f"{path}: bad array reference")
            keys.add(node["$a"])
        elif tag == "$obj":
            if not isinstance(node["$obj"], str) or node["$obj"] not in classes():
                raise SnapshotError(f"{path}: class {node['$obj']!r} is not a Flot component class")
            fields = node.get("f", {})
            if not isinstance(fields, dict):
                raise SnapshotError(f"{path}: bad attributes")
            for attr, x in fields.items():
                walk(x, f"{path}/{attr}", depth + 1)
            walk(node.get("t", []), path, depth + 1)
        elif tag in ("$tuple", "$dict"):
            walk(node[tag], path, depth + 1)
        elif tag not in ("$np", "$ref", "$cache"):
            raise SnapshotError(f"{path}: unknown tag {tag!r}")

    for eid, comps in world["entities"]:
        for k, (alias, node) in enumerate(comps):
            if alias is not None and alias not in classes():
                raise SnapshotError(f"entity {eid} component {k}: class {alias!r} is not a Flot component class")
            walk(node, f"entity {eid} component {k}", 0)
    return keys


def _objects(node, prefix, depth=0):
    """(class, node, name) of every object node in the tree under ``node``, named as
    "entity 1 Position" or, nested, "entity 1 StirSweep.stirrer→Stirrer"."""
    if isinstance(node, list):
        for x in node:
            yield from _objects(x, prefix, depth + 1)
    elif isinstance(node, dict) and node:
        tag = next(iter(node))
        if tag == "$obj":
            cls = classes()[node["$obj"]]
            name = f"{prefix}{cls.__name__}"
            yield cls, node, name
            for attr, x in node.get("f", {}).items():
                yield from _objects(x, f"{name}.{attr}→", depth + 1)
            yield from _objects(node.get("t", []), f"{name}→", depth + 1)
        elif tag in ("$tuple", "$dict"):
            yield from _objects(node[tag], prefix, depth + 1)


class _Check:
    """The counts every rule measures against, and the accessors that check as they read."""

    def __init__(self, meta, arrays):
        self.arrays = arrays
        s = meta["settings"]
        self.settings = s
        self.dim, self.dtype = s["dim"], s["dtype"]
        self.lo, self.hi = np.zeros(self.dim), np.asarray(s["domain"], np.float64)
        self.materials = len(meta["facade"]["materials"])
        world = meta["world"]
        fluid = {}
        for eid, comps in world["entities"]:
            if eid == world["fluid"]:
                for _, node in comps:
                    if isinstance(node, dict) and "$obj" in node:
                        fluid[classes()[node["$obj"]]] = node
        for kind in (Fluid, CellGrid, BoundaryParticles, Position):
            if kind not in fluid:
                raise SnapshotError(f"world: the fluid entity has no {kind.__name__}")
        f = fluid[Fluid]
        self.capacity = self.int(f, "capacity", "Fluid", 0, MAX_ROWS)
        self.count = self.int(f, "count", "Fluid", 0, self.capacity)
        self.next_id = self.int(f, "next_id", "Fluid", 0)
        if "asleep" in f.get("f", {}):         # a field added since version 1's first files
            self.int(f, "asleep", "Fluid", 0, self.count)
        if self.int(f, "dim", "Fluid") != self.dim:
            raise SnapshotError(f"Fluid.dim: {f['f']['dim']}, settings.dim is {self.dim}")
        self.origin, self.dims = grid_shape(self.lo, self.hi, s["h"])
        self.cells = int(np.prod(self.dims))
        self.walls = self.array(fluid[BoundaryParticles], "position", "BoundaryParticles", FLOATS,
                                (None, self.dim)).shape[0]
        obstacles = fluid.get(classes()["systems.obstacle:Obstacles"])
        self.obstacles = (0 if obstacles is None else
                          self.array(obstacles, "kinds", "Obstacles", ("int64",), (None,)).shape[0])
        bodies = fluid.get(classes()["systems.rigid_body:RigidBodies"])
        self.bodies = (0 if bodies is None else
                       self.array(bodies, "ids", "RigidBodies", ("int64",), (None,)).shape[0])

    def field(self, node, name, path):
        fields = node.get("f")
        if not isinstance(fields, dict) or name not in fields:
            raise SnapshotError(f"{path}.{name}: missing field")
        return fields[name]

    def number(self, node, name, path, lo=-math.inf, hi=math.inf, finite=True, positive=False):
        v = self.field(node, name, path)
        if isinstance(v, dict) and "$np" in v:
            v = v.get("v")
        if (not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v)
                or (finite and not math.isfinite(v)) or not lo <= v <= hi or (positive and v <= 0)):
            raise SnapshotError(f"{path}.{name}: {v!r} is not a{' finite' if finite else ''} "
                                f"number in [{lo}, {hi}]{' above 0' if positive else ''}")
        return v

    def int(self, node, name, path, lo=-(1 << 62), hi=1 << 62):
        v = self.number(node, name, path, lo, hi)
        if not isinstance(v, int):
            raise SnapshotError(f"{path}.{name}: {v!r} is not an int")
        return v

    def array(self, node, name, path, dtypes, shape):
        ref = self.field(node, name, path)
        if not (isinstance(ref, dict) and isinstance(ref.get("$a"), str) and ref["$a"] in self.arrays):
            raise SnapshotError(f"{path}.{name}: must be an array")
        a = self.arrays[ref["$a"]]
        if a.dtype.name not in dtypes:
            raise SnapshotError(f"{path}.{name}: dtype {a.dtype}, expected {' or '.join(dtypes)}")
        if a.ndim != len(shape) or any(w is not None and w != g for w, g in zip(shape, a.shape)):
            want = "(" + ", ".join("*" if w is None else str(w) for w in shape) + ")"
            raise SnapshotError(f"{path}.{name}: shape {a.shape}, expected {want}")
        return a

    def finite(self, a, path, rows=None):
        part = a if rows is None else a[:rows]
        if part.dtype.kind == "f" and not np.isfinite(part).all():
            raise SnapshotError(f"{path}: holds NaN or infinite values")
        return part

    def within(self, a, path, lo, hi, rows=None):
        part = a if rows is None else a[:rows]
        if part.size and not (np.all(part >= lo) and np.all(part <= hi)):
            raise SnapshotError(f"{path}: values outside [{lo}, {hi}]")

    def vector(self, node, name, path, dtypes=F64):
        return self.finite(self.array(node, name, path, dtypes, (self.dim,)), f"{path}.{name}")


def check(meta, arrays):
    """SnapshotError unless the tree and arrays obey every rule (see the module docstring)."""
    c = _Check(meta, arrays)
    for eid, comps in meta["world"]["entities"]:
        for _, node in comps:
            for cls, obj, path in _objects(node, f"entity {eid} "):
                for kind, rule in RULES:
                    if issubclass(cls, kind):
                        rule(c, cls, obj, path)


def _particles(c, cls, node, path):
    a = c.array(node, "data", path, ARRAYS_ANY, _rank(c, node, path))
    name = f"{path}.data"
    if a.shape[0] != c.capacity:
        raise SnapshotError(f"{name}: {a.shape[0]} rows, Fluid.capacity is {c.capacity}")
    if issubclass(cls, ParticleId) or issubclass(cls, Phase):
        want = "int64" if issubclass(cls, ParticleId) else "int32"
        c.array(node, "data", path, (want,), (c.capacity,))
        top = c.next_id - 1 if issubclass(cls, ParticleId) else c.materials - 1
        c.within(a, name, 0, top, c.count)
        return
    if cls.__module__ == "systems.core.components":
        shape = (c.capacity, c.dim) if a.ndim == 2 else (c.capacity,)
        if issubclass(cls, SleepRows):
            shape = (c.capacity, COLUMNS)
        c.array(node, "data", path, (c.dtype,), shape)
    live = c.finite(a, name, c.count)
    if issubclass(cls, Position):
        for d in range(c.dim):
            c.within(live[:, d], f"{name}[:, {d}]", c.lo[d], c.hi[d])
    elif issubclass(cls, Mass):
        c.within(live, name, np.finfo(a.dtype).tiny, math.inf)
    elif issubclass(cls, Density):
        c.within(live, name, 0.0, math.inf)


ARRAYS_ANY = ("float32", "float64", "int32", "int64", "bool", "uint8")


def _rank(c, node, path):
    ref = c.field(node, "data", path)
    a = c.arrays.get(ref.get("$a")) if isinstance(ref, dict) else None
    if a is None or a.ndim not in (1, 2):
        raise SnapshotError(f"{path}.data: must be a 1-D or 2-D array")
    return (None,) * a.ndim


def _phase(c, cls, node, path):
    k = c.materials
    c.within(c.finite(c.array(node, "rest_density", path, F64, (k,)), path), f"{path}.rest_density",
             np.finfo(np.float64).tiny, math.inf)
    c.within(c.finite(c.array(node, "viscosity", path, F64, (k,)), path), f"{path}.viscosity", 0.0, math.inf)
    c.within(c.finite(c.array(node, "pair_viscosity", path, F64, (k, k)), path),
             f"{path}.pair_viscosity", 0.0, math.inf)
    mats = c.field(node, "materials", path)
    if not (isinstance(mats, dict) and isinstance(mats.get("$tuple"), list) and len(mats["$tuple"]) == k):
        raise SnapshotError(f"{path}.materials: must be a tuple of the {k} materials")


def _neighbours(c, cls, node, path):
    index = c.array(node, "index", path, ("int32",), (c.capacity, None))
    count = c.array(node, "count", path, ("int32",), (c.capacity,))
    if index.shape[1] > MAX_STRIDE:
        raise SnapshotError(f"{path}.index: {index.shape[1]} columns, more than {MAX_STRIDE}")
    c.within(count, f"{path}.count", 0, MAX_STRIDE, c.count)
    n = c.count
    used = np.arange(index.shape[1]) < np.minimum(count[:n], index.shape[1])[:, None]
    other = c.walls if issubclass(cls, BoundaryNeighbours) else c.capacity
    c.within(index[:n][used], f"{path}.index", 0, other - 1)


def _grid(c, cls, node, path):
    origin = c.array(node, "origin", path, F64, (3,))
    dims = c.array(node, "dims", path, ("int64",), (3,))
    if not (np.array_equal(origin, c.origin) and np.array_equal(dims, c.dims)
            and c.number(node, "inv_cell", path) == 1.0 / c.settings["h"]):
        raise SnapshotError(f"{path}: origin, dims or inv_cell are not the domain's grid")
    # 2: per-particle sleep's (a field added since version 1's first files: 1 without it)
    layers = c.int(node, "layers", path, 1, 2) if "layers" in node.get("f", {}) else 1
    start = c.array(node, "start", path, ("int32",), (layers * c.cells + 1,))
    c.within(start, f"{path}.start", 0, c.capacity)
    if np.any(np.diff(start) < 0):
        raise SnapshotError(f"{path}.start: decreases")
    c.array(node, "fill", path, ("int32",), (layers * c.cells,))
    c.array(node, "scratch_cell", path, ("int32",), (c.capacity,))
    c.within(c.array(node, "order", path, ("int32",), (c.capacity,)), f"{path}.order", 0, c.capacity - 1)
    c.int(node, "sorted_rows", path, -1, c.count)


def _fixed(c, cls, node, path):
    """Kernel and Domain: what the settings determine."""
    if cls is Kernel:
        s = c.settings
        if (c.number(node, "h", path) != s["h"] or c.number(node, "spacing", path) != s["spacing"]
                or c.int(node, "dim", path) != c.dim
                or c.int(node, "density_code", path) != DENSITY_KERNELS[s["density_kernel"]]):
            raise SnapshotError(f"{path}: h, spacing, dim or density_code differ from the settings")
        for name in ("density_constant", "spiky_grad", "viscosity_laplacian", "gradient_normalisation"):
            c.number(node, name, path)
    else:
        if not (np.array_equal(c.vector(node, "lo", path), c.lo)
                and np.array_equal(c.vector(node, "hi", path), c.hi)):
            raise SnapshotError(f"{path}: lo, hi differ from settings.domain")


def _control(c, cls, node, path):
    c.number(node, "cfl", path, hi=1.0, positive=True)
    c.int(node, "max_substeps", path, 1, 1_000_000)
    for name in ("max_dt", "viscous_dt", "correction_speed"):
        c.number(node, name, path, finite=False, positive=True)
    for name in ("min_dt", "max_speed", "max_acceleration", "source_speed", "signal_speed"):
        c.number(node, name, path, lo=0.0)


def _solver(c, cls, node, path):
    """DFSPH's and PBF's scratch: one length for every per-row array (their ``fit`` sizes them
    by the first alone)."""
    if cls is DFSPH:     # float64, or the body's float type (files from before: float64)
        rows = c.array(node, "factor", path, FLOATS, (None,)).shape[0]
        for name in ("kappa", "kappa_sum", "coefficient", "error"):
            c.array(node, name, path, FLOATS, (rows,))
        c.array(node, "v_star", path, FLOATS, (rows, None))
    elif cls is PBF:
        rows = c.array(node, "lam", path, FLOATS, (None,)).shape[0]
        for name in ("lam_sum", "rho_star", "sorted_mass", "error"):
            c.array(node, name, path, FLOATS, (rows,))
        for name in ("sorted_x", "moved_x"):
            c.array(node, name, path, FLOATS, (None, None))
        c.array(node, "sorted_phase", path, ("int32",), (None,))
    else:
        c.number(node, "sound_speed", path, positive=True)
        c.array(node, "scratch", path, F64, (None,))


def _effect(c, cls, node, path):
    """The effects' and regions' positions, vectors and sizes."""
    vectors = {Emitter: ("position", "direction"), Drain: ("lo", "hi"),
               Stirrer: ("position", "velocity"), Gravity: ("vector",), Box: ("lo", "hi"),
               Ball: ("centre",)}[cls]
    for name in vectors:
        c.vector(node, name, path)
    sizes = {Emitter: ("speed", "width", "mass"), Stirrer: ("radius", "strength"),
             Ball: ("radius",)}.get(cls, ())
    for name in sizes:
        c.number(node, name, path, positive=True)
    if cls is Emitter:
        c.int(node, "phase", path, 0, c.materials - 1)
    if cls is Stirrer and c.field(node, "mode", path) not in MODES:
        raise SnapshotError(f"{path}.mode: must be one of {list(MODES)}")


def _path(c, cls, node, path):
    points = c.finite(c.array(node, "points", path, F64, (None, c.dim)), f"{path}.points")
    if len(points) < 2:
        raise SnapshotError(f"{path}.points: fewer than two")
    cumulative = c.finite(c.array(node, "cumulative", path, F64, (len(points),)), f"{path}.cumulative")
    if np.any(np.diff(cumulative) < 0) or cumulative[-1] <= 0:
        raise SnapshotError(f"{path}.cumulative: not a growing length")
    c.number(node, "speed", path, positive=True)


RULES = ((ParticleArray, _particles), (Phase, _phase), (NeighbourList, _neighbours),
         (CellGrid, _grid), (BoundaryParticles, walls_rule), (Kernel, _fixed), (Domain, _fixed),
         (StepControl, _control), (Obstacles, obstacles_rule), (DFSPH, _solver), (PBF, _solver),
         (WCSPH, _solver), (Emitter, _effect), (Drain, _effect), (Stirrer, _effect),
         (Gravity, _effect), (Box, _effect), (Ball, _effect), (StirPath, _path),
         (RigidBodies, bodies_rule))
