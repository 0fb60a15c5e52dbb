"""An orbit camera for the 3D view (demo/render3d.py): a perspective camera circling a target.

World: metres, y up. The camera looks from ``eye = target − distance · forward`` along
``forward``; ``yaw`` turns it about the vertical, ``pitch`` tilts it (positive: looking down).
A pixel (x, y) of a w × h image (y down) sees the ray ``eye + t · (a·right + b·up + forward)``
with a = (x − cx)/focal, b = (cy − y)/focal; t is then the view depth (the distance along
``forward``), which the depth buffer holds.
"""
import math

import numpy as np

PITCH_RANGE = (-0.45 * math.pi, 0.49 * math.pi)
NEAR = 0.02                     # m: nothing nearer the eye than this is drawn


class OrbitCamera:
    """Orbit camera: ``rotate`` (left-drag), ``zoom`` (wheel), ``pan`` (right-drag)."""

    def __init__(self, target, distance, yaw=-0.55, pitch=0.42, fov=40.0):
        self.target = np.array(target, np.float64)
        self.distance = float(distance)
        self.yaw, self.pitch = float(yaw), float(pitch)
        self.fov = float(fov)                     # vertical field of view, degrees
        self.home = (self.target.copy(), self.distance, self.yaw, self.pitch)

    @classmethod
    def fit(cls, lo, hi, size, yaw=-0.55, pitch=0.42, fov=40.0, fill=0.9):
        """The camera looking at the box [lo, hi] from (yaw, pitch), far enough that the box's
        bounding sphere fills ``fill`` of the narrower image axis of ``size``."""
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        centre = 0.5 * (lo + hi)
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        w, h = size
        half = math.radians(fov) / 2
        half_narrow = math.atan(math.tan(half) * min(w / h, 1.0))
        distance = radius / math.sin(half_narrow) / max(fill, 1e-3)
        return cls(centre, distance, yaw, pitch, fov)

    def reset(self):
        target, self.distance, self.yaw, self.pitch = self.home
        self.target = target.copy()

    # --- the frame -----------------------------------------------------------------------
    def basis(self):
        """(right, up, forward) unit vectors in world coordinates."""
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        forward = np.array([sy * cp, -sp, -cy * cp])
        right = np.array([cy, 0.0, sy])
        up = np.cross(right, forward)
        return right, up, forward

    @property
    def eye(self):
        return self.target - self.distance * self.basis()[2]

    def focal(self, height):
        """Focal length in pixels of an image ``height`` pixels high."""
        return 0.5 * height / math.tan(math.radians(self.fov) / 2)

    def params(self, size):
        """float64 [eye(3), right(3), up(3), forward(3), focal, cx, cy] for an image of
        ``size`` (w, h) pixels: what the numba kernels take."""
        w, h = size
        right, up, forward = self.basis()
        return np.concatenate([self.eye, right, up, forward,
                               [self.focal(h), 0.5 * w, 0.5 * h]]).astype(np.float64)

    def project(self, points, size):
        """(N, 3) world points → (N, 3): pixel x, pixel y, view depth (≤ 0 behind the eye)."""
        p = np.asarray(points, np.float64) - self.eye
        right, up, forward = self.basis()
        z = p @ forward
        f = self.focal(size[1])
        zs = np.where(np.abs(z) > 1e-9, z, 1e-9)
        return np.stack([0.5 * size[0] + f * (p @ right) / zs,
                         0.5 * size[1] - f * (p @ up) / zs, z], axis=1)

    def ray(self, x, y, size):
        """The direction through pixel (x, y) with a unit component along forward."""
        right, up, forward = self.basis()
        f = self.focal(size[1])
        return (x - 0.5 * size[0]) / f * right + (0.5 * size[1] - y) / f * up + forward

    def point_at(self, x, y, size, depth):
        """The world point at view depth ``depth`` under pixel (x, y)."""
        return self.eye + depth * self.ray(x, y, size)

    # --- moving it -----------------------------------------------------------------------
    def rotate(self, dx, dy, speed=0.008):
        """Mouse motion (pixels) → yaw and pitch (pitch clamped short of the poles)."""
        self.yaw += speed * dx
        self.pitch = min(max(self.pitch + speed * dy, PITCH_RANGE[0]), PITCH_RANGE[1])

    def zoom(self, steps):
        """Wheel steps: each moves the eye 12 % nearer (positive) or farther."""
        self.distance = min(max(self.distance * 0.88 ** steps, 0.05), 1e4)

    def pan(self, dx, dy, height):
        """Move the target with the mouse (pixels), in the plane facing the camera."""
        right, up, _ = self.basis()
        metres = self.distance / self.focal(height)
        self.target = self.target - dx * metres * right + dy * metres * up


def clip_near(a, b, eye, forward, near=NEAR):
    """The segment [a, b] cut to the half-space in front of the eye's near plane, or None."""
    za, zb = float(np.dot(a - eye, forward)), float(np.dot(b - eye, forward))
    if za < near and zb < near:
        return None
    if za < near:
        a = a + (b - a) * (near - za) / (zb - za)
    elif zb < near:
        b = b + (a - b) * (near - zb) / (za - zb)
    return a, b


def clip_polygon_near(points, eye, forward, near=NEAR):
    """Sutherland–Hodgman: the polygon (list of world points) cut to z ≥ near."""
    out = []
    n = len(points)
    for k in range(n):
        a, b = points[k], points[(k + 1) % n]
        za, zb = float(np.dot(a - eye, forward)), float(np.dot(b - eye, forward))
        if za >= near:
            out.append(a)
        if (za >= near) != (zb >= near):
            out.append(a + (b - a) * (near - za) / (zb - za))
    return out


def box_edges(lo, hi):
    """The 12 edges of the box [lo, hi] as a (12, 2, 3) array."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    corners = np.array([[(hi if (k >> d) & 1 else lo)[d] for d in range(3)] for k in range(8)])
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.array([[corners[a], corners[b]] for a, b in edges])


def floor_grid(lo, hi, step):
    """Lines across the floor (y = lo[1]) at the multiples of ``step`` metres, as an (M, 2, 3)
    array."""
    lines = []
    y = float(lo[1])
    for x in np.arange(math.floor(lo[0] / step + 1) * step, hi[0] - 1e-9, step):
        lines.append([[x, y, lo[2]], [x, y, hi[2]]])
    for z in np.arange(math.floor(lo[2] / step + 1) * step, hi[2] - 1e-9, step):
        lines.append([[lo[0], y, z], [hi[0], y, z]])
    return np.array(lines, np.float64).reshape(-1, 2, 3)
