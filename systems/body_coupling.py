"""Two-way coupling of floating bodies (systems/rigid_body.py) and the water.

Everything the water feels from a body's boundary particles is given back to the body, equal
and opposite. The kernels run serially over the fluid particles in row order, adding each
pair's share into one row per body, (fx, fy, τ) in 2D and (fx, fy, fz, τx, τy, τz) in 3D (the
torque about the centre of mass, from r = x_b − X_k): a fixed order, so the sums do not
depend on the thread count, and only the few particles near a body do any work (measured
in the 20k game pool with 10 crates: a parallel gather into per-particle rows cost 2.6 ms a
frame, mostly zeroing those rows).

* ``BodyDrag`` (FORCES): the boundary's viscous friction, aᵢ += (μ_k/ρᵢ) Σ_b V_b (v_b − vᵢ)
  ∇²W(rᵢ_b) with v_b = V_k + ω_k × r_b the body's own velocity there and μ_k the body's
  ``drag`` (default: the fluid's viscosity), the body getting −mᵢ aᵢ. For DFSPH it also gives
  the body the reaction to its divergence solve's wall term (κ summed over that solve).
* ``BodyReaction`` (systems/body_reaction.py): the pressure's reaction.
  WCSPH and DFSPH push a fluid particle off a boundary particle with
  −ρ0 V_b (pᵢ/ρᵢ²) ∇W(xᵢ − x_b) (Akinci et al. 2012; DFSPH's pᵢ = κᵢ ρᵢ summed over its
  iterations, the warm start included), so the body feels +mᵢ ρ0 V_b (pᵢ/ρᵢ²) ∇W. PBF moves
  particles instead: the body's force is the momentum its boundary corrections give the fluid,
  −Σᵢ mᵢ Δxᵢ⁽ᵇ⁾/dt² with Δxᵢ⁽ᵇ⁾ = λᵢ Σ_b V_b ∇W (λ summed over the iterations, the gradient
  taken at the corrected x*).
* ``BodyPushOut`` (CONSTRAINTS, after the body moved): the obstacles' push-out, in the body's
  frame and relative to its surface velocity — a particle found inside is put back on the
  segment it entered by (bisection), and loses its inward velocity relative to the body; the
  momentum it loses goes to the body as an impulse.
"""
import math

import esper
import numba
import numpy as np

from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, Density,
                                     Fluid, Kernel, Mass, Material, Position, Velocity)
from systems.core.grid import neighbour
from systems.core.query import cell_volume_per_rest_volume
from systems.core.kernels import COINCIDENT, FASTMATH, separation, spiky_grad_factor, viscosity_laplacian
from systems.core.stages import CONSTRAINTS, FORCES
from systems.core.parallel import parallel_kernel
from systems.dfsph import DFSPH
from systems.obstacle import shape_distance
from systems.rigid_body import BODY_OWNER, EXTERNAL, KINEMATIC, RigidBodies
from systems.rigid_body_3d import angular_kick, rotation

COUPLED = (Fluid, RigidBodies, Position, Velocity, Mass, Density, Kernel, Material,
            BoundaryParticles, BoundaryNeighbours)


def per_body(bodies):
    """One row per body for the kernels to add into: (fx, fy, τ), in 3D (f, τ) of 3 each."""
    return np.zeros((bodies.count, 3 if bodies.dim == 2 else 6))


def spin(bodies):
    """The angular velocities as rows, (k, 1) in 2D and (k, 3) in 3D, for the kernels."""
    return bodies.omega.reshape(bodies.count, -1)


def pose(bodies):
    """The orientations as rows, (k, 1) angles in 2D and (k, 4) quaternions in 3D."""
    return bodies.angle.reshape(bodies.count, -1)


def water_mass_scale(kernel) -> float:
    """ρ0 spacing^dim / m: the water one particle stands for over its SPH mass m = ρ0/ΣW
    (systems/core/lattice.py; 1.27 in 2D at h = 2 spacings). The SPH sums only ever see m
    times a kernel, so m may be in any unit; a body is not in those sums, and meets the water
    in kg: a particle pushes it with the momentum of the water it stands for. (With m itself
    a body of density 500 floated 0.62 submerged: the water it displaced weighed 0.79 ρ0.)"""
    return cell_volume_per_rest_volume(kernel.spacing, kernel.h, kernel.dim, kernel.density_code)


def give(bodies, total, kernel):
    """Add the rows ``total`` (``per_body``; in the SPH mass's units) to each body's force
    and torque, in kg (``water_mass_scale``)."""
    scale = water_mass_scale(kernel)
    dim = bodies.dim
    bodies.force += scale * total[:, :dim]
    bodies.torque += scale * total[:, dim:].reshape(bodies.torque.shape)


class BodyDrag(esper.Processor):
    name = "body_drag"
    sleeping_rows = True     # the awake rows only: those near a body (systems/sleep.py)
    stage = FORCES
    requires = COUPLED + (Acceleration,)

    def process(self, dt):
        for ent, (fluid, bodies, pos, vel, mass, rho, kernel, material, boundary, bnbrs,
                  acc) in esper.get_components(*self.requires):
            n = fluid.awake
            if bodies.count == 0 or n == 0:
                continue
            out = per_body(bodies)
            if np.any(bodies.drag > 0.0):
                drag(pos.data, vel.data, mass.data, rho.data, n, bnbrs.index, bnbrs.count,
                     boundary.position, boundary.volume, boundary.owner, bodies.position,
                     bodies.velocity, spin(bodies), bodies.drag, kernel.h,
                     kernel.viscosity_laplacian, acc.data, out)
            dfsph = esper.try_component(ent, DFSPH)
            if dfsph is not None and dt > 0.0:     # the divergence solve just ran: its κ sum
                coef = (mass.data[:n] * material.rest_density * dfsph.kappa_sum[:n]
                        / rho.data[:n]).astype(np.float64)
                reaction(pos.data, n, coef, bnbrs.index, bnbrs.count, boundary.position,
                         boundary.volume, boundary.owner, bodies.position, kernel.h,
                         kernel.spiky_grad, out)
            give(bodies, out, kernel)


class BodyPushOut(esper.Processor):
    name = "body_push_out"
    sleeping_rows = True     # the awake rows only: those near a body (systems/sleep.py)
    stage = CONSTRAINTS
    requires = (Fluid, RigidBodies, Position, Velocity, Mass, Kernel)

    at_rest = True      # whether the bodies move is body_integrate's to say (systems/sleep.py)

    def process(self, dt):
        for _, (fluid, bodies, pos, vel, mass, kernel) in esper.get_components(*self.requires):
            n = fluid.awake
            if bodies.count == 0 or n == 0 or dt <= 0.0:
                continue
            total = per_body(bodies)
            near = np.empty(n, np.uint8)
            near_bodies(pos.data, n, bodies.position, bodies.radius, near)
            push_out(pos.data, vel.data, mass.data, n, near, dt, bodies.position, pose(bodies),
                     bodies.velocity, spin(bodies), bodies.radius, bodies.kind, bodies.params,
                     bodies.first, bodies.last, bodies.vertices, total)
            total *= water_mass_scale(kernel)
            # the momentum the particles lost goes to the body at once (it has moved already);
            # an external body's engine gets it with the frame's impulse too
            d = bodies.dim
            moves = bodies.external != KINEMATIC
            bodies.velocity[moves] += total[moves, :d] / bodies.mass[moves, None]
            if d == 2:
                bodies.omega[moves] += total[moves, 2] / bodies.inertia[moves]
            else:
                angular_kick(bodies.angle, bodies.inertia, moves, total[:, 3:].copy(),
                             bodies.omega)
            external = bodies.external == EXTERNAL
            bodies.frame_impulse[external] += total[external, :d]
            bodies.frame_angular_impulse[external] += total[external, d:].reshape(
                bodies.frame_angular_impulse[external].shape)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_push(out, k, rx, ry, fx, fy):
    """Body k's row += the force (fx, fy) at r = (rx, ry) from its centre, and its torque."""
    out[k, 0] += fx
    out[k, 1] += fy
    out[k, 2] += rx * fy - ry * fx


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_push_3d(out, k, rx, ry, rz, fx, fy, fz):
    """``add_push`` in 3D: body k's row += (f, r × f)."""
    out[k, 0] += fx
    out[k, 1] += fy
    out[k, 2] += fz
    out[k, 3] += ry * fz - rz * fy
    out[k, 4] += rz * fx - rx * fz
    out[k, 5] += rx * fy - ry * fx


@numba.njit(fastmath=FASTMATH, cache=True)
def reaction(x, n, coef, b_index, b_count, b_pos, b_volume, b_owner, body_x, h, c_grad, out):
    """out[k] += Σᵢ coefᵢ Σ_{b of body k} V_b ∇W(xᵢ − x_b) and its torque about body k's
    centre (the gradient of the WCSPH wall term: r clamped at COINCIDENT·h), serially."""
    r_min = COINCIDENT * h
    for i in range(n):
        ci = coef[i]
        if ci == 0.0:
            continue
        for m in range(b_count[i]):
            b = neighbour(b_index, i, m)
            k = BODY_OWNER - b_owner[b]
            if k < 0:
                continue
            dx, dy, dz, r2 = separation(x, i, b_pos, b)
            g = ci * b_volume[b] * spiky_grad_factor(max(math.sqrt(r2), r_min), h, c_grad)
            fx = g * dx
            fy = g * dy
            if x.shape[1] == 2:
                add_push(out, k, b_pos[b, 0] - body_x[k, 0], b_pos[b, 1] - body_x[k, 1], fx, fy)
            else:
                add_push_3d(out, k, b_pos[b, 0] - body_x[k, 0], b_pos[b, 1] - body_x[k, 1],
                            b_pos[b, 2] - body_x[k, 2], fx, fy, g * dz)


@numba.njit(fastmath=FASTMATH, cache=True)
def drag(pos, vel, mass, rho, n, b_index, b_count, b_pos, b_volume, b_owner, body_x, body_v,
         body_w, mu, h, c_lap, acc, out):
    """Viscous friction between each fluid particle and the bodies' boundary particles (module
    docstring): into aᵢ, and −mᵢ aᵢ into out[k], serially (body_w: ``spin``)."""
    for i in range(n):
        for m in range(b_count[i]):
            b = neighbour(b_index, i, m)
            k = BODY_OWNER - b_owner[b]
            if k < 0 or mu[k] <= 0.0:
                continue
            _, _, _, r2 = separation(pos, i, b_pos, b)
            rx = b_pos[b, 0] - body_x[k, 0]
            ry = b_pos[b, 1] - body_x[k, 1]
            w = mu[k] / rho[i] * b_volume[b] * viscosity_laplacian(math.sqrt(r2), h, c_lap)
            if pos.shape[1] == 2:
                ax = w * (body_v[k, 0] - body_w[k, 0] * ry - vel[i, 0])
                ay = w * (body_v[k, 1] + body_w[k, 0] * rx - vel[i, 1])
                acc[i, 0] += ax
                acc[i, 1] += ay
                fx = -mass[i] * ax
                fy = -mass[i] * ay
                add_push(out, k, rx, ry, fx, fy)
                continue
            rz = b_pos[b, 2] - body_x[k, 2]
            ux, uy, uz = _surface_velocity(k, body_v, body_w, rx, ry, rz)
            ax = w * (ux - vel[i, 0])
            ay = w * (uy - vel[i, 1])
            az = w * (uz - vel[i, 2])
            acc[i, 0] += ax
            acc[i, 1] += ay
            acc[i, 2] += az
            add_push_3d(out, k, rx, ry, rz, -mass[i] * ax, -mass[i] * ay, -mass[i] * az)


@numba.njit(inline="always", cache=True)
def _surface_velocity(k, body_v, body_w, rx, ry, rz):
    """v + ω × r of body k at r (body_w: ``spin``; 2D: rz and the z component 0)."""
    if body_v.shape[1] == 2:
        return body_v[k, 0] - body_w[k, 0] * ry, body_v[k, 1] + body_w[k, 0] * rx, 0.0
    return (body_v[k, 0] + body_w[k, 1] * rz - body_w[k, 2] * ry,
            body_v[k, 1] + body_w[k, 2] * rx - body_w[k, 0] * rz,
            body_v[k, 2] + body_w[k, 0] * ry - body_w[k, 1] * rx)


@numba.njit(inline="always", cache=True)
def body_frame(angle, k, rot):
    """Body k's rotation into ``rot`` (3, 3): from its angle in 2D, its quaternion in 3D."""
    if angle.shape[1] == 1:
        c, s = np.cos(angle[k, 0]), np.sin(angle[k, 0])
        rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = c, -s, s, c
    else:
        rotation(angle, k, rot)


@numba.njit(inline="always", cache=True)
def local_distance(x, y, z, k, body_x, rot, kind, params, first, last, vertices):
    """Signed distance and world normal of (x, y, z) to body k (rotation ``rot``; 2D: z = 0)."""
    dx = x - body_x[k, 0]
    dy = y - body_x[k, 1]
    if body_x.shape[1] == 2:
        lx = rot[0, 0] * dx + rot[1, 0] * dy
        ly = rot[0, 1] * dx + rot[1, 1] * dy
        d, nx, ny, _ = shape_distance(lx, ly, 0.0, 2, kind[k], params[k], first[k], last[k],
                                      vertices)
        return d, rot[0, 0] * nx + rot[0, 1] * ny, rot[1, 0] * nx + rot[1, 1] * ny, 0.0
    dz = z - body_x[k, 2]
    lx = rot[0, 0] * dx + rot[1, 0] * dy + rot[2, 0] * dz
    ly = rot[0, 1] * dx + rot[1, 1] * dy + rot[2, 1] * dz
    lz = rot[0, 2] * dx + rot[1, 2] * dy + rot[2, 2] * dz
    d, nx, ny, nz = shape_distance(lx, ly, lz, 3, kind[k], params[k], first[k], last[k], vertices)
    return (d, rot[0, 0] * nx + rot[0, 1] * ny + rot[0, 2] * nz,
            rot[1, 0] * nx + rot[1, 1] * ny + rot[1, 2] * nz,
            rot[2, 0] * nx + rot[2, 1] * ny + rot[2, 2] * nz)


@parallel_kernel()
def near_bodies(pos, n, body_x, radius, near):
    """nearᵢ = 1 where particle i is within some body's bounding circle or sphere (the only
    ones ``push_out`` must look at), in parallel."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        flag = 0
        for k in range(len(body_x)):
            ex = pos[i, 0] - body_x[k, 0]
            ey = pos[i, 1] - body_x[k, 1]
            e2 = ex * ex + ey * ey
            if dim == 3:
                ez = pos[i, 2] - body_x[k, 2]
                e2 += ez * ez
            if e2 < radius[k] * radius[k]:
                flag = 1
                break
        near[i] = flag


@numba.njit(cache=True)
def push_out(pos, vel, mass, n, near, dt, body_x, angle, body_v, body_w, radius, kind, params, first,
             last, vertices, out):
    """Each particle inside a body goes back where it entered, found by bisection on the
    segment from where it was relative to the body (x − dt (v − v_surface)) to where it is, or
    to the nearest face if it was inside already; its inward velocity relative to the surface
    is removed and −mᵢ Δvᵢ added to the body's out[k] (serially: few particles are inside).
    angle, body_w: ``pose`` and ``spin``."""
    dim = pos.shape[1]
    rot = np.zeros((3, 3))
    for i in range(n):
        if near[i] == 0:
            continue
        for k in range(len(body_x)):
            x = pos[i, 0]
            y = pos[i, 1]
            z = pos[i, 2] if dim == 3 else 0.0
            ex = x - body_x[k, 0]
            ey = y - body_x[k, 1]
            ez = z - body_x[k, 2] if dim == 3 else 0.0
            if ex * ex + ey * ey + ez * ez >= radius[k] * radius[k]:
                continue
            body_frame(angle, k, rot)
            d, nx, ny, nz = local_distance(x, y, z, k, body_x, rot, kind, params, first, last,
                                           vertices)
            if d >= 0.0:
                continue
            ux, uy, uz = _surface_velocity(k, body_v, body_w, ex, ey, ez)
            ox = x - dt * (vel[i, 0] - ux)
            oy = y - dt * (vel[i, 1] - uy)
            oz = z - dt * (vel[i, 2] - uz) if dim == 3 else 0.0
            d0, mx, my, mz = local_distance(ox, oy, oz, k, body_x, rot, kind, params, first,
                                            last, vertices)
            if d0 >= 0.0:
                outside, inside = 0.0, 1.0
                for _ in range(30):
                    t = 0.5 * (outside + inside)
                    dt_, mx, my, mz = local_distance(ox + t * (x - ox), oy + t * (y - oy),
                                                     oz + t * (z - oz), k, body_x, rot, kind,
                                                     params, first, last, vertices)
                    if dt_ >= 0.0:
                        outside = t
                    else:
                        inside = t
                nx, ny, nz = mx, my, mz
                x = ox + outside * (x - ox)
                y = oy + outside * (y - oy)
                z = oz + outside * (z - oz)
            else:
                x = x - d * nx
                y = y - d * ny
                z = z - d * nz
            pos[i, 0] = x
            pos[i, 1] = y
            ex = x - body_x[k, 0]
            ey = y - body_x[k, 1]
            if dim == 3:
                pos[i, 2] = z
                ez = z - body_x[k, 2]
            ux, uy, uz = _surface_velocity(k, body_v, body_w, ex, ey, ez)
            vn = (vel[i, 0] - ux) * nx + (vel[i, 1] - uy) * ny
            if dim == 3:
                vn += (vel[i, 2] - uz) * nz
            if vn < 0.0:
                dvx = -vn * nx
                dvy = -vn * ny
                vel[i, 0] += dvx
                vel[i, 1] += dvy
                fx = -mass[i] * dvx
                fy = -mass[i] * dvy
                if dim == 2:
                    add_push(out, k, ex, ey, fx, fy)
                else:
                    dvz = -vn * nz
                    vel[i, 2] += dvz
                    add_push_3d(out, k, ex, ey, ez, fx, fy, -mass[i] * dvz)
