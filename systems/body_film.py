"""Films under sinking bodies drain (docs/bodies.md, "A heavy box").

A body that sinks onto a wall squeezes the water between them out. Real water leaves at the
speed its overpressure gives it, and the body comes down onto the wall. SPH cannot resolve a
film thinner than a particle: one layer of particles at rest density, between the body's
boundary particles and the wall's, carries the body's weight indefinitely. The layer's
pressure pushes every particle away from its neighbours, not along the film, so it never
drains. Measured before this system, DFSPH's box of density 2000 rested on such a layer 0.7
spacing thick and rocked on it; PBF compressed its layer to 0.2 spacing.

So where a body denser than the water faces a wall of the domain across a gap thinner than
one spacing, each fluid particle in the gap is given at least the outflow speed of that
overpressure along the gap, away from the body's centre (Bernoulli's v = √(2Δp/ρ0), with
Δp = (m − ρ0 V)|g| over the body's footprint, 2r in 2D and πr² in 3D for its bounding radius
r). The particle leaves; the body comes to rest on the wall through its contacts. A body
lighter than the water keeps its film, so one pushed to the floor comes up again; a
kinematic body keeps it too (no weight of its own). The momentum the particles gain goes to
the wall, not to the body: the outflow is symmetric about the body's centre. Only gaps
against the domain's walls drain, not those against obstacles or between bodies.
"""
import math

import esper
import numba
import numpy as np

from systems.body_coupling import body_frame, local_distance, near_bodies, pose
from systems.core.components import Domain, Fluid, Gravity, Kernel, Material, Position, Velocity
from systems.core.stages import CONSTRAINTS
from systems.rigid_body import KINEMATIC, RigidBodies

FACING = 0.9        # cosine: the body's surface counts as facing a wall within about 26°


def outflow_speeds(bodies, rest_density, gravity):
    """Each body's film outflow speed (m/s): √(2Δp/ρ0) of its excess weight over its footprint,
    0 for bodies that float, kinematic bodies and zero gravity."""
    excess = bodies.mass - rest_density * bodies.volume
    r = bodies.radius
    footprint = 2.0 * r if bodies.dim == 2 else math.pi * r * r
    dp = np.maximum(excess, 0.0) * float(np.linalg.norm(gravity)) / footprint
    speed = np.sqrt(2.0 * dp / rest_density)
    speed[bodies.external == KINEMATIC] = 0.0
    return speed


class BodyFilmDrain(esper.Processor):
    name = "body_film_drain"
    sleeping_rows = True     # the awake rows only: those near a body (systems/sleep.py)
    stage = CONSTRAINTS
    requires = (Fluid, RigidBodies, Position, Velocity, Kernel, Material, Gravity, Domain)

    at_rest = True      # whether the bodies move is body_integrate's to say (systems/sleep.py)

    def process(self, dt):
        for _, (fluid, bodies, pos, vel, kernel, material, gravity, domain) in \
                esper.get_components(*self.requires):
            n = fluid.awake
            if bodies.count == 0 or n == 0 or dt <= 0.0:
                continue
            speed = outflow_speeds(bodies, material.rest_density, gravity.vector)
            if not np.any(speed > 0.0):
                continue
            near = np.empty(n, np.uint8)
            near_bodies(pos.data, n, bodies.position, bodies.radius, near)
            drain_films(pos.data, vel.data, n, near, domain.lo, domain.hi, kernel.spacing, speed,
                  bodies.position, pose(bodies), bodies.kind, bodies.params, bodies.first,
                  bodies.last, bodies.vertices)


@numba.njit(cache=True)
def drain_films(pos, vel, n, near, lo, hi, gap, speed, body_x, angle, kind, params, first, last,
          vertices):
    """Particle i drains where it lies between body k (speed[k] > 0) and a wall, the body's
    surface facing that wall and the two less than ``gap`` apart through it: its velocity
    along the wall, away from the body's centre, is raised to speed[k]. Serial (few
    particles are near a body), each row written by its own particle only."""
    dim = pos.shape[1]
    rot = np.zeros((3, 3))
    t = np.zeros(3)
    for i in range(n):
        if near[i] == 0:
            continue
        for k in range(len(body_x)):
            if speed[k] <= 0.0:
                continue
            x = pos[i, 0]
            y = pos[i, 1]
            z = pos[i, 2] if dim == 3 else 0.0
            body_frame(angle, k, rot)
            d, nx, ny, nz = local_distance(x, y, z, k, body_x, rot, kind, params, first, last,
                                           vertices)
            if d < 0.0 or d >= gap:
                continue
            normal = (nx, ny, nz)
            for a in range(dim):
                for side in range(2):
                    wall = pos[i, a] - lo[a] if side == 0 else hi[a] - pos[i, a]
                    # the body's outward normal points at the wall: −e_a for the low wall
                    facing = -normal[a] if side == 0 else normal[a]
                    if d + wall >= gap or facing < FACING:
                        continue
                    t[0] = x - body_x[k, 0]
                    t[1] = y - body_x[k, 1]
                    t[2] = z - body_x[k, 2] if dim == 3 else 0.0
                    t[a] = 0.0
                    norm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
                    if norm == 0.0:
                        continue
                    along = 0.0
                    for c in range(dim):
                        along += vel[i, c] * t[c] / norm
                    if along < speed[k]:
                        for c in range(dim):
                            vel[i, c] += (speed[k] - along) * t[c] / norm
