"""Floating bodies in 3D: the kernels systems/rigid_body.py runs for a 3D fluid.

The same ``RigidBodies`` rows, with 3D columns: the orientation is a unit quaternion
q = (w, x, y, z) in ``angle`` (k, 4); ω, the torques and angular impulses are world vectors
(k, 3); ``inertia`` (k, 3) holds the principal moments in the body frame (a sphere's or a
box's own axes), so the world inertia is R diag(I) Rᵀ with R the rotation of q.

* ``integrate``: symplectic Euler as in 2D, v += dt (F/m + g) + J/m, x += dt v, and for the
  rotation L̇ = τ − ω × (I ω) (the gyroscopic term: a box spun about a middle axis tumbles),
  ω += I⁻¹ (dt (τ − ω × I ω) + Λ), then q += ½ dt (0, ω) ⊗ q, renormalised.
* ``wall_contacts``: a box's eight corners (a sphere: its point nearest each wall) against
  the domain's six walls, sequential impulses with restitution above the bounce speed and
  Coulomb friction along the wall's two axes, then the deepest penetration undone.
* ``world_points``: the boundary particles placed from the pose, with velocity v + ω × r.

Bodies meet each other as spheres of their bounding radius (systems/rigid_body.py's
``body_contacts``, written for both dimensions).
"""
import numba
import numpy as np

from systems.obstacle import CIRCLE


@numba.njit(inline="always", cache=True)
def rotation(q, k, out):
    """The rotation matrix of body k's quaternion into ``out`` (3, 3)."""
    w, x, y, z = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@numba.njit(inline="always", cache=True)
def world_inertia(rot, moments, vec, out, inverse):
    """out = R diag(I) Rᵀ vec (with ``inverse``: R diag(1/I) Rᵀ vec)."""
    for a in range(3):
        s = 0.0
        for d in range(3):
            s += rot[d, a] * vec[d]
        out[a] = s / moments[a] if inverse else s * moments[a]
    b0, b1, b2 = out[0], out[1], out[2]
    for d in range(3):
        out[d] = rot[d, 0] * b0 + rot[d, 1] * b1 + rot[d, 2] * b2


@numba.njit(cache=True)
def angular_kick(q, inertia, moves, momentum, omega):
    """ω += I⁻¹ ΔL for each body that ``moves`` (momentum (k, 3): its ΔL about the centre)."""
    rot = np.empty((3, 3))
    out = np.empty(3)
    for k in range(len(q)):
        if moves[k]:
            rotation(q, k, rot)
            world_inertia(rot, inertia[k], momentum[k], out, True)
            for d in range(3):
                omega[k, d] += out[d]


@numba.njit(cache=True)
def world_points(local, q, position, velocity, omega, first, last, owner_base, out, speed, owner):
    """Each body's boundary particles in the world, with their velocity v + ω × r; body k's
    owner code is owner_base − k."""
    rot = np.empty((3, 3))
    for k in range(len(position)):
        rotation(q, k, rot)
        w0, w1, w2 = omega[k, 0], omega[k, 1], omega[k, 2]
        for r in range(first[k], last[k]):
            r0 = rot[0, 0] * local[r, 0] + rot[0, 1] * local[r, 1] + rot[0, 2] * local[r, 2]
            r1 = rot[1, 0] * local[r, 0] + rot[1, 1] * local[r, 1] + rot[1, 2] * local[r, 2]
            r2 = rot[2, 0] * local[r, 0] + rot[2, 1] * local[r, 1] + rot[2, 2] * local[r, 2]
            out[r, 0] = position[k, 0] + r0
            out[r, 1] = position[k, 1] + r1
            out[r, 2] = position[k, 2] + r2
            speed[r, 0] = velocity[k, 0] + w1 * r2 - w2 * r1
            speed[r, 1] = velocity[k, 1] + w2 * r0 - w0 * r2
            speed[r, 2] = velocity[k, 2] + w0 * r1 - w1 * r0
            owner[r] = owner_base - k


@numba.njit(inline="always", cache=True)
def _advance(q, k, omega, dt):
    """q += ½ dt (0, ω) ⊗ q, renormalised."""
    w, x, y, z = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
    a, b, c = 0.5 * dt * omega[k, 0], 0.5 * dt * omega[k, 1], 0.5 * dt * omega[k, 2]
    nw = w - a * x - b * y - c * z
    nx = x + a * w + b * z - c * y
    ny = y + b * w + c * x - a * z
    nz = z + c * w + a * y - b * x
    norm = np.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    q[k, 0], q[k, 1], q[k, 2], q[k, 3] = nw / norm, nx / norm, ny / norm, nz / norm


@numba.njit(cache=True)
def integrate(x, q, v, omega, mass, inertia, force, torque, applied, applied_torque, impulse,
              angular_impulse, external, frame_impulse, frame_angular_impulse, gravity, dt,
              kinematic):
    """One substep of every body (module docstring); an external body's water impulse also
    goes to its frame impulse, a kinematic one (``external == kinematic``) only drifts, as in
    systems/rigid_body.py's 2D ``integrate``."""
    rot = np.empty((3, 3))
    spin = np.empty(3)
    turn = np.empty(3)
    for k in range(len(mass)):
        if external[k] == kinematic:
            for d in range(3):
                impulse[k, d] = 0.0
                angular_impulse[k, d] = 0.0
                x[k, d] += dt * v[k, d]
            _advance(q, k, omega, dt)
            continue
        if external[k]:
            for d in range(3):
                frame_impulse[k, d] += dt * force[k, d] + impulse[k, d]
                frame_angular_impulse[k, d] += dt * torque[k, d] + angular_impulse[k, d]
        for d in range(3):
            v[k, d] += dt * ((force[k, d] + applied[k, d]) / mass[k] + gravity[d]) + impulse[k, d] / mass[k]
            impulse[k, d] = 0.0
            x[k, d] += dt * v[k, d]
        rotation(q, k, rot)
        world_inertia(rot, inertia[k], omega[k], spin, False)          # L = I ω
        w0, w1, w2 = omega[k, 0], omega[k, 1], omega[k, 2]
        gyro = (w1 * spin[2] - w2 * spin[1], w2 * spin[0] - w0 * spin[2], w0 * spin[1] - w1 * spin[0])
        for d in range(3):
            spin[d] = dt * (torque[k, d] + applied_torque[k, d] - gyro[d]) + angular_impulse[k, d]
            angular_impulse[k, d] = 0.0
        world_inertia(rot, inertia[k], spin, turn, True)
        for d in range(3):
            omega[k, d] += turn[d]
        _advance(q, k, omega, dt)


@numba.njit(inline="always", cache=True)
def _spin_per_impulse(r, direction, rot, moments, arm, turn):
    """arm = r × direction and turn = I⁻¹ arm: the spin a unit impulse along ``direction`` at r
    gives."""
    arm[0] = r[1] * direction[2] - r[2] * direction[1]
    arm[1] = r[2] * direction[0] - r[0] * direction[2]
    arm[2] = r[0] * direction[1] - r[1] * direction[0]
    world_inertia(rot, moments, arm, turn, True)


@numba.njit(cache=True)
def _apply(k, r, direction, amount, v, omega, mass, rot, moments, arm, turn):
    """Impulse ``amount`` along ``direction`` at r from body k's centre."""
    _spin_per_impulse(r, direction, rot, moments, arm, turn)
    for d in range(3):
        v[k, d] += amount * direction[d] / mass[k]
        omega[k, d] += amount * turn[d]


@numba.njit(cache=True)
def _effective(k, r, direction, mass, rot, moments, arm, turn):
    """1 / (the inverse mass body k shows along ``direction`` at r)."""
    _spin_per_impulse(r, direction, rot, moments, arm, turn)
    return 1.0 / (1.0 / mass[k] + arm[0] * turn[0] + arm[1] * turn[1] + arm[2] * turn[2])


@numba.njit(inline="always", cache=True)
def _speed_along(k, r, direction, v, omega):
    """(v + ω × r) · direction for body k."""
    u0 = v[k, 0] + omega[k, 1] * r[2] - omega[k, 2] * r[1]
    u1 = v[k, 1] + omega[k, 2] * r[0] - omega[k, 0] * r[2]
    u2 = v[k, 2] + omega[k, 0] * r[1] - omega[k, 1] * r[0]
    return u0 * direction[0] + u1 * direction[1] + u2 * direction[2]


@numba.njit(cache=True)
def wall_contacts(x, q, v, omega, mass, inertia, kind, params, first, last, vertices,
                  restitution, friction, external, lo, hi, iterations, bounce_speed):
    """Each own body against the six walls (module docstring; 3D colliders have no vertices,
    the arguments are 2D's)."""
    rot = np.empty((3, 3))
    corners = np.empty((8, 3))
    contact = np.empty((8, 4))                      # r (3), depth
    axes = np.eye(3)
    for k in range(len(mass)):
        if external[k]:
            continue
        rotation(q, k, rot)
        radius = params[k, 3] if kind[k] == CIRCLE else 0.0
        n = 1
        corners[0, :] = 0.0
        if kind[k] != CIRCLE:
            n = 8
            for m in range(8):
                lx = params[k, 3] * (1.0 if m & 1 else -1.0)
                ly = params[k, 4] * (1.0 if m & 2 else -1.0)
                lz = params[k, 5] * (1.0 if m & 4 else -1.0)
                for d in range(3):
                    corners[m, d] = rot[d, 0] * lx + rot[d, 1] * ly + rot[d, 2] * lz
        for axis in range(3):
            for side in range(2):
                nrm = 1.0 if side == 0 else -1.0            # normal into the domain
                wall = lo[axis] if side == 0 else hi[axis]
                count = 0
                for m in range(n):
                    depth = (wall - (x[k, axis] + corners[m, axis] - nrm * radius)) * nrm
                    if depth > 0.0:
                        for d in range(3):
                            contact[count, d] = corners[m, d]
                        contact[count, axis] -= nrm * radius
                        contact[count, 3] = depth
                        count += 1
                if count == 0:
                    continue
                normal = nrm * axes[axis]
                _solve_wall(k, normal, axes[(axis + 1) % 3], axes[(axis + 2) % 3], contact,
                            count, v, omega, mass, rot, inertia[k], restitution[k], friction[k],
                            iterations, bounce_speed)
                deepest = 0.0
                for c in range(count):
                    deepest = max(deepest, contact[c, 3])
                x[k, axis] += nrm * deepest


@numba.njit(cache=True)
def _solve_wall(k, normal, t1, t2, contact, count, v, omega, mass, rot, moments, e, mu,
                iterations, bounce_speed):
    """Sequential impulses on body k's ``count`` contacts with one wall."""
    target = np.zeros(count)
    for c in range(count):
        vn = _speed_along(k, contact[c, :3], normal, v, omega)
        target[c] = -e * vn if vn < -bounce_speed else 0.0
    jn = np.zeros(count)
    j1 = np.zeros(count)
    j2 = np.zeros(count)
    arm = np.empty(3)
    turn = np.empty(3)
    for _ in range(iterations):
        for c in range(count):
            r = contact[c, :3]
            old = jn[c]
            jn[c] = max(old + (target[c] - _speed_along(k, r, normal, v, omega))
                        * _effective(k, r, normal, mass, rot, moments, arm, turn), 0.0)
            _apply(k, r, normal, jn[c] - old, v, omega, mass, rot, moments, arm, turn)
            _friction(k, r, t1, j1, c, mu * jn[c], v, omega, mass, rot, moments, arm, turn)
            _friction(k, r, t2, j2, c, mu * jn[c], v, omega, mass, rot, moments, arm, turn)


@numba.njit(inline="always", cache=True)
def _friction(k, r, t, acc, c, limit, v, omega, mass, rot, moments, arm, turn):
    """Coulomb friction along the wall's axis t: the accumulated impulse within ±limit."""
    old = acc[c]
    change = _speed_along(k, r, t, v, omega) * _effective(k, r, t, mass, rot, moments, arm, turn)
    acc[c] = min(max(old - change, -limit), limit)
    _apply(k, r, t, acc[c] - old, v, omega, mass, rot, moments, arm, turn)
