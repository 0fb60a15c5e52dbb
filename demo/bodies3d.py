"""Floating bodies in the demo's 3D view: a box as its six faces, shaded by how squarely each
faces the light and drawn far to near; a sphere as a disc. They are drawn over the water (the
water's renderer keeps no depth), so a body's submerged part shows too.
"""
import numpy as np
import pygame

from engine.bodies_3d import rotation_matrix
from systems.obstacle import BOX
from systems.rigid_body import RigidBodies

BODY, BODY_EDGE = (176, 126, 74), (84, 56, 30)
LIGHT = np.array([0.3, 0.9, 0.3]) / np.linalg.norm([0.3, 0.9, 0.3])
SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
# each face's corners (rows of SIGNS, in order round it) and its outward normal, body frame
FACES = (((0, 1, 3, 2), (-1, 0, 0)), ((4, 6, 7, 5), (1, 0, 0)), ((0, 4, 5, 1), (0, -1, 0)),
         ((2, 3, 7, 6), (0, 1, 0)), ((0, 2, 6, 4), (0, 0, -1)), ((1, 5, 7, 3), (0, 0, 1)))


def _shade(normal):
    light = 0.55 + 0.45 * abs(float(normal @ LIGHT))
    return tuple(int(c * light) for c in BODY)


def draw_bodies(screen, sim, camera):
    """Every body of the 3D ``sim`` as seen by ``camera`` (demo/camera3d.py)."""
    rigid = sim.components_of(RigidBodies)
    if rigid is None or rigid.count == 0:
        return
    size = screen.get_size()
    focal = camera.focal(size[1])
    shapes = []                       # (depth, draw) of every face and disc, drawn far to near
    for k in range(rigid.count):
        centre, rot = rigid.position[k], rotation_matrix(rigid.angle[k])
        if rigid.kind[k] == BOX:
            corners = centre + (SIGNS * rigid.params[k, 3:6]) @ rot.T
            screen_xyz = camera.project(corners, size)
            if np.any(screen_xyz[:, 2] <= 0):
                continue
            for face, normal in FACES:
                points = screen_xyz[list(face)]
                depth = float(points[:, 2].mean())
                shapes.append((depth, points[:, :2], _shade(rot @ np.asarray(normal, float))))
        else:
            x, y, z = camera.project([centre], size)[0]
            if z > 0:
                shapes.append((z, (x, y, focal * rigid.params[k, 3] / z), None))
    for _, shape, colour in sorted(shapes, key=lambda s: -s[0]):
        if colour is None:
            x, y, r = shape
            pygame.draw.circle(screen, BODY, (x, y), max(r, 2.0))
            pygame.draw.circle(screen, BODY_EDGE, (x, y), max(r, 2.0), 2)
        else:
            pygame.draw.polygon(screen, colour, shape)
            pygame.draw.polygon(screen, BODY_EDGE, shape, 1)
