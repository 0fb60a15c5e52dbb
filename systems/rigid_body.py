"""Floating bodies (2D): rigid crates, boats and balls that Flot integrates itself, two-way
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
then contacts — the domain's walls against the collider's vertices (circle: its lowest point
per wall), sequential impulses with restitution and Coulomb friction and a positional
correction of the penetration; bodies against each other as circles of their bounding radius —
then the boundary particles are placed. ``BodyFrame`` clears the forces the game applied for
the frame, after it.
"""
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core.boundary import resort
from systems.core.components import BoundaryParticles, CellGrid, Domain, Fluid, Gravity
from systems.core.stages import CONSTRAINTS, FRAME
from systems.obstacle import CIRCLE

CONTACT_ITERATIONS = 8
BOUNCE_SPEED = 0.5       # m/s: slower impacts do not bounce (a resting box does not jitter)
BODY_OWNER = -2          # owner code of body 0; body k is BODY_OWNER − k
EXTERNAL, KINEMATIC = 1, 2   # RigidBodies.external


@dataclass(eq=False)
class RigidBodies:
    """The bodies of one fluid, one row each (struct of arrays, float64 whatever the fluid's
    dtype). Forces and torques are about the centre of mass; angles in radians, CCW."""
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
    world = np.zeros((len(bodies.local), 2), dtype)
    speed = np.zeros((len(bodies.local), 2), dtype)
    owner = np.zeros(len(bodies.local), np.int64)
    world_points(bodies.local, bodies.position, bodies.angle, bodies.velocity, bodies.omega,
                 bodies.local_first, bodies.local_last, world, speed, owner)
    volume = boundary.volume[0] if len(boundary.volume) else 0.0
    still = (boundary.velocity[keep] if boundary.moving
             else np.zeros((int(keep.sum()), 2), dtype))
    boundary.position = np.ascontiguousarray(np.concatenate([boundary.position[keep], world]))
    boundary.volume = np.concatenate([boundary.volume[keep], np.full(len(world), volume, dtype)])
    boundary.owner = np.concatenate([boundary.owner[keep], owner])
    boundary.velocity = np.ascontiguousarray(np.concatenate([still, speed]))
    resort(boundary, grid)


@numba.njit(cache=True)
def world_points(local, position, angle, velocity, omega, first, last, out, speed, owner):
    """Each body's boundary particles in the world, with their velocity v + ω × r."""
    for k in range(len(position)):
        c, s = np.cos(angle[k]), np.sin(angle[k])
        for r in range(first[k], last[k]):
            rx = c * local[r, 0] - s * local[r, 1]
            ry = s * local[r, 0] + c * local[r, 1]
            out[r, 0] = position[k, 0] + rx
            out[r, 1] = position[k, 1] + ry
            speed[r, 0] = velocity[k, 0] - omega[k] * ry
            speed[r, 1] = velocity[k, 1] + omega[k] * rx
            owner[r] = BODY_OWNER - k


class BodyIntegrate(esper.Processor):
    """Symplectic Euler, contacts, placement of the boundary particles (module docstring)."""
    name = "body_integrate"
    stage = CONSTRAINTS
    requires = (Fluid, RigidBodies, BoundaryParticles, CellGrid, Domain, Gravity)

    def process(self, dt):
        for _, (_, bodies, boundary, grid, domain, gravity) in esper.get_components(*self.requires):
            if bodies.count == 0 or dt <= 0.0:
                continue
            integrate(
                bodies.position, bodies.angle, bodies.velocity, bodies.omega, bodies.mass,
                bodies.inertia, bodies.force, bodies.torque, bodies.applied_force,
                bodies.applied_torque, bodies.impulse, bodies.angular_impulse, bodies.external,
                bodies.frame_impulse, bodies.frame_angular_impulse,
                gravity.vector.astype(np.float64), dt)
            bodies.fluid_force[:] = bodies.force
            bodies.fluid_torque[:] = bodies.torque
            bodies.force[:] = 0.0
            bodies.torque[:] = 0.0
            wall_contacts(bodies.position, bodies.angle, bodies.velocity, bodies.omega,
                          bodies.mass, bodies.inertia, bodies.kind, bodies.params, bodies.first,
                          bodies.last, bodies.vertices, bodies.restitution, bodies.friction,
                          bodies.external, domain.lo.astype(np.float64),
                          domain.hi.astype(np.float64))
            body_contacts(bodies.position, bodies.velocity, bodies.mass, bodies.radius,
                          bodies.restitution, bodies.external)
            place(bodies, boundary, grid)
            speed = np.hypot(bodies.velocity[:, 0], bodies.velocity[:, 1])
            bodies.max_speed = float(np.max(speed + np.abs(bodies.omega) * bodies.radius))


class BodyFrame(esper.Processor):
    """After each frame: the forces the game applied for it (``apply_force``) are spent."""
    name = "body_frame"
    stage = FRAME
    requires = (Fluid, RigidBodies)

    def process(self, dt):
        for _, (_, bodies) in esper.get_components(*self.requires):
            bodies.applied_force[:] = 0.0
            bodies.applied_torque[:] = 0.0


@numba.njit(cache=True)
def integrate(x, angle, v, omega, mass, inertia, force, torque, applied, applied_torque,
              impulse, angular_impulse, external, frame_impulse, frame_angular_impulse, gravity,
              dt):
    """v += dt (F/m + g) + J/m, ω += dt τ/I + L/I, then x += dt v, θ += dt ω; the impulses are
    spent. An external body's engine integrates it (engine/pymunk_bridge.py): the water's
    dt F and dt τ also go to its frame impulse, for that engine, and the step here is only
    where the body goes until the engine's pose replaces it — the same step the engine
    takes with that impulse, so the boundary is where the engine will put the body."""
    for k in range(len(mass)):
        if external[k] == KINEMATIC:          # moved by its engine at its velocity, no more
            for d in range(2):
                impulse[k, d] = 0.0
                x[k, d] += dt * v[k, d]
            angular_impulse[k] = 0.0
            angle[k] += dt * omega[k]
            continue
        if external[k]:
            for d in range(2):
                frame_impulse[k, d] += dt * force[k, d] + impulse[k, d]
            frame_angular_impulse[k] += dt * torque[k] + angular_impulse[k]
        for d in range(2):
            v[k, d] += dt * ((force[k, d] + applied[k, d]) / mass[k] + gravity[d]) + impulse[k, d] / mass[k]
            impulse[k, d] = 0.0
            x[k, d] += dt * v[k, d]
        omega[k] += (dt * (torque[k] + applied_torque[k]) + angular_impulse[k]) / inertia[k]
        angular_impulse[k] = 0.0
        angle[k] += dt * omega[k]


@numba.njit(cache=True)
def _hull(k, angle, x, kind, params, first, last, vertices, out):
    """World corners of body k's collider into ``out``; returns how many (0 for a circle)."""
    c, s = np.cos(angle[k]), np.sin(angle[k])
    if kind[k] == CIRCLE:
        return 0
    if kind[k] == 1:                  # box: corners from the half extents
        hx, hy = params[k, 3], params[k, 4]
        corners = ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
        for m in range(4):
            lx, ly = corners[m]
            out[m, 0] = x[k, 0] + c * lx - s * ly
            out[m, 1] = x[k, 1] + s * lx + c * ly
        return 4
    n = last[k] - first[k]
    for m in range(n):
        lx, ly = vertices[first[k] + m, 0], vertices[first[k] + m, 1]
        out[m, 0] = x[k, 0] + c * lx - s * ly
        out[m, 1] = x[k, 1] + s * lx + c * ly
    return n


@numba.njit(cache=True)
def wall_contacts(x, angle, v, omega, mass, inertia, kind, params, first, last, vertices,
                  restitution, friction, external, lo, hi):
    """Each body against the box's four walls: every collider point beyond a wall is a
    contact; sequential impulses (accumulated, never pulling) with restitution above
    BOUNCE_SPEED and Coulomb friction, then the deepest penetration per wall is undone.
    External bodies are left to their own engine."""
    most = 4
    for k in range(len(mass)):
        if kind[k] == 2:
            most = max(most, last[k] - first[k])
    pts = np.zeros((most, 2))
    for k in range(len(mass)):
        if external[k]:
            continue
        n = _hull(k, angle, x, kind, params, first, last, vertices, pts)
        radius = params[k, 3] if kind[k] == CIRCLE else 0.0
        if n == 0:                     # circle: its extreme point towards each wall
            n = 1
            pts[0, 0] = x[k, 0]
            pts[0, 1] = x[k, 1]
        for axis in range(2):
            for side in range(2):
                nrm = 1.0 if side == 0 else -1.0          # normal into the domain
                wall = lo[axis] if side == 0 else hi[axis]
                count = 0
                contact = np.zeros((most, 3))              # rx, ry, depth
                for m in range(n):
                    p = pts[m, axis] - nrm * radius
                    depth = (wall - p) * nrm
                    if depth > 0.0:
                        contact[count, 0] = pts[m, 0] - x[k, 0] - (nrm * radius if axis == 0 else 0.0)
                        contact[count, 1] = pts[m, 1] - x[k, 1] - (nrm * radius if axis == 1 else 0.0)
                        contact[count, 2] = depth
                        count += 1
                if count == 0:
                    continue
                _solve_wall(k, axis, nrm, contact, count, v, omega, mass, inertia,
                            restitution[k], friction[k])
                deepest = 0.0
                for c in range(count):
                    deepest = max(deepest, contact[c, 2])
                x[k, axis] += nrm * deepest


@numba.njit(cache=True)
def _solve_wall(k, axis, nrm, contact, count, v, omega, mass, inertia, e, mu):
    """Sequential impulses on body k's ``count`` contacts with one wall (normal ``nrm`` along
    ``axis``)."""
    nx = nrm if axis == 0 else 0.0
    ny = nrm if axis == 1 else 0.0
    tx, ty = -ny, nx
    target = np.zeros(count)
    for c in range(count):
        rx, ry = contact[c, 0], contact[c, 1]
        vn = (v[k, 0] - omega[k] * ry) * nx + (v[k, 1] + omega[k] * rx) * ny
        target[c] = -e * vn if vn < -BOUNCE_SPEED else 0.0
    jn = np.zeros(count)
    jt = np.zeros(count)
    for _ in range(CONTACT_ITERATIONS):
        for c in range(count):
            rx, ry = contact[c, 0], contact[c, 1]
            vx = v[k, 0] - omega[k] * ry
            vy = v[k, 1] + omega[k] * rx
            rn = rx * ny - ry * nx
            kn = 1.0 / mass[k] + rn * rn / inertia[k]
            old = jn[c]
            jn[c] = max(old + (target[c] - (vx * nx + vy * ny)) / kn, 0.0)
            dj = jn[c] - old
            rt = rx * ty - ry * tx
            kt = 1.0 / mass[k] + rt * rt / inertia[k]
            old_t = jt[c]
            jt[c] = min(max(old_t - (vx * tx + vy * ty) / kt, -mu * jn[c]), mu * jn[c])
            djt = jt[c] - old_t
            px = dj * nx + djt * tx
            py = dj * ny + djt * ty
            v[k, 0] += px / mass[k]
            v[k, 1] += py / mass[k]
            omega[k] += (rx * py - ry * px) / inertia[k]


@numba.njit(cache=True)
def body_contacts(x, v, mass, radius, restitution, external):
    """Every pair of bodies as circles of their bounding radius: overlap undone in proportion
    to the inverse masses, the approach removed (restitution: the smaller of the two). Pairs
    with an external body are its engine's to resolve."""
    for a in range(len(mass)):
        for b in range(a + 1, len(mass)):
            if external[a] or external[b]:
                continue
            dx = x[b, 0] - x[a, 0]
            dy = x[b, 1] - x[a, 1]
            d = np.sqrt(dx * dx + dy * dy)
            overlap = radius[a] + radius[b] - d
            if overlap <= 0.0 or d == 0.0:
                continue
            nx, ny = dx / d, dy / d
            wa, wb = 1.0 / mass[a], 1.0 / mass[b]
            share = overlap / (wa + wb)
            x[a, 0] -= nx * share * wa
            x[a, 1] -= ny * share * wa
            x[b, 0] += nx * share * wb
            x[b, 1] += ny * share * wb
            vn = (v[b, 0] - v[a, 0]) * nx + (v[b, 1] - v[a, 1]) * ny
            if vn < 0.0:
                e = min(restitution[a], restitution[b]) if vn < -BOUNCE_SPEED else 0.0
                j = -(1.0 + e) * vn / (wa + wb)
                v[a, 0] -= j * nx * wa
                v[a, 1] -= j * ny * wa
                v[b, 0] += j * nx * wb
                v[b, 1] += j * ny * wb
