"""Regions of space the game names: a box, or a ball (a circle in 2D, a sphere in 3D).

Queries (``sim.amount_in``), triggers and impulses take one. A region is plain data; the
kernels read it as ``(kind, a, b)``: kind 0 is a box from ``a`` to ``b``, kind 1 a ball of
centre ``a`` and radius ``b[0]`` — so one compiled kernel serves every region.
"""
from dataclasses import dataclass

import numba
import numpy as np

from . import checks

BOX, BALL = 0, 1


@dataclass(eq=False)
class Box:
    """The axis-aligned box from ``lo`` to ``hi`` (m)."""
    lo: np.ndarray
    hi: np.ndarray

    def __init__(self, lo, hi):
        self.lo = np.asarray(lo, np.float64).copy()
        self.hi = np.asarray(hi, np.float64).copy()

    def packed(self, dim):
        lo = checks.vector("region lo", self.lo, dim)
        hi = checks.vector("region hi", self.hi, dim)
        if np.any(hi < lo):
            raise ValueError(f"region hi {hi.tolist()} must not be below lo {lo.tolist()}")
        return BOX, lo, hi

    def bounds(self, dim):
        _, lo, hi = self.packed(dim)
        return lo, hi

    def volume(self, dim):
        lo, hi = self.bounds(dim)
        return float(np.prod(hi - lo))


@dataclass(eq=False)
class Ball:
    """The ball of ``centre`` and ``radius`` (m): a circle in 2D, a sphere in 3D."""
    centre: np.ndarray
    radius: float

    def __init__(self, centre, radius):
        self.centre = np.asarray(centre, np.float64).copy()
        self.radius = radius

    def packed(self, dim):
        c = checks.vector("region centre", self.centre, dim)
        r = checks.number("region radius", self.radius, positive=True)
        return BALL, c, np.full(dim, r)

    def bounds(self, dim):
        _, c, r = self.packed(dim)
        return c - r, c + r

    def volume(self, dim):
        r = checks.number("region radius", self.radius, positive=True)
        return float(np.pi * r * r if dim == 2 else 4.0 / 3.0 * np.pi * r ** 3)


Circle = Ball      # the 2D name
Sphere = Ball      # the 3D name
REGIONS = (Box, Ball)


def as_region(name, value):
    """``value`` as a Box or Ball: one already, or a mapping {lo, hi} or {centre, radius}
    (a scene file's table)."""
    if isinstance(value, REGIONS):
        return value
    if isinstance(value, dict):
        if set(value) == {"lo", "hi"}:
            return Box(value["lo"], value["hi"])
        if set(value) == {"centre", "radius"}:
            return Ball(value["centre"], value["radius"])
        raise ValueError(f"{name} as a table needs the keys lo, hi (a box) or centre, radius "
                         f"(a circle or sphere), got {sorted(value)}")
    raise TypeError(f"{name} must be a Box, Circle or Sphere (systems.core.regions) or a "
                    f"{{lo, hi}} / {{centre, radius}} mapping, got {type(value).__name__}")


def packed_bounds(kind, a, b):
    """The bounding box (lo, hi) of a packed region (kind, a, b)."""
    return (a.copy(), b.copy()) if kind == BOX else (a - b[0], a + b[0])


def region(name, value, dim):
    """``value`` checked as a region for a ``dim``-D body (``as_region``): (kind, a, b)
    float64 arrays."""
    return as_region(name, value).packed(dim)


@numba.njit(inline="always", cache=True)
def inside(pos, i, kind, a, b):
    """Whether row i of ``pos`` lies in the region (kind, a, b)."""
    dim = pos.shape[1]
    if kind == 0:
        for d in range(dim):
            if pos[i, d] < a[d] or pos[i, d] > b[d]:
                return False
        return True
    r2 = 0.0
    for d in range(dim):
        e = pos[i, d] - a[d]
        r2 += e * e
    return r2 <= b[0] * b[0]
