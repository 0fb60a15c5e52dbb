"""The demo's 3D view: an orbit camera on the tank, the water drawn by demo/render3d.py.

Mouse: left-drag rotates, right-drag pans, the wheel zooms; a left-drag that starts on a
floating body grabs it, and releasing throws it (demo/grab.py). With Shift held the mouse stirs:
Shift+left-drag pushes the water in the plane facing the camera, at the depth of the water
under the pointer where the drag began (the camera's target depth where there is none);
Shift+right-drag pulls the water towards the pointer; Shift+wheel sets the stirrer's radius.
"""
import numpy as np
import pygame

from .bodies3d import draw_bodies
from .camera3d import OrbitCamera
from .render3d import HONEY, WATER, WaterRenderer3D, fluid_views, stir_point

STIRRER = (255, 255, 255)


def _shift(event):
    mods = getattr(event, "mod", None)
    if mods is None:
        mods = pygame.key.get_mods()
    return bool(mods & pygame.KMOD_SHIFT)


class View3D:
    """Camera, renderer and mouse state of the 3D view of ``app`` (a demo.app.DemoApp)."""

    def __init__(self, app):
        self.app = app
        own = app.sim.materials[0].name
        honey = "honey" in own
        self.renderer = WaterRenderer3D(colours=HONEY if honey else WATER,
                                        second=WATER if honey else HONEY)
        self.camera = OrbitCamera.fit(*app.sim.domain, app.screen.get_size())
        self.drag = None            # "rotate" | "pan" | "push" | "attract" while a button is held
        self.mouse = None
        self.stir_depth = None
        self.grab_depth = 0.0       # view depth of the held body when it was picked

    def reset(self):
        self.camera.reset()

    # --- input -------------------------------------------------------------------------
    def handle(self, event):
        """Mouse events of the 3D view; returns whether the event was used."""
        app = self.app
        size = app.screen.get_size()
        if event.type == pygame.MOUSEBUTTONDOWN and event.button in (1, 3):
            self.mouse = event.pos
            if _shift(event):
                self.drag = "push" if event.button == 1 else "attract"
                point, self.stir_depth = stir_point(self.camera, self.renderer, *event.pos, size)
                app.stir_mode = self.drag
                app.stir_at = app.stir_last = self._inside(point)
            elif event.button == 1 and app.grab.start_3d(app.sim, self.camera.eye,
                                                         self.camera.ray(*event.pos, size)):
                self.drag = "grab"
                self.grab_depth = float((app.grab.target - self.camera.eye) @ self.camera.basis()[2])
            else:
                self.drag = "rotate" if event.button == 1 else "pan"
            return True
        if event.type == pygame.MOUSEMOTION and self.drag:
            dx, dy = event.pos[0] - self.mouse[0], event.pos[1] - self.mouse[1]
            self.mouse = event.pos
            if self.drag == "rotate":
                self.camera.rotate(dx, dy)
            elif self.drag == "pan":
                self.camera.pan(dx, dy, size[1])
            elif self.drag == "grab":
                app.grab.move(self._inside(self.camera.point_at(*event.pos, size, self.grab_depth)))
            else:
                point, _ = stir_point(self.camera, self.renderer, *event.pos, size,
                                      depth=self.stir_depth)
                app.stir_at = self._inside(point)
            return True
        if event.type == pygame.MOUSEBUTTONUP and event.button in (1, 3):
            if self.drag in ("push", "attract"):
                app.stir_mode = None
                app.sim.stop_stirring()
            elif self.drag == "grab":
                app.grab.release()              # a thrown body flies on with its velocity
            self.drag = None
            return True
        if event.type == pygame.MOUSEWHEEL:
            steps = event.y or getattr(event, "x", 0)
            if _shift(event):
                app.stir_radius = min(max(app.stir_radius * 1.15 ** steps, 2 * app.sim.h), 2.0)
            else:
                self.camera.zoom(steps)
            return True
        return False

    def _inside(self, point):
        lo, hi = self.app.sim.domain
        return np.clip(point, lo, hi)

    # --- drawing -------------------------------------------------------------------------
    def draw(self, screen):
        sim = self.app.sim
        pos, vel, phase = fluid_views(sim)
        self.renderer.draw(screen, pos, vel, self.camera, sim.spacing, box=sim.domain,
                           phase=phase if len(sim.materials) > 1 else None)
        draw_bodies(screen, sim, self.camera)
        stirrer = sim.stirrer
        if stirrer is not None:
            size = screen.get_size()
            x, y, z = self.camera.project([stirrer.position], size)[0]
            if z > 0:
                radius = self.camera.focal(size[1]) * stirrer.radius / z
                pygame.draw.circle(screen, STIRRER, (x, y), max(radius, 2.0), 1)

    def hud_line(self):
        return "render ms: " + self.renderer.report()
