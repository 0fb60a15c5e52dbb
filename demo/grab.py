"""Grabbing floating bodies with the mouse (demo/app.py): left-press on a body picks it up at
that point, dragging pulls the point towards the pointer, releasing lets it fly on with the
velocity it had — a throw.

The pull is an impulse each frame at the grabbed point (``Body.apply_impulse``, so a
recording of the demo replays it): the body's mass (in 3D its mass and inertia at that
point) times the change that takes that point a fraction of the way to the pointer's
velocity plus the gap to the pointer closed in ``CATCH`` seconds, capped at ``MAX_SPEED``.
Applied off-centre, it turns the body as a hand would; gravity and the water keep acting, so
a heavy crate sags on the end of the pull.

In 3D (demo/view3d.py) a press picks the body whose box or sphere the ray under the pointer
enters first, and holds it at that point, dragged in the plane facing the camera at the
depth where it was picked; held off-centre, it turns there as in 2D.
"""
import math

import numpy as np

from engine.bodies import world_outline
from engine.bodies_3d import rotation_matrix
from systems.obstacle import BOX
from systems.rigid_body import RigidBodies

CATCH = 0.05          # s: the gap between the grabbed point and the pointer closes at 1/CATCH
MAX_SPEED = 10.0      # m/s: the fastest the pull drives the grabbed point
SHARE = 0.8           # of the missing velocity made up each frame (softer than all at once)


def ray_entry(kind, params, centre, rot, eye, ray):
    """Where the ray eye + t·ray (t ≥ 0) enters a 3D body (its kind, params, centre and
    rotation matrix, systems.rigid_body.RigidBodies' rows): the smallest such t, 0 from
    inside, None if it misses. A box by its slabs in the body frame, a sphere by its
    quadratic."""
    o = (np.asarray(eye, float) - centre) @ rot
    d = np.asarray(ray, float) @ rot
    if kind == BOX:
        half = params[3:6]
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)          # parallel to a slab: never crosses it
        t1, t2 = (-half - o) / d, (half - o) / d
        near, far = float(np.max(np.minimum(t1, t2))), float(np.min(np.maximum(t1, t2)))
        return max(near, 0.0) if near <= far and far >= 0.0 else None
    a, b, c = float(d @ d), float(o @ d), float(o @ o) - params[3] ** 2
    disc = b * b - a * c
    if disc < 0.0:
        return None
    near, far = (-b - math.sqrt(disc)) / a, (-b + math.sqrt(disc)) / a
    return max(near, 0.0) if far >= 0.0 else None


def point_mobility(body, r):
    """K with Δv = K J: the change of the velocity of a 3D body's point at r from its centre
    that an impulse J there makes (J/m + I⁻¹(r × J) × r, I the world inertia)."""
    rot = rotation_matrix(body.angle)
    inverse_inertia = rot @ np.diag(1.0 / np.asarray(body.inertia, float)) @ rot.T
    cross = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return np.eye(3) / body.mass - cross @ inverse_inertia @ cross


def inside(polygon, point) -> bool:
    """Whether ``point`` is inside the convex, counter-clockwise ``polygon``."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    rel = np.asarray(point) - polygon
    return bool(np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0.0))


class Grab:
    """The body held by the mouse, if any, and where it is held (in the body's frame)."""

    def __init__(self):
        self.body = None
        self.local = np.zeros(2)
        self.target = np.zeros(2)
        self.last_target = np.zeros(2)

    @property
    def active(self) -> bool:
        return self.body is not None

    def start(self, sim, point) -> bool:
        """Pick up the topmost body under ``point`` (world m); False if there is none (or the
        simulation is 3D: its bodies are not grabbed)."""
        for body in (reversed(sim.bodies) if sim.dim == 2 else ()):
            if inside(world_outline(sim, body), point):
                c, s = math.cos(body.angle), math.sin(body.angle)
                r = np.asarray(point, float) - body.position
                self.body, self.local = body, np.array([c * r[0] + s * r[1], -s * r[0] + c * r[1]])
                self.target = self.last_target = np.asarray(point, float)
                return True
        return False

    def start_3d(self, sim, eye, ray) -> bool:
        """Pick up the body of a 3D ``sim`` that the ray eye + t ray (t > 0) enters first, at
        the point where it enters; False if it meets none."""
        rows = sim.components_of(RigidBodies)
        best = None
        for body in sim.bodies:
            k = rows.row(body.id)
            rot = rotation_matrix(rows.angle[k])
            t = ray_entry(rows.kind[k], rows.params[k], rows.position[k], rot, eye, ray)
            if t is not None and (best is None or t < best[0]):
                best = (t, body, rot)
        if best is None:
            return False
        t, body, rot = best
        point = np.asarray(eye, float) + t * np.asarray(ray, float)
        self.body, self.local = body, (point - body.position) @ rot
        self.target = self.last_target = point
        return True

    def move(self, point):
        self.target = np.asarray(point, float)

    def release(self):
        self.body = None

    def apply(self, dt):
        """This frame's pull (module docstring), before the simulation steps."""
        if self.body is None:
            return
        body = self.body
        if len(self.local) == 3:
            r = rotation_matrix(body.angle) @ self.local
            held = body.position + r
            point_velocity = body.velocity + np.cross(body.angular_velocity, r)
        else:
            c, s = math.cos(body.angle), math.sin(body.angle)
            r = np.array([c * self.local[0] - s * self.local[1], s * self.local[0] + c * self.local[1]])
            held = body.position + r
            point_velocity = body.velocity + body.angular_velocity * np.array([-r[1], r[0]])
        pointer_velocity = (self.target - self.last_target) / dt
        self.last_target = self.target
        wanted = pointer_velocity + (self.target - held) / CATCH
        speed = float(np.linalg.norm(wanted))
        if speed > MAX_SPEED:
            wanted *= MAX_SPEED / speed
        if len(self.local) == 3:
            # the impulse that gives the held point that change, through the body's mass and
            # inertia there: m alone over-corrects the spin of a box held by a corner, and
            # blew up
            impulse = np.linalg.solve(point_mobility(body, held - body.position),
                                      wanted - point_velocity)
        else:
            impulse = body.mass * (wanted - point_velocity)
        body.apply_impulse(SHARE * impulse, point=held)
