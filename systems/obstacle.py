"""Obstacles: static circles (spheres in 3D), boxes and polygons (2D) the water flows around —
the ``obstacle`` effect.

Each obstacle is two things. Its boundary particles: the sites of the fluid's rest lattice
inside it, to the kernel's depth h, joined to the walls' (Simulation.add_boundary), so
density, pressure and every solver treat it exactly as they treat the walls (Akinci et al.
2012). And a constraint, ``ObstacleCollision``, run right after Integrate's drift (before the
walls' collision) every substep: a particle found inside (signed distance < 0) is put back
where it entered and loses its inward normal velocity. Obstacles thinner than h are refused,
and faces lying on the domain's walls are moved a kernel radius into them (no gap along a
wall). A particle moves about λh per substep (the CFL on the previous substep's top speed),
so an obstacle at least h thick is not tunnelled through: a 15 m/s jet against one leaked
nothing (tests/test_effects.py). A circle touching a wall is not extended.
Fluid inside an obstacle when it is added is removed. Kinematic obstacles move on a script
(amplitude · sin(2πt/period)); ``ObstacleMotion`` moves them and their boundary particles at
the start of each substep, and the push-out works relative to their velocity. The solvers
still see their boundary particles as at rest (the wall model has no boundary velocity), so a
moving obstacle pushes water by displacement, not by drag.
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.components import BoundaryParticles, CellGrid, Fluid, Position, Velocity
from systems.core.stages import CONSTRAINTS, SOURCES
from systems.core.boundary import resort as resort_boundary
from systems.core.parallel import parallel_kernel

CIRCLE, BOX, POLYGON = 0, 1, 2


@dataclass(eq=False)
class Obstacles:
    """The body's obstacles as arrays for the kernel: per shape its kind, six parameters
    (circle: centre, radius; box: lo, hi) and a slice of ``vertices`` (polygons)."""
    kinds: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    params: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    first: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    last: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    # scripted motion: offset(t) = amplitude · sin(2π t / period); velocity is its rate now
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    period: np.ndarray = field(default_factory=lambda: np.zeros(0))
    start: np.ndarray = field(default_factory=lambda: np.zeros(0))   # its t = 0 on the clock
    offset: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    time: float = 0.0

    def add(self, kind, params=(), vertices=(), amplitude=(0.0, 0.0, 0.0), period=1.0, start=0.0):
        p = np.zeros(7)
        p[:len(params)] = params
        a = np.zeros(3)
        a[:len(amplitude)] = amplitude
        self.amplitude = np.vstack([self.amplitude, a])
        self.period = np.append(self.period, period)
        self.start = np.append(self.start, start)
        self.offset = np.vstack([self.offset, np.zeros(3)])
        self.velocity = np.vstack([self.velocity, np.zeros(3)])
        verts = np.asarray(vertices, np.float64).reshape(-1, 2)
        self.first = np.append(self.first, len(self.vertices))
        self.vertices = np.ascontiguousarray(np.concatenate([self.vertices, verts]))
        self.last = np.append(self.last, len(self.vertices))
        self.kinds = np.append(self.kinds, kind)
        self.params = np.ascontiguousarray(np.vstack([self.params, p]))


class ObstacleCollision(esper.Processor):
    name = "obstacle"
    effect = "obstacle"
    stage = CONSTRAINTS
    requires = (Fluid, Obstacles, Position, Velocity)

    @staticmethod
    def attach(sim, shape, centre=None, radius=None, lo=None, hi=None, points=None,
               amplitude=None, period=2.0):
        """``shape`` "circle" (centre, radius; a sphere in 3D), "box" (lo, hi) or "polygon"
        (points: the 2D outline, in order). With ``amplitude`` (a vector, m) the obstacle is
        kinematic: it moves by amplitude·sin(2πt/period) — a paddle, a wave maker."""
        checks.choice("shape", shape, ("circle", "box", "polygon"))
        dim = sim.dim
        amplitude = np.zeros(dim) if amplitude is None else checks.vector("amplitude", amplitude, dim)
        moving = bool(np.any(amplitude != 0.0))
        d_lo, d_hi = sim.domain
        period = checks.number("period", period, positive=True)
        if shape == "circle":
            c = checks.vector("centre", centre, dim)
            r = checks.number("radius", radius, positive=True)
            kind, params, verts = CIRCLE, [*c, *([0.0] * (3 - dim)), r], ()
        elif shape == "box":
            lo, hi = checks.vector("lo", lo, dim), checks.vector("hi", hi, dim)
            if np.any(hi <= lo):
                raise ValueError(f"obstacle box hi {hi.tolist()} must exceed lo {lo.tolist()}")
            # a box standing on a wall reaches a kernel radius into it: otherwise a particle
            # the wall's collision puts back on the floor could sit on the box's bottom face,
            # "outside" it, and slide underneath (measured: a leak under a floor-to-ceiling wall)
            if not moving:
                lo = np.where(lo <= d_lo + 1e-9, d_lo - sim.h, lo)
                hi = np.where(hi >= d_hi - 1e-9, d_hi + sim.h, hi)
            pad = [0.0] * (3 - dim)
            kind, params, verts = BOX, [*lo, *pad, *hi, *pad], ()
        else:
            if dim != 2:
                raise ValueError("polygon obstacles are 2D only")
            verts = checks.rows("points", points, 2)
            keep = np.any(verts != np.roll(verts, 1, axis=0), axis=1)   # repeats, a closing point
            verts = verts[keep] if keep.any() else verts[:1]
            if len(verts) < 3:
                raise ValueError("a polygon obstacle needs at least 3 distinct points")
            x, y = verts[:, 0], verts[:, 1]
            if abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) < 1e-12:
                raise ValueError("a polygon obstacle must enclose an area")
            if not moving:      # vertices on a wall reach into it, as a box's faces do
                verts = verts.copy()
                for d in range(2):
                    verts[:, d] = np.where(verts[:, d] <= d_lo[d] + 1e-9, d_lo[d] - sim.h, verts[:, d])
                    verts[:, d] = np.where(verts[:, d] >= d_hi[d] - 1e-9, d_hi[d] + sim.h, verts[:, d])
            kind, params = POLYGON, []
        one = Obstacles()
        one.add(kind, params, verts)
        s, h = sim.spacing, sim.h
        sites, depth = rest_sites(sim, one)
        if not depth.min() <= -0.5 * h + 0.5 * s:
            # thinner than the kernel radius h: the solvers would hardly feel it and a particle
            # could cross it within one substep (measured: a 0.06 m wall let a jet through)
            raise ValueError(f"obstacle {shape} is thinner than the kernel radius h = {h:g} m "
                             "inside the domain")
        obstacles = sim.components_of(Obstacles) or sim.attach(Obstacles())
        obstacles.add(kind, params, verts, amplitude, period, start=obstacles.time)
        sim.add_boundary(sites[(depth <= 0.0) & (depth >= -h)], owner=len(obstacles.kinds) - 1)
        sim.remove_particles(lambda x: _inside(x, one))
        return obstacles

    @staticmethod
    def detach(sim):
        """Every obstacle goes, with its boundary particles (the walls' and bodies' stay)."""
        obstacles = sim.components_of(Obstacles)
        for k in range(0 if obstacles is None else len(obstacles.kinds)):
            sim.remove_boundary(k)
        sim.detach(Obstacles)

    at_rest = True      # still obstacles keep resting water; motion is obstacle_motion's
    sleeping_rows = True     # pushes out the awake rows only (systems/sleep.py)

    def process(self, dt):
        for _, (fluid, obs, pos, vel) in esper.get_components(*self.requires):
            push_out(pos.data, vel.data, fluid.awake, dt, obs.kinds, obs.params, obs.first,
                     obs.last, obs.vertices, obs.velocity)


class ObstacleMotion(esper.Processor):
    """Moves the kinematic obstacles (those with an amplitude) and their boundary particles at
    the start of each substep, then sorts the boundary particles by cell again."""
    name = "obstacle_motion"
    sleeping_rows = True     # moves boundary particles only; water in their way wakes (systems/sleep.py)
    stage = SOURCES
    requires = (Fluid, Obstacles, BoundaryParticles, CellGrid)

    def wake_boxes(self, frame_dt):
        """Where each moving obstacle's boundary particles are, and as far as they may move
        within a frame (its script's top speed |amplitude|·2π/period)."""
        boxes = []
        for _, (_, obs, boundary, _) in esper.get_components(*self.requires):
            dim = boundary.position.shape[1]
            for k in np.flatnonzero(np.any(obs.amplitude != 0.0, axis=1)):
                sites = boundary.position[boundary.owner == k]
                if len(sites):
                    top = np.abs(obs.amplitude[k, :dim]) * 2.0 * np.pi / obs.period[k]
                    reach = top * frame_dt
                    boxes.append((sites.min(axis=0) - reach, sites.max(axis=0) + reach))
        return boxes

    def at_rest(self, speed):
        """No obstacle moves (systems/sleep.py)."""
        return not any(np.any(obs.amplitude != 0.0)
                       for _, (_, obs, _, _) in esper.get_components(*self.requires))

    def process(self, dt):
        for _, (_, obs, boundary, grid) in esper.get_components(*self.requires):
            moving = np.flatnonzero(np.any(obs.amplitude != 0.0, axis=1))
            if len(moving) == 0 or dt <= 0.0:
                continue
            obs.time += dt
            dim = boundary.position.shape[1]
            for k in moving:
                w = 2.0 * np.pi / obs.period[k]
                t = obs.time - obs.start[k]
                new = obs.amplitude[k] * np.sin(w * t)
                shift = new - obs.offset[k]
                obs.offset[k] = new
                obs.velocity[k] = obs.amplitude[k] * w * np.cos(w * t)
                if obs.kinds[k] == CIRCLE:
                    obs.params[k, :3] += shift
                elif obs.kinds[k] == BOX:
                    obs.params[k, :3] += shift
                    obs.params[k, 3:6] += shift
                else:
                    obs.vertices[obs.first[k]:obs.last[k]] += shift[:2]
                boundary.position[boundary.owner == k] += shift[:dim]
            resort_boundary(boundary, grid)


def rest_sites(sim, shapes):
    """(sites, signed depth): the fluid's rest-lattice sites over the domain and each one's
    signed distance to ``shapes`` (an Obstacles): boundary particles are the sites with
    −h ≤ depth ≤ 0 (obstacles here, floating bodies in engine/bodies.py)."""
    d_lo, d_hi = sim.domain
    s = sim.spacing
    axes = [d_lo[d] + (np.arange(int((d_hi[d] - d_lo[d]) / s + 1e-9)) + 0.5) * s
            for d in range(sim.dim)]
    sites = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    depth = np.empty(len(sites))
    signed_distances(sites, len(sites), shapes.kinds, shapes.params, shapes.first, shapes.last,
                     shapes.vertices, depth)
    return sites, depth


def inside(x, obstacles):
    """Which rows of the points ``x`` lie inside one of ``obstacles`` (signed distance < 0)."""
    return _inside(x, obstacles)


def _inside(x, obstacles):
    d = np.empty(len(x))
    signed_distances(np.ascontiguousarray(x, np.float64), len(x), obstacles.kinds,
                     obstacles.params, obstacles.first, obstacles.last, obstacles.vertices, d)
    return d < 0.0


@numba.njit(cache=True)
def shape_distance(x, y, z, dim, kind, p, first, last, vertices):
    """Signed distance (< 0 inside) and outward unit normal (nx, ny, nz) to one shape."""
    if kind == CIRCLE:
        dx, dy = x - p[0], y - p[1]
        dz = z - p[2] if dim == 3 else 0.0
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r == 0.0:
            return -p[3], 0.0, 1.0, 0.0
        return r - p[3], dx / r, dy / r, dz / r
    if kind == BOX:
        q = np.empty(3)
        c = (np.float64(x), np.float64(y), np.float64(z))   # one type: a float32 body's x, y, z = 0.0
        for d in range(3):
            centre = 0.5 * (p[d] + p[3 + d])
            half = 0.5 * (p[3 + d] - p[d])
            q[d] = abs(c[d] - centre) - half if d < dim else -1e300
        best = 0
        for d in range(1, dim):
            if q[d] > q[best]:
                best = d
        if q[best] <= 0.0:               # inside: out through the nearest face
            n = [0.0, 0.0, 0.0]
            n[best] = 1.0 if c[best] > 0.5 * (p[best] + p[3 + best]) else -1.0
            return q[best], n[0], n[1], n[2]
        out2 = 0.0
        v = [0.0, 0.0, 0.0]
        for d in range(dim):
            if q[d] > 0.0:
                centre = 0.5 * (p[d] + p[3 + d])
                v[d] = q[d] * (1.0 if c[d] > centre else -1.0)
                out2 += q[d] * q[d]
        dist = np.sqrt(out2)
        return dist, v[0] / dist, v[1] / dist, v[2] / dist
    # polygon: nearest edge, inside by the crossing rule
    best2 = 1e300
    nx = 0.0
    ny = 0.0
    inside = False
    for k in range(first, last):
        a = vertices[k]
        b = vertices[first + (k - first + 1) % (last - first)]
        ex, ey = b[0] - a[0], b[1] - a[1]
        t = ((x - a[0]) * ex + (y - a[1]) * ey) / (ex * ex + ey * ey)
        t = min(max(t, 0.0), 1.0)
        px, py = a[0] + t * ex - x, a[1] + t * ey - y
        d2 = px * px + py * py
        if d2 < best2:
            best2 = d2
            nx, ny = -px, -py
        if (a[1] > y) != (b[1] > y) and x < a[0] + (y - a[1]) * ex / ey:
            inside = not inside
    dist = np.sqrt(best2)
    if dist == 0.0:
        return 0.0, 0.0, 1.0, 0.0
    if inside:
        return -dist, -nx / dist, -ny / dist, 0.0
    return dist, nx / dist, ny / dist, 0.0


@numba.njit(cache=True)
def nearest(x, y, z, dim, kinds, params, first, last, vertices):
    """The smallest signed distance over all shapes, with its outward normal."""
    best, bx, by, bz = 1e300, 0.0, 0.0, 0.0
    for s in range(len(kinds)):
        d, nx, ny, nz = shape_distance(x, y, z, dim, kinds[s], params[s], first[s], last[s], vertices)
        if d < best:
            best, bx, by, bz = d, nx, ny, nz
    return best, bx, by, bz


@numba.njit(cache=True)
def nearest_shape(x, y, z, dim, kinds, params, first, last, vertices):
    """Index of the shape with the smallest signed distance."""
    best, which = 1e300, 0
    for s in range(len(kinds)):
        d = shape_distance(x, y, z, dim, kinds[s], params[s], first[s], last[s], vertices)[0]
        if d < best:
            best, which = d, s
    return which


@parallel_kernel()
def signed_distances(pos, n, kinds, params, first, last, vertices, out):
    dim = pos.shape[1]
    for i in numba.prange(n):
        z = pos[i, 2] if dim == 3 else 0.0
        out[i] = nearest(pos[i, 0], pos[i, 1], z, dim, kinds, params, first, last, vertices)[0]


@parallel_kernel()
def push_out(pos, vel, n, dt, kinds, params, first, last, vertices, shape_velocity):
    """Put every particle found inside an obstacle back where it entered: on the segment from
    where it was this substep (x − dt·v, the integrator's own step) to where it is, found by
    bisection — not at the nearest face, which for a thin or tall obstacle can be the far
    side. A particle that was inside already goes to the nearest face. Its inward normal
    velocity relative to the obstacle is removed (the tangential part slides on); motion is
    taken relative to a moving obstacle."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2] if dim == 3 else 0.0
        d, nx, ny, nz = nearest(x, y, z, dim, kinds, params, first, last, vertices)
        if d >= 0.0:
            continue
        s = nearest_shape(x, y, z, dim, kinds, params, first, last, vertices)
        ux = shape_velocity[s, 0]
        uy = shape_velocity[s, 1]
        uz = shape_velocity[s, 2]
        ox = x - dt * (vel[i, 0] - ux)
        oy = y - dt * (vel[i, 1] - uy)
        oz = z - dt * (vel[i, 2] - uz) if dim == 3 else 0.0
        d0, mx, my, mz = nearest(ox, oy, oz, dim, kinds, params, first, last, vertices)
        if d0 >= 0.0:
            outside, inside = 0.0, 1.0          # fractions of the way from old to new
            for _ in range(30):
                t = 0.5 * (outside + inside)
                dt_, mx, my, mz = nearest(ox + t * (x - ox), oy + t * (y - oy),
                                          oz + t * (z - oz), dim, kinds, params, first, last,
                                          vertices)
                if dt_ >= 0.0:
                    outside = t
                else:
                    inside = t
            x, y, z = ox + outside * (x - ox), oy + outside * (y - oy), oz + outside * (z - oz)
            d, nx, ny, nz = nearest(x, y, z, dim, kinds, params, first, last, vertices)
            d = min(d, 0.0)
        pos[i, 0] = x - d * nx
        pos[i, 1] = y - d * ny
        vn = (vel[i, 0] - ux) * nx + (vel[i, 1] - uy) * ny
        if dim == 3:
            pos[i, 2] = z - d * nz
            vn += (vel[i, 2] - uz) * nz
        if vn < 0.0:
            vel[i, 0] -= vn * nx
            vel[i, 1] -= vn * ny
            if dim == 3:
                vel[i, 2] -= vn * nz
