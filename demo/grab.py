"""Grabbing floating bodies with the mouse (demo/app.py): left-press on a body picks it up at
that point, dragging pulls the point towards the pointer, releasing lets it fly on with the
velocity it had — a throw.

The pull is an impulse each frame at the grabbed point (``Body.apply_impulse``, so a
recording of the demo replays it): the body's mass times the change that takes that point a
fraction of the way to the pointer's velocity plus the gap to the pointer closed in
``CATCH`` seconds, capped at ``MAX_SPEED``. Applied off-centre, it turns the body as a hand
would; gravity and the water keep acting, so a heavy crate sags on the end of the pull.

In 3D (demo/view3d.py) a press picks the nearest body whose bounding sphere the ray under the
pointer crosses, and holds it by its centre (no turning), dragged in the plane facing the
camera at the depth where it was picked.
"""
import math

import numpy as np

from engine.bodies import world_outline

CATCH = 0.05          # s: the gap between the grabbed point and the pointer closes at 1/CATCH
MAX_SPEED = 10.0      # m/s: the fastest the pull drives the grabbed point
SHARE = 0.8           # of the missing velocity made up each frame (softer than all at once)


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
        """Pick up the nearest body of a 3D ``sim`` whose bounding sphere the ray eye + t ray
        (t > 0) crosses, held by its centre; False if there is none."""
        best = None
        for body in sim.bodies:
            centre = body.position - eye
            t = float(centre @ ray) / float(ray @ ray)
            if t > 0.0 and np.linalg.norm(centre - t * ray) <= body.radius:
                best = (t, body) if best is None or t < best[0] else best
        if best is None:
            return False
        self.body, self.local = best[1], np.zeros(3)
        self.target = self.last_target = best[1].position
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
        if len(self.local) == 3:                     # 3D: held by the centre
            held, point_velocity = body.position, body.velocity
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
        body.apply_impulse(SHARE * body.mass * (wanted - point_velocity), point=held)
