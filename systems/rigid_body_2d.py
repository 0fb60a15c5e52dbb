"""Floating bodies in 2D: the kernels systems/rigid_body.py runs for a 2D fluid (pose: centre
and angle θ, CCW; ω and the torques scalars; the inertia a moment about the centre).

* ``integrate``: symplectic Euler, v += dt (F/m + g) + J/m, ω += (dt τ + L)/I, x += dt v,
  θ += dt ω.
* ``wall_contacts``: the collider's vertices (a circle: its point nearest each wall) against
  the four walls, sequential impulses with restitution above the bounce speed and Coulomb
  friction, then the deepest penetration per wall undone.
* ``world_points``: the boundary particles placed from the pose, with velocity v + ω × r.

systems/rigid_body_3d.py has the same three with the same arguments.
"""
import numba
import numpy as np

from systems.obstacle import CIRCLE


@numba.njit(cache=True)
def world_points(local, angle, position, velocity, omega, first, last, owner_base, out, speed,
                 owner):
    """Each body's boundary particles in the world, with their velocity v + ω × r; body k's
    owner code is owner_base − k."""
    for k in range(len(position)):
        c, s = np.cos(angle[k]), np.sin(angle[k])
        for r in range(first[k], last[k]):
            rx = c * local[r, 0] - s * local[r, 1]
            ry = s * local[r, 0] + c * local[r, 1]
            out[r, 0] = position[k, 0] + rx
            out[r, 1] = position[k, 1] + ry
            speed[r, 0] = velocity[k, 0] - omega[k] * ry
            speed[r, 1] = velocity[k, 1] + omega[k] * rx
            owner[r] = owner_base - k


@numba.njit(cache=True)
def integrate(x, angle, v, omega, mass, inertia, force, torque, applied, applied_torque,
              impulse, angular_impulse, external, frame_impulse, frame_angular_impulse, gravity,
              dt, kinematic):
    """v += dt (F/m + g) + J/m, ω += dt τ/I + L/I, then x += dt v, θ += dt ω; the impulses are
    spent. An external body's engine integrates it (engine/pymunk_bridge.py): the water's
    dt F and dt τ also go to its frame impulse, for that engine, and the step here is only
    where the body goes until the engine's pose replaces it — the same step the engine
    takes with that impulse, so the boundary is where the engine will put the body."""
    for k in range(len(mass)):
        if external[k] == kinematic:          # moved by its engine at its velocity, no more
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
                  restitution, friction, external, lo, hi, iterations, bounce_speed):
    """Each body against the box's four walls: every collider point beyond a wall is a
    contact; sequential impulses (accumulated, never pulling) with restitution above
    the bounce speed and Coulomb friction, then the deepest penetration per wall is undone.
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
                            restitution[k], friction[k], iterations, bounce_speed)
                deepest = 0.0
                for c in range(count):
                    deepest = max(deepest, contact[c, 2])
                x[k, axis] += nrm * deepest


@numba.njit(cache=True)
def _solve_wall(k, axis, nrm, contact, count, v, omega, mass, inertia, e, mu, iterations,
                bounce_speed):
    """Sequential impulses on body k's ``count`` contacts with one wall (normal ``nrm`` along
    ``axis``)."""
    nx = nrm if axis == 0 else 0.0
    ny = nrm if axis == 1 else 0.0
    tx, ty = -ny, nx
    target = np.zeros(count)
    for c in range(count):
        rx, ry = contact[c, 0], contact[c, 1]
        vn = (v[k, 0] - omega[k] * ry) * nx + (v[k, 1] + omega[k] * rx) * ny
        target[c] = -e * vn if vn < -bounce_speed else 0.0
    jn = np.zeros(count)
    jt = np.zeros(count)
    for _ in range(iterations):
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
