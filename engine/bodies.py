"""Floating bodies, the game's side: ``sim.add_body`` checks a body and adds it (its state
lives in the ``RigidBodies`` component of systems/rigid_body.py), ``Body`` is the handle the
game keeps, ``submerged_fraction`` what share of it is under water.

A body is checked whole before anything changes, so a refused one leaves the simulation as
it was. Mass and inertia come from ``density`` (kg/m³, per unit depth in 2D) or are given.
Its boundary particles are sampled as obstacles' are (systems.obstacle.rest_sites): the
fluid's rest-lattice sites inside it, to depth h, with the lattice's Akinci volume; the fluid
inside it is removed. 3D bodies (spheres and boxes) are engine/bodies_3d.py's.
"""
import math

import numpy as np

from systems.core import checks
from systems.core.components import BoundaryParticles, CellGrid
from systems.obstacle import BOX, CIRCLE, POLYGON, Obstacles, inside, rest_sites
from systems.rigid_body import RigidBodies, max_speed, place

from . import bodies_3d

SHAPES = {"circle": CIRCLE, "box": BOX, "polygon": POLYGON}
CIRCLE_SIDES = 64        # a circle's outline, for its submerged share


DRIVES = ("velocity", "angular_velocity", "apply_force", "apply_impulse")


class Body:
    """A handle on one floating body of a Simulation (valid until ``sim.remove_body``; it
    survives snapshots and restores). Vectors are copies: assign to change them."""

    def __init__(self, sim, body_id: int):
        self._sim = sim
        self.id = body_id

    def _rows(self):
        bodies = self._sim.components_of(RigidBodies)
        if bodies is None:
            raise KeyError(f"no body with id {self.id} (removed?)")
        return bodies, bodies.row(self.id)

    def _get(self, name):
        bodies, k = self._rows()
        value = getattr(bodies, name)[k]
        return value.copy() if isinstance(value, np.ndarray) else float(value)

    position = property(lambda self: self._get("position"), doc="Centre of mass (m), a copy.")
    angle = property(lambda self: self._get("angle"),
                     doc="Rotation: rad, counter-clockwise (2D); a unit quaternion (w, x, y, z) (3D).")
    mass = property(lambda self: self._get("mass"), doc="kg (per metre of depth in 2D).")
    inertia = property(lambda self: self._get("inertia"),
                       doc="Moment of inertia (kg m²); in 3D the principal moments, body frame.")
    volume = property(lambda self: self._get("volume"), doc="m³ (area, m², in 2D).")
    radius = property(lambda self: self._get("radius"), doc="Bounding radius about the centre (m).")
    force = property(lambda self: self._get("fluid_force"),
                     doc="The water's force on the body in the last substep (N).")
    torque = property(lambda self: self._get("fluid_torque"),
                      doc="The water's torque on the body in the last substep (N m).")

    @property
    def velocity(self):
        """Velocity of the centre of mass (m/s), a copy; assign to set it."""
        return self._get("velocity")

    @velocity.setter
    def velocity(self, value):
        self._sim.drive_body(self, "velocity", value)

    @property
    def angular_velocity(self):
        """rad/s, counter-clockwise (2D); a vector (3D); assign to set it."""
        return self._get("omega")

    @angular_velocity.setter
    def angular_velocity(self, value):
        self._sim.drive_body(self, "angular_velocity", value)

    def apply_force(self, force, point=None):
        """Push with ``force`` (N) for the rest of the next frame, at the world ``point``
        (default: the centre of mass); forces applied in one frame add up."""
        self._sim.drive_body(self, "apply_force", force, point)

    def apply_impulse(self, impulse, point=None):
        """Change the momentum by ``impulse`` (N s) at the start of the next substep, at the
        world ``point`` (default: the centre of mass)."""
        self._sim.drive_body(self, "apply_impulse", impulse, point)

    # what Simulation.drive_body does (through it, a recording holds every push: engine/replay.py)
    def _moment(self, bodies, k, vector, point):
        dim = bodies.dim
        if point is None:
            return 0.0 if dim == 2 else np.zeros(3)
        r = checks.vector("point", point, dim) - bodies.position[k]
        return float(r[0] * vector[1] - r[1] * vector[0]) if dim == 2 else np.cross(r, vector)

    def _drive(self, action, value, point):
        bodies, k = self._rows()
        if bodies.external[k]:
            raise ValueError(f"{self!r} is integrated by another physics engine (pymunk): "
                             f"push its own body instead")
        dim = bodies.dim
        if action == "velocity":
            bodies.velocity[k] = checks.vector("velocity", value, dim)
        elif action == "angular_velocity":
            bodies.omega[k] = (checks.number("angular_velocity", value) if dim == 2
                               else checks.vector("angular_velocity", value, 3))
        elif action == "apply_force":
            f = checks.vector("force", value, dim)
            bodies.applied_torque[k] += self._moment(bodies, k, f, point)
            bodies.applied_force[k] += f
        elif action == "apply_impulse":
            j = checks.vector("impulse", value, dim)
            bodies.angular_impulse[k] += self._moment(bodies, k, j, point)
            bodies.impulse[k] += j
        else:
            raise ValueError(f"action must be one of {DRIVES}, got {action!r}")

    def __eq__(self, other):
        return isinstance(other, Body) and other._sim is self._sim and other.id == self.id

    def __hash__(self):
        return hash((id(self._sim), self.id))

    def __repr__(self):
        return f"Body(id={self.id})"


def _rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _outline(shape, size, radius, points):
    """(kind, params (7,), body-frame vertices, outline for area and contacts, area, second
    moment per unit mass about the centroid, centroid offset) of a checked shape."""
    params = np.zeros(7)
    if shape == "circle":
        r = checks.number("radius", radius, positive=True)
        params[3] = r
        t = np.linspace(0.0, 2.0 * np.pi, CIRCLE_SIDES, endpoint=False)
        outline = r * np.stack([np.cos(t), np.sin(t)], axis=1)
        return CIRCLE, params, np.zeros((0, 2)), outline, math.pi * r * r, 0.5 * r * r, np.zeros(2)
    if shape == "box":
        w, h = checks.vector("size", size, 2)
        if w <= 0 or h <= 0:
            raise ValueError(f"size must be > 0 on both axes, got {[w, h]}")
        params[:2], params[3:5] = (-0.5 * w, -0.5 * h), (0.5 * w, 0.5 * h)
        outline = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) * 0.5
        return BOX, params, np.zeros((0, 2)), outline, w * h, (w * w + h * h) / 12.0, np.zeros(2)
    verts = checks.rows("points", points, 2)
    keep = np.any(verts != np.roll(verts, 1, axis=0), axis=1)
    verts = verts[keep] if keep.any() else verts[:1]
    if len(verts) < 3:
        raise ValueError("points: a polygon body needs at least 3 distinct points")
    x, y = verts[:, 0], verts[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = 0.5 * cross.sum()
    scale = float(np.max(np.abs(verts - verts.mean(axis=0)))) ** 2
    if abs(area) <= 1e-9 * scale:
        raise ValueError("points: the polygon is degenerate (it encloses no area)")
    if area < 0:                                     # counter-clockwise from here on
        verts, area = verts[::-1].copy(), -area
        x, y = verts[:, 0], verts[:, 1]
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    e = np.roll(verts, -1, axis=0) - verts
    turns = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    if np.any(turns < -1e-12 * scale):
        raise ValueError("points: the polygon is not convex")
    cx = float(((x + np.roll(x, -1)) * cross).sum() / (6.0 * area))
    cy = float(((y + np.roll(y, -1)) * cross).sum() / (6.0 * area))
    centred = verts - (cx, cy)
    u, v = centred[:, 0], centred[:, 1]
    c2 = u * np.roll(v, -1) - np.roll(u, -1) * v
    second = ((u * u + u * np.roll(u, -1) + np.roll(u, -1) ** 2
               + v * v + v * np.roll(v, -1) + np.roll(v, -1) ** 2) * c2).sum() / 12.0
    return POLYGON, params, centred, centred, float(area), float(second / area), np.array([cx, cy])


def add_body(sim, shape, size=None, radius=None, points=None, density=None, mass=None,
             position=None, angle=0.0, velocity=None, angular_velocity=None, restitution=0.2,
             friction=0.5, drag=None, inertia=None, external=0, orientation=None) -> Body:
    """Check and add one body (see ``GameAPI.add_body``); returns its handle. ``inertia``
    (kg m²; 3D: the 3 principal moments) replaces the one of the shape and mass;
    ``external`` (systems.rigid_body's EXTERNAL or KINEMATIC) hands its integration to
    another physics engine (engine/pymunk_bridge.py)."""
    restitution = checks.number("restitution", restitution, non_negative=True, maximum=1.0)
    friction = checks.number("friction", friction, non_negative=True)
    drag = sim.material.viscosity if drag is None else checks.number("drag", drag,
                                                                     non_negative=True)
    if sim.dim == 3:
        if points is not None:
            raise ValueError("points: 3D bodies are spheres and boxes (no polygons)")
        if not (isinstance(angle, (int, float)) and angle == 0.0):
            raise ValueError("angle: a 3D body's rotation is its orientation (a quaternion)")
        row, local, inside_it = bodies_3d.add_body(
            sim, shape, size, radius, density, mass, position, orientation, velocity,
            angular_velocity, inertia, restitution, friction, drag, external)
        return _add(sim, row, np.zeros((0, 3)), local, inside_it)
    if orientation is not None:
        raise ValueError("orientation: a 2D body's rotation is its angle (rad)")
    checks.choice("shape", shape, SHAPES)
    kind, params, verts, outline, area, gyration, centroid = _outline(shape, size, radius, points)
    if (density is None) == (mass is None):
        raise ValueError("give the body's density or its mass (one of them)")
    if mass is None:
        density = checks.number("density", density, positive=True)
        mass = density * area
    mass = checks.number("mass", mass, positive=True)
    inertia = mass * gyration if inertia is None else checks.number("inertia", inertia,
                                                                    positive=True)
    pos = checks.vector("position", position, 2)
    angle = checks.number("angle", angle)
    vel = np.zeros(2) if velocity is None else checks.vector("velocity", velocity, 2)
    omega = checks.number("angular_velocity", 0.0 if angular_velocity is None else angular_velocity)
    rot = _rotation(angle)
    centre = pos + rot @ centroid                      # points are about ``position``
    world = centre + outline @ rot.T
    lo, hi = sim.domain
    extent = outline.max(axis=0) - outline.min(axis=0)
    name = {"circle": "radius", "box": "size", "polygon": "points"}[shape]
    if np.any(extent >= hi - lo):
        raise ValueError(f"{name}: the body ({extent.tolist()} m) is larger than the domain")
    if np.any(world < lo) or np.any(world > hi):
        raise ValueError(f"position: the body at {pos.tolist()} overlaps a wall of the domain")
    one = Obstacles()
    if kind == CIRCLE:
        one.add(CIRCLE, [*centre, 0.0, params[3]])
    else:
        one.add(POLYGON, (), world)
    sites, depth = rest_sites(sim, one)
    if not depth.min() <= -0.5 * sim.h + 0.5 * sim.spacing:
        raise ValueError(f"{name}: the body is thinner than the kernel radius h = {sim.h:g} m")
    chosen = sites[(depth <= 0.0) & (depth >= -sim.h)]
    local = (chosen - centre) @ rot                    # world → body frame
    row = dict(kind=kind, params=params, position=centre, angle=angle,
               velocity=vel, omega=omega, mass=mass, inertia=inertia,
               volume=area, radius=float(np.max(np.hypot(outline[:, 0], outline[:, 1]))),
               restitution=restitution, friction=friction, drag=drag,
               force=np.zeros(2), torque=0.0, fluid_force=np.zeros(2), fluid_torque=0.0,
               applied_force=np.zeros(2), applied_torque=0.0, impulse=np.zeros(2),
               angular_impulse=0.0, external=int(external),
               frame_impulse=np.zeros(2), frame_angular_impulse=0.0)
    return _add(sim, row, verts, local, lambda x: inside(x, one))


def _add(sim, row, verts, local, inside_it) -> Body:
    """Append a checked body's row, place it, remove the water inside it."""
    bodies = sim.components_of(RigidBodies) or sim.attach(RigidBodies.empty(sim.dim))
    body_id = bodies.next_id
    bodies.append(dict(row, ids=body_id), verts, local)
    bodies.max_speed = max_speed(bodies)
    place(bodies, sim.component(BoundaryParticles), sim.component(CellGrid))
    sim.remove_particles(inside_it)
    return Body(sim, body_id)


def place_all(sim):
    """Put every body's boundary particles where its pose says, after poses were set from
    outside (engine/pymunk_bridge.py), and refresh the speed the time step reads."""
    bodies = sim.components_of(RigidBodies)
    place(bodies, sim.component(BoundaryParticles), sim.component(CellGrid))
    bodies.max_speed = max_speed(bodies)


def remove_body(sim, body: Body):
    """Take ``body`` and its boundary particles out of ``sim``."""
    if not isinstance(body, Body) or body._sim is not sim:
        raise TypeError(f"remove_body takes a Body of this simulation, got {body!r}")
    bodies, k = body._rows()
    bodies.delete(k)
    place(bodies, sim.component(BoundaryParticles), sim.component(CellGrid))


def bodies(sim) -> list[Body]:
    rigid = sim.components_of(RigidBodies)
    return [] if rigid is None else [Body(sim, int(i)) for i in rigid.ids]


def world_outline(sim, body: Body) -> np.ndarray:
    """The body's outline in the world (a circle as a CIRCLE_SIDES-gon), counter-clockwise
    (2D bodies)."""
    rigid, k = body._rows()
    if rigid.dim != 2:
        raise ValueError("world_outline: a 3D body has no outline (2D bodies only)")
    if rigid.kind[k] == CIRCLE:
        r = rigid.params[k, 3]
        t = np.linspace(0.0, 2.0 * np.pi, CIRCLE_SIDES, endpoint=False)
        local = r * np.stack([np.cos(t), np.sin(t)], axis=1)
    elif rigid.kind[k] == BOX:
        hx, hy = rigid.params[k, 3], rigid.params[k, 4]
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    else:
        local = rigid.vertices[rigid.first[k]:rigid.last[k]]
    return rigid.position[k] + local @ _rotation(float(rigid.angle[k])).T


def _area(poly):
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _below(poly, a, b):
    """The part of the polygon where y ≤ a + b x (Sutherland–Hodgman, one half-plane)."""
    out = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        fp, fq = p[1] - (a + b * p[0]), q[1] - (a + b * q[0])
        if fp <= 0:
            out.append(p)
        if (fp < 0) != (fq < 0) and fp != fq:
            t = fp / (fp - fq)
            out.append(p + t * (q - p))
    return np.array(out).reshape(-1, 2)


def submerged_fraction(sim, body: Body) -> float:
    """Share of the body's area below the water surface beside it: ``surface_height`` a kernel
    radius plus a spacing beyond each side of the body (inside it there is no water to read),
    joined by a straight line; no water on a side reads as the floor. In 3D: its volume below
    the plane through the surface beside it (engine/bodies_3d.py)."""
    if sim.dim == 3:
        rigid, k = body._rows()
        return bodies_3d.submerged_fraction(sim, rigid, k)
    poly = world_outline(sim, body)
    lo, hi = sim.domain
    margin = sim.h + sim.spacing
    xl = max(float(poly[:, 0].min()) - margin, float(lo[0]) + 0.5 * sim.spacing)
    xr = min(float(poly[:, 0].max()) + margin, float(hi[0]) - 0.5 * sim.spacing)
    heights = np.asarray(sim.surface_height(np.array([xl, xr])), float)
    heights = np.where(np.isnan(heights), float(lo[1]), heights)
    slope = (heights[1] - heights[0]) / (xr - xl) if xr > xl else 0.0
    below = _below(poly, heights[0] - slope * xl, slope)
    return min(max(_area(below) / _area(poly), 0.0), 1.0)
