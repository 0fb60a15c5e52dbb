"""The snapshot file rules (engine/snapshot_rules.py) for the boundary and what owns its
particles: the walls' BoundaryParticles, the obstacles and the floating bodies. The owners'
codes tie them together (−1 the walls, k obstacle k, −2 − k body k), so they are checked
against the counts the checker read first.
"""
import math

import numpy as np

from .snapshot_codec import SnapshotError

FLOATS = ("float32", "float64")
F64 = ("float64",)


def walls_rule(c, cls, node, path):
    m = c.walls
    c.finite(c.array(node, "position", path, FLOATS, (m, c.dim)), f"{path}.position")
    volume = c.finite(c.array(node, "volume", path, FLOATS, (m,)), f"{path}.volume")
    c.within(volume, f"{path}.volume", np.finfo(volume.dtype).tiny, math.inf)
    start = c.array(node, "start", path, ("int32",), (c.cells + 1,))
    c.within(start, f"{path}.start", 0, m)
    if np.any(np.diff(start) < 0):
        raise SnapshotError(f"{path}.start: decreases")
    # −1 the walls, k obstacle k, −2 − k floating body k (systems/rigid_body.py)
    c.within(c.array(node, "owner", path, ("int64",), (m,)), f"{path}.owner", -1 - c.bodies,
             c.obstacles - 1)
    if "velocity" in node.get("f", {}):          # files before boundary velocities lack it
        v = c.field(node, "velocity", path)
        rows = c.arrays[v["$a"]].shape[0] if isinstance(v, dict) and v.get("$a") in c.arrays else 0
        c.finite(c.array(node, "velocity", path, FLOATS, (m if rows else 0, c.dim if rows else 2)),
                 f"{path}.velocity")


def obstacles_rule(c, cls, node, path):
    o = c.obstacles
    c.within(c.array(node, "kinds", path, ("int64",), (o,)), f"{path}.kinds", 0, 2)
    vertices = c.finite(c.array(node, "vertices", path, F64, (None, 2)), f"{path}.vertices")
    first = c.array(node, "first", path, ("int64",), (o,))
    last = c.array(node, "last", path, ("int64",), (o,))
    c.within(first, f"{path}.first", 0, len(vertices))
    c.within(last, f"{path}.last", 0, len(vertices))
    if np.any(first > last):
        raise SnapshotError(f"{path}.first: after last")
    for name, shape in (("params", (o, 7)), ("amplitude", (o, 3)), ("period", (o,)),
                        ("start", (o,)), ("offset", (o, 3)), ("velocity", (o, 3))):
        c.finite(c.array(node, name, path, F64, shape), f"{path}.{name}")
    c.within(c.array(node, "period", path, F64, (o,)), f"{path}.period", 1e-300, math.inf)


def bodies_rule(c, cls, node, path):
    """RigidBodies: one finite row per body in every array of ROWS, slices within their arrays."""
    k = c.bodies
    for name in cls.ROWS:
        columns = cls.COLUMNS.get(name, (None, None))[0 if c.dim == 2 else 1]
        shape = (k,) + (() if columns is None else (columns,))
        c.finite(c.array(node, name, path, ("int64",) if name in INTS else F64, shape), f"{path}.{name}")
    for name, lo, hi in (("kind", 0, 2), ("external", 0, 2), ("mass", 1e-300, math.inf),
                         ("inertia", 1e-300, math.inf), ("radius", 1e-300, math.inf)):
        shape = (k, 3) if name == "inertia" and c.dim == 3 else (k,)
        c.within(c.array(node, name, path, ("int64",) if name in INTS else F64, shape), f"{path}.{name}", lo, hi)
    for first, last, rows in (("first", "last", "vertices"), ("local_first", "local_last", "local")):
        size = c.finite(c.array(node, rows, path, F64, (None, c.dim)), f"{path}.{rows}").shape[0]
        a, b = (c.array(node, x, path, ("int64",), (k,)) for x in (first, last))
        for x, v in ((first, a), (last, b)):
            c.within(v, f"{path}.{x}", 0, size)
        if np.any(a > b):
            raise SnapshotError(f"{path}.{first}: after {last}")


INTS = ("ids", "kind", "first", "last", "local_first", "local_last", "external")
