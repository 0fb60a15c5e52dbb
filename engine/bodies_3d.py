"""Floating bodies in 3D, the game's side (engine/bodies.py calls these for a 3D simulation):
spheres and boxes, oriented by a unit quaternion (w, x, y, z), y up.

The boundary particles are sampled in the body's own frame, on a lattice of the fluid's
spacing whose sites sit half a spacing inside each face of an aligned box (a box's layers
then lie as the fluid's rest lattice lies against a wall), to depth h, with the walls'
Akinci volume. ``submerged_fraction`` samples the body's volume on a grid
(``VOLUME_SAMPLES`` cells per axis, each counting the share of its height below the surface)
against a plane through the water surface beside it.
"""
import math

import numpy as np

from systems.core import checks
from systems.obstacle import BOX, CIRCLE, Obstacles, signed_distances
from systems.rigid_body_3d import rotation

SHAPES = {"sphere": CIRCLE, "box": BOX}
VOLUME_SAMPLES = 40      # per axis


def quaternion(orientation) -> np.ndarray:
    """A checked orientation, normalised; None is no rotation."""
    if orientation is None:
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = checks.vector("orientation", orientation, 4)
    norm = float(np.sqrt(q @ q))
    if norm < 1e-12:
        raise ValueError("orientation must be a quaternion (w, x, y, z) of non-zero length")
    return q / norm


def rotation_matrix(q) -> np.ndarray:
    """The rotation of the unit quaternion ``q`` (w, x, y, z): the kernels' own."""
    out = np.empty((3, 3))
    rotation(np.asarray(q, np.float64).reshape(1, 4), 0, out)
    return out


def shape(name, size, radius):
    """(kind, params (7,), volume, principal moments per unit mass, bounding radius,
    body-frame corners for the wall check) of a checked 3D shape."""
    checks.choice("shape", name, SHAPES)
    params = np.zeros(7)
    if name == "sphere":
        r = checks.number("radius", radius, positive=True)
        params[3] = r
        corners = r * np.vstack([np.eye(3), -np.eye(3)])
        return CIRCLE, params, 4.0 / 3.0 * math.pi * r ** 3, np.full(3, 0.4 * r * r), r, corners
    extent = checks.vector("size", size, 3)
    if np.any(extent <= 0):
        raise ValueError(f"size must be > 0 on every axis, got {extent.tolist()}")
    half = 0.5 * extent
    params[:3], params[3:6] = -half, half
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    a, b, c = extent
    moments = np.array([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0
    return BOX, params, float(np.prod(extent)), moments, float(np.sqrt(half @ half)), corners


def local_collider(kind, params) -> Obstacles:
    """The collider at the origin of its own frame, for the distance kernels."""
    one = Obstacles()
    one.add(kind, params[:6] if kind == BOX else [0.0, 0.0, 0.0, params[3]])
    return one


def distances(points, one) -> np.ndarray:
    out = np.empty(len(points))
    signed_distances(np.ascontiguousarray(points, np.float64), len(points), one.kinds,
                     one.params, one.first, one.last, one.vertices, out)
    return out


def boundary_sites(sim, kind, params, reach):
    """(body-frame sites, their signed depth): the body-frame lattice (module docstring)
    over the bounding cube of ``reach``."""
    s = sim.spacing
    if kind == BOX:
        axes = [np.arange(-params[3 + d] + 0.5 * s - sim.h - s, params[3 + d] + sim.h + s, s)
                for d in range(3)]
    else:
        j = np.arange(-int(reach / s) - 1, int(reach / s) + 1) + 0.5
        axes = [j * s] * 3
    sites = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    return sites, distances(sites, local_collider(kind, params))


def add_body(sim, name, size, radius, density, mass, position, orientation, velocity,
             angular_velocity, inertia, restitution, friction, drag, external):
    """Check a 3D body and return its row for ``RigidBodies.append``, its body-frame
    boundary sites and a test of which points lie inside it (engine/bodies.py adds it)."""
    kind, params, volume, gyration, bound, corners = shape(name, size, radius)
    if (density is None) == (mass is None):
        raise ValueError("give the body's density or its mass (one of them)")
    if mass is None:
        mass = checks.number("density", density, positive=True) * volume
    mass = checks.number("mass", mass, positive=True)
    if inertia is None:
        moments = mass * gyration
    else:
        moments = checks.vector("inertia", inertia, 3)
        if np.any(moments <= 0):
            raise ValueError(f"inertia must be 3 principal moments > 0, got {moments.tolist()}")
    centre = checks.vector("position", position, 3)
    q = quaternion(orientation)
    vel = np.zeros(3) if velocity is None else checks.vector("velocity", velocity, 3)
    omega = (np.zeros(3) if angular_velocity is None
             else checks.vector("angular_velocity", angular_velocity, 3))
    rot = rotation_matrix(q)
    world = centre + corners @ rot.T
    lo, hi = sim.domain
    arg = "radius" if name == "sphere" else "size"
    if np.any(world.max(axis=0) - world.min(axis=0) >= hi - lo):
        raise ValueError(f"{arg}: the body is larger than the domain")
    if np.any(world < lo) or np.any(world > hi):
        raise ValueError(f"position: the body at {centre.tolist()} overlaps a wall of the domain")
    sites, depth = boundary_sites(sim, kind, params, bound)
    if not depth.min() <= -0.5 * sim.h + 0.5 * sim.spacing:
        raise ValueError(f"{arg}: the body is thinner than the kernel radius h = {sim.h:g} m")
    local = sites[(depth <= 0.0) & (depth >= -sim.h)]
    one = local_collider(kind, params)
    row = dict(kind=kind, params=params, position=centre, angle=q, velocity=vel, omega=omega,
               mass=mass, inertia=moments, volume=volume, radius=bound,
               restitution=restitution, friction=friction, drag=drag, force=np.zeros(3),
               torque=np.zeros(3), fluid_force=np.zeros(3), fluid_torque=np.zeros(3),
               applied_force=np.zeros(3), applied_torque=np.zeros(3), impulse=np.zeros(3),
               angular_impulse=np.zeros(3), external=int(external),
               frame_impulse=np.zeros(3), frame_angular_impulse=np.zeros(3))
    return row, np.ascontiguousarray(local), lambda x: distances((x - centre) @ rot, one) < 0.0


def submerged_fraction(sim, rigid, k) -> float:
    """Share of body k's volume below the plane through the water surface read a kernel
    radius plus a spacing beyond its bounding sphere on either side along x and along z (no
    water there reads as the floor)."""
    centre = rigid.position[k]
    rot = rotation_matrix(rigid.angle[k])
    lo, hi = sim.domain
    reach = rigid.radius[k] + sim.h + sim.spacing
    edge = 0.5 * sim.spacing
    xl, xr = max(centre[0] - reach, lo[0] + edge), min(centre[0] + reach, hi[0] - edge)
    zl, zr = max(centre[2] - reach, lo[2] + edge), min(centre[2] + reach, hi[2] - edge)
    columns = np.array([[xl, centre[2]], [xr, centre[2]], [centre[0], zl], [centre[0], zr]])
    heights = np.asarray(sim.surface_height(columns), float)
    heights = np.where(np.isnan(heights), float(lo[1]), heights)
    slope_x = (heights[1] - heights[0]) / (xr - xl) if xr > xl else 0.0
    slope_z = (heights[3] - heights[2]) / (zr - zl) if zr > zl else 0.0
    level = 0.5 * (heights[0] + slope_x * (centre[0] - xl) + heights[2] + slope_z * (centre[2] - zl))
    params = rigid.params[k]
    half = params[3:6] if rigid.kind[k] == BOX else np.full(3, params[3])
    t = (np.arange(VOLUME_SAMPLES) + 0.5) / VOLUME_SAMPLES * 2.0 - 1.0
    grid = np.stack([g.ravel() for g in np.meshgrid(t * half[0], t * half[1], t * half[2],
                                                    indexing="ij")], axis=1)
    if rigid.kind[k] == CIRCLE:
        grid = grid[np.einsum("ij,ij->i", grid, grid) < params[3] ** 2]
    world = centre + grid @ rot.T
    surface = level + slope_x * (world[:, 0] - centre[0]) + slope_z * (world[:, 2] - centre[2])
    # each sample stands for a cell: the share of its height below the surface, so that a
    # level cut through an upright box reads exactly (not in steps of 1/VOLUME_SAMPLES)
    height = float(np.abs(rot[1]) @ (2.0 * half / VOLUME_SAMPLES))
    return float(np.mean(np.clip(0.5 + (surface - world[:, 1]) / height, 0.0, 1.0)))
