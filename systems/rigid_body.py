"""Floating bodies: rigid crates, boats and balls that Flot integrates itself, two-way
coupled to the water.

A body is a row of ``RigidBodies``, a struct-of-arrays component on the fluid entity (so
snapshots, restore and ``embed`` carry it like any other component): pose (centre of mass,
angle), velocity, angular velocity, mass, moment of inertia and a collider in its own frame,
with the shape codes and distance function of the obstacles (systems/obstacle.py): circle
(params[3] = radius), box (params = −half, +half) or convex polygon (``vertices[first:last]``).

Its boundary particles are the fluid's rest-lattice sites inside it, to the kernel's depth h
(sampled as obstacles are, at creation), kept in the body frame (``local``) and placed in the
world from the pose after every drift: they join the walls' ``BoundaryParticles`` with owner
``−2 − k`` for body k (−1 is the walls, k ≥ 0 obstacle k), so every solver sees a body as it
sees walls. A boundary particle's velocity is v + ω × r, computed from its owner when needed.

``BodyIntegrate`` (after the fluid's drift, each substep): symplectic Euler with gravity on
the fluid's and the game's forces of the substep (systems/body_coupling.py sums the fluid's),
then contacts — the domain's walls against the collider's corners (a circle: its point nearest
each wall), sequential impulses with restitution and Coulomb friction and a positional
correction of the penetration; bodies against each other as circles (spheres) of their
bounding radius — then the boundary particles are placed. The kernels are
systems/rigid_body_2d.py's or, for a 3D fluid, systems/rigid_body_3d.py's (spheres and
boxes; the rows then have 3D columns, ``RigidBodies.empty(3)``: the orientation a
quaternion, ω and the torques vectors, the inertia the principal moments). ``BodyFrame``
clears the forces the game applied for the frame, after it.
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core.boundary import resort
from systems.core.components import BoundaryParticles, CellGrid, Domain, Fluid, Gravity
from systems import rigid_body_2d, rigid_body_3d
from systems.core.stages import CONSTRAINTS, FRAME

CONTACT_ITERATIONS = 8
BOUNCE_SPEED = 0.5       # m/s: slower impacts do not bounce (a resting box does not jitter)
BODY_OWNER = -2          # owner code of body 0; body k is BODY_OWNER − k
EXTERNAL, KINEMATIC = 1, 2   # RigidBodies.external


@dataclass(eq=False)
class RigidBodies:
    """The bodies of one fluid, one row each (struct of arrays, float64 whatever the fluid's
    dtype). Forces and torques are about the centre of mass; angles in radians, CCW. The
    defaults are 2D; ``empty(3)`` gives the 3D columns (module docstring)."""
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    next_id: int = 0
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    params: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    first: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    last: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))   # body frame
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    angle: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    omega: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros(0))
    volume: np.ndarray = field(default_factory=lambda: np.zeros(0))     # m² in 2D
    radius: np.ndarray = field(default_factory=lambda: np.zeros(0))     # bounding circle
    restitution: np.ndarray = field(default_factory=lambda: np.zeros(0))
    friction: np.ndarray = field(default_factory=lambda: np.zeros(0))
    drag: np.ndarray = field(default_factory=lambda: np.zeros(0))       # boundary μ (Pa·s)
    # the fluid's force and torque of the substep being computed (body_coupling adds to them),
    # and those of the last substep (what the game reads)
    force: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fluid_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    fluid_torque: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # the game's: forces held for the current frame, impulses for the next substep
    applied_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    applied_torque: np.ndarray = field(default_factory=lambda: np.zeros(0))
    impulse: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    angular_impulse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # 1 (EXTERNAL): another physics engine integrates the body (engine/pymunk_bridge.py); Flot
    # sums what the water gives it into frame_impulse / frame_angular_impulse (N s, N m s about
    # the pose) for that engine to take. 2 (KINEMATIC): that engine moves it on a script; Flot
    # moves it at its velocity and gives it nothing
    external: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    frame_impulse: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    frame_angular_impulse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # boundary particles in the body frame: body k's are rows local_first[k]:local_last[k]
    local: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    local_first: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    local_last: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    max_speed: float = 0.0       # largest |v| + |ω| R: the time-step limit reads it

    # the columns of the rows that are not plain numbers in 2D: (2D shape, 3D shape)
    COLUMNS = {"params": (7, 7), "position": (2, 3), "velocity": (2, 3), "force": (2, 3),
               "fluid_force": (2, 3), "applied_force": (2, 3), "impulse": (2, 3),
               "frame_impulse": (2, 3), "angle": (None, 4), "omega": (None, 3),
               "inertia": (None, 3), "torque": (None, 3), "fluid_torque": (None, 3),
               "applied_torque": (None, 3), "angular_impulse": (None, 3),
               "frame_angular_impulse": (None, 3)}

    @classmethod
    def empty(cls, dim: int) -> "RigidBodies":
        """No bodies yet, with the columns of a ``dim``-dimensional fluid."""
        bodies = cls()
        if dim == 3:
            for name, (_, cols) in cls.COLUMNS.items():
                setattr(bodies, name, np.zeros((0, cols)))
            bodies.vertices = np.zeros((0, 3))
            bodies.local = np.zeros((0, 3))
        return bodies

    @property
    def dim(self) -> int:
        return self.position.shape[1]

    ROWS = ("ids", "kind", "params", "first", "last", "position", "angle", "velocity", "omega",
            "mass", "inertia", "volume", "radius", "restitution", "friction", "drag", "force",
            "torque", "fluid_force", "fluid_torque", "applied_force", "applied_torque",
            "impulse", "angular_impulse", "external", "frame_impulse", "frame_angular_impulse",
            "local_first", "local_last")

    @property
    def count(self) -> int:
        return len(self.ids)

    def row(self, body_id: int) -> int:
        """The row of the body with the stable id ``body_id`` (KeyError if it was removed)."""
        rows = np.flatnonzero(self.ids == body_id)
        if len(rows) == 0:
            raise KeyError(f"no body with id {body_id} (removed?)")
        return int(rows[0])

    def append(self, values: dict, vertices, local):
        """Add one body: ``values`` holds a row of every array of ROWS but the slices."""
        values = dict(values, first=len(self.vertices), last=len(self.vertices) + len(vertices),
                      local_first=len(self.local), local_last=len(self.local) + len(local))
        for name in self.ROWS:
            old = getattr(self, name)
            new = np.asarray(values[name], old.dtype).reshape((1,) + old.shape[1:])
            setattr(self, name, np.ascontiguousarray(np.concatenate([old, new])))
        self.vertices = np.ascontiguousarray(np.concatenate([self.vertices, vertices]))
        self.local = np.ascontiguousarray(np.concatenate([self.local, local]))
        self.next_id += 1

    def delete(self, k: int):
        """Remove row ``k``, its vertices and its boundary particles (the slices that follow
        shift down)."""
        nv = self.last[k] - self.first[k]
        nl = self.local_last[k] - self.local_first[k]
        self.vertices = np.ascontiguousarray(np.delete(self.vertices, np.s_[self.first[k]:self.last[k]], 0))
        self.local = np.ascontiguousarray(np.delete(self.local, np.s_[self.local_first[k]:self.local_last[k]], 0))
        for name, shift in (("first", nv), ("last", nv), ("local_first", nl), ("local_last", nl)):
            arr = getattr(self, name)
            arr[k + 1:] -= shift
        for name in self.ROWS:
            setattr(self, name, np.ascontiguousarray(np.delete(getattr(self, name), k, 0)))


def place(bodies: RigidBodies, boundary: BoundaryParticles, grid: CellGrid):
    """Put every body's boundary particles where its pose says: the walls' and obstacles' rows
    are kept (in their order), the bodies' rows rebuilt from ``local``, all sorted by cell."""
    keep = boundary.owner >= -1
    dtype = boundary.position.dtype
    dim = bodies.dim
    world = np.zeros((len(bodies.local), dim), dtype)
    speed = np.zeros((len(bodies.local), dim), dtype)
    owner = np.zeros(len(bodies.local), np.int64)
    kernels = rigid_body_3d if dim == 3 else rigid_body_2d
    kernels.world_points(bodies.local, bodies.angle, bodies.position, bodies.velocity,
                         bodies.omega, bodies.local_first, bodies.local_last, BODY_OWNER, world,
                         speed, owner)
    volume = boundary.volume[0] if len(boundary.volume) else 0.0
    still = (boundary.velocity[keep] if boundary.moving
             else np.zeros((int(keep.sum()), dim), dtype))
    boundary.position = np.ascontiguousarray(np.concatenate([boundary.position[keep], world]))
    boundary.volume = np.concatenate([boundary.volume[keep], np.full(len(world), volume, dtype)])
    boundary.owner = np.concatenate([boundary.owner[keep], owner])
    boundary.velocity = np.ascontiguousarray(np.concatenate([still, speed]))
    resort(boundary, grid)


def max_speed(bodies: RigidBodies) -> float:
    """The fastest surface speed of any body, |v| + |ω| R (the time-step limit reads it)."""
    if bodies.dim == 2:
        speed = np.hypot(bodies.velocity[:, 0], bodies.velocity[:, 1])
        return float(np.max(speed + np.abs(bodies.omega) * bodies.radius))
    speed = np.linalg.norm(bodies.velocity, axis=1)
    return float(np.max(speed + np.linalg.norm(bodies.omega, axis=1) * bodies.radius))


class BodyIntegrate(esper.Processor):
    """Symplectic Euler, contacts, placement of the boundary particles (module docstring)."""
    name = "body_integrate"
    sleeping_rows = True     # moves the bodies only (systems/sleep.py)
    stage = CONSTRAINTS
    requires = (Fluid, RigidBodies, BoundaryParticles, CellGrid, Domain, Gravity)

    def awake_boxes(self, frame_dt):
        """Around each body, as far as the fastest body's surface moves within a frame: the
        water a body floats on stays awake, since only awake particles push on bodies."""
        boxes = []
        for _, (_, bodies, *_) in esper.get_components(*self.requires):
            reach = bodies.radius + bodies.max_speed * frame_dt
            for k in range(bodies.count):
                boxes.append((bodies.position[k] - reach[k], bodies.position[k] + reach[k]))
        return boxes

    wake_boxes = awake_boxes     # where a body that moves, or is pushed, may move water

    def at_rest(self, speed):
        """No body moves faster than ``speed`` (|v| + |ω| R), none is driven or pushed by
        the game, and none belongs to another physics engine (systems/sleep.py)."""
        for _, (_, bodies, *_) in esper.get_components(*self.requires):
            if bodies.count and (bodies.max_speed >= speed or np.any(bodies.external != 0)
                                 or np.any(bodies.applied_force) or np.any(bodies.applied_torque)
                                 or np.any(bodies.impulse) or np.any(bodies.angular_impulse)):
                return False
        return True

    def process(self, dt):
        for _, (_, bodies, boundary, grid, domain, gravity) in esper.get_components(*self.requires):
            if bodies.count == 0 or dt <= 0.0:
                continue
            kernels = rigid_body_3d if bodies.dim == 3 else rigid_body_2d
            kernels.integrate(
                bodies.position, bodies.angle, bodies.velocity, bodies.omega, bodies.mass,
                bodies.inertia, bodies.force, bodies.torque, bodies.applied_force,
                bodies.applied_torque, bodies.impulse, bodies.angular_impulse, bodies.external,
                bodies.frame_impulse, bodies.frame_angular_impulse,
                gravity.vector.astype(np.float64), dt, KINEMATIC)
            bodies.fluid_force[:] = bodies.force
            bodies.fluid_torque[:] = bodies.torque
            bodies.force[:] = 0.0
            bodies.torque[:] = 0.0
            kernels.wall_contacts(
                bodies.position, bodies.angle, bodies.velocity, bodies.omega, bodies.mass,
                bodies.inertia, bodies.kind, bodies.params, bodies.first, bodies.last,
                bodies.vertices, bodies.restitution, bodies.friction, bodies.external,
                domain.lo.astype(np.float64), domain.hi.astype(np.float64),
                CONTACT_ITERATIONS, BOUNCE_SPEED)
            body_contacts(bodies.position, bodies.velocity, bodies.mass, bodies.radius,
                          bodies.restitution, bodies.external)
            place(bodies, boundary, grid)
            bodies.max_speed = max_speed(bodies)


class BodyFrame(esper.Processor):
    """After each frame: the forces the game applied for it (``apply_force``) are spent."""
    name = "body_frame"
    sleeping_rows = True     # touches no rows (systems/sleep.py)
    stage = FRAME
    requires = (Fluid, RigidBodies)

    def process(self, dt):
        for _, (_, bodies) in esper.get_components(*self.requires):
            bodies.applied_force[:] = 0.0
            bodies.applied_torque[:] = 0.0


@numba.njit(cache=True)
def body_contacts(x, v, mass, radius, restitution, external):
    """Every pair of bodies as circles (spheres in 3D) of their bounding radius: overlap undone
    in proportion to the inverse masses, the approach removed (restitution: the smaller of
    the two). Pairs with an external body are its engine's to resolve."""
    dim = x.shape[1]
    nrm = np.empty(dim)
    for a in range(len(mass)):
        for b in range(a + 1, len(mass)):
            if external[a] or external[b]:
                continue
            d2 = 0.0
            for c in range(dim):
                nrm[c] = x[b, c] - x[a, c]
                d2 += nrm[c] * nrm[c]
            d = np.sqrt(d2)
            overlap = radius[a] + radius[b] - d
            if overlap <= 0.0 or d == 0.0:
                continue
            wa, wb = 1.0 / mass[a], 1.0 / mass[b]
            share = overlap / (wa + wb)
            vn = 0.0
            for c in range(dim):
                nrm[c] = nrm[c] / d
                x[a, c] -= nrm[c] * share * wa
                x[b, c] += nrm[c] * share * wb
                vn += (v[b, c] - v[a, c]) * nrm[c]
            if vn < 0.0:
                e = min(restitution[a], restitution[b]) if vn < -BOUNCE_SPEED else 0.0
                j = -(1.0 + e) * vn / (wa + wb)
                for c in range(dim):
                    v[a, c] -= j * nrm[c] * wa
                    v[b, c] += j * nrm[c] * wb
