"""The pygame demo: water you can stir with the mouse.

    python -m demo                         # a window on the default scene
    python -m demo --headless --scene dam_break --frames 120 --screenshot out.png

Controls: left-drag pushes the water along the drag, right-drag attracts it, the wheel changes
the stirrer's radius; number keys switch scenes, space pauses, R resets, H toggles the HUD,
Esc quits. The stirrer is an ECS entity (systems.core.components.Stirrer, systems/stir.py) that
exists only while a mouse button is down.
"""
import time

import numpy as np
import pygame

from engine import scenes
from systems.stir_sweep import StirPath  # noqa: F401  (the --stir path; demo.app.StirPath)

from .render import HONEY, Camera, MetaballRenderer

FRAME_DT = 1.0 / 60.0
BACKGROUND = (18, 20, 26)
WALLS = (92, 98, 112)
HUD_HEIGHT = 44
HUD_TEXT = (205, 212, 224)

# (label, scene name, overrides): what the number keys load. Sized to play interactively on a
# 2-core machine with WCSPH; override with --particles or --spacing.
DEMO_SCENES = [
    ("dam break", "dam_break", dict(spacing=0.04, max_substeps=150)),
    ("game pool (fast preset, a scripted stirrer)", "pool", dict(particles=4000)),
    ("honey and water: two materials in one body", "honey_water", {}),
    ("3D dam break (side view)", "dam_break", dict(dim=3, spacing=0.08, tank_depth=0.32,
                                                   max_substeps=150)),
    ("fountain: emitter into a drain", "fountain", {}),       # engine/scene_files/*.toml
    ("honey, 1e4 Pa·s (implicit viscosity)", "honey", {}),
    ("tilted tank (turning gravity)", "tilt", {}),
    ("obstacles the water flows around", "obstacles", {}),
    ("wave maker (a moving paddle, a beach)", "wave_maker", {}),
    ("a weightless drop with surface tension (a square pulls itself round)", "drop", {}),
]


def demo_scene(name):
    """Index into DEMO_SCENES of the first entry built from scene ``name``; a scene file's
    path or a scene not in the list is appended as an entry of its own."""
    for k, (_, scene, _) in enumerate(DEMO_SCENES):
        if scene == name:
            return k
    if name not in scenes.names() and not str(name).endswith(".toml"):
        raise ValueError(f"unknown scene {name!r}; known: {scenes.names()} or a .toml file")
    DEMO_SCENES.append((str(name), name, {}))
    return len(DEMO_SCENES) - 1


class DemoApp:
    """Owns the window, the simulation of the current scene, the renderer and the stirrer."""

    def __init__(self, scene=0, size=(1280, 720), overrides=None, stir_path=None):
        pygame.display.init()          # no mixer: the demo makes no sound
        pygame.font.init()
        pygame.display.set_caption("Flot — stir the water")
        self.screen = pygame.display.set_mode(size, pygame.RESIZABLE)
        self.renderer = MetaballRenderer()
        self.second_renderer = MetaballRenderer(colours=HONEY)
        self.font = pygame.font.Font(None, 20)
        self.overrides = dict(overrides or {})
        self.stir_path = stir_path
        self.paused = False
        self.show_hud = True
        self.running = True
        self.stir_radius = 0.25
        self.stir_mode = None          # "push" | "attract" while a button is held
        self.stir_at = self.stir_last = None
        self.frame_ms = []
        self.load(scene)

    # --- scenes ------------------------------------------------------------------------------
    def load(self, index):
        if not 0 <= index < len(DEMO_SCENES):
            return
        self.scene_index = index
        label, name, options = DEMO_SCENES[index]
        options = dict(options, **self.overrides)
        if "particles" in options:
            options.pop("spacing", None)
        if getattr(self, "sim", None) is not None:
            self.sim.close()
        self.sim = scenes.build(name, **options)
        self.label = label
        self.stir_radius = 6 * self.sim.h
        self.fit_camera()

    def fit_camera(self):
        lo, hi = self.sim.domain
        self.camera = Camera.fit(lo, hi, self.screen.get_size(), top=HUD_HEIGHT)

    # --- input -------------------------------------------------------------------------------
    def handle(self, event):
        if event.type == pygame.QUIT:
            self.running = False
        elif event.type == pygame.KEYDOWN:
            if event.key == pygame.K_ESCAPE:
                self.running = False
            elif event.key == pygame.K_SPACE:
                self.paused = not self.paused
            elif event.key == pygame.K_r:
                self.load(self.scene_index)
            elif event.key == pygame.K_h:
                self.show_hud = not self.show_hud
            elif pygame.K_1 <= event.key <= pygame.K_9:
                self.load(event.key - pygame.K_1)
            elif event.key == pygame.K_0:
                self.load(9)
        elif event.type == pygame.MOUSEBUTTONDOWN and event.button in (1, 3):
            self.stir_mode = "push" if event.button == 1 else "attract"
            self.stir_at = self.stir_last = self.camera.to_world(*event.pos)
        elif event.type == pygame.MOUSEMOTION and self.stir_mode:
            self.stir_at = self.camera.to_world(*event.pos)
        elif event.type == pygame.MOUSEBUTTONUP and event.button in (1, 3):
            self.stir_mode = None
            self.sim.stop_stirring()
        elif event.type == pygame.MOUSEWHEEL:
            self.stir_radius = min(max(self.stir_radius * 1.15 ** event.y, 2 * self.sim.h), 2.0)
        elif event.type in (pygame.VIDEORESIZE, pygame.WINDOWSIZECHANGED):
            self.fit_camera()

    def handle_events(self):
        for event in pygame.event.get():
            self.handle(event)

    def apply_stir(self):
        """Move the stirrer entity to the mouse (or the scripted path) for this frame."""
        sim = self.sim
        if self.stir_path is not None:
            pos, vel = self.stir_path.at(sim.time)
            sim.stir(self._embed(pos), self._embed(vel), self.stir_radius, mode="push")
        elif self.stir_mode:
            vel = (self.stir_at - self.stir_last) / FRAME_DT
            self.stir_last = self.stir_at
            sim.stir(self._embed(self.stir_at), self._embed(vel), self.stir_radius,
                     mode=self.stir_mode)

    def _embed(self, xy):
        """A 2D screen-plane vector in the simulation's dimension (mid-depth in 3D)."""
        if self.sim.dim == 2:
            return np.asarray(xy, np.float64)
        lo, hi = self.sim.domain
        return np.array([xy[0], xy[1], 0.5 * (lo[2] + hi[2])])

    # --- frame -------------------------------------------------------------------------------
    def update(self):
        if self.paused:
            return
        self.apply_stir()
        self.sim.step(FRAME_DT)

    def draw(self):
        screen = self.screen
        screen.fill(BACKGROUND)
        lo, hi = self.sim.domain
        tank = self.camera.rect(lo, hi)
        pygame.draw.rect(screen, WALLS, tank.inflate(4, 4), 2)
        pos, vel = self.sim.positions, self.sim.velocities
        if len(self.sim.materials) == 1:
            self.renderer.draw(screen, pos, vel, self.camera, self.sim.spacing, container=tank)
        else:                               # water first, then every other material in amber
            ids = self.sim.material_ids
            for k, renderer in ((0, self.renderer), (None, self.second_renderer)):
                rows = ids == 0 if k == 0 else ids != 0
                renderer.draw(screen, pos[rows], vel[rows], self.camera, self.sim.spacing,
                              container=tank)
        self.screen.set_clip(tank)          # obstacles on a wall reach into it (obstacle.py)
        self.draw_obstacles()
        self.screen.set_clip(None)
        stirrer = self.sim.stirrer
        if stirrer is not None:
            centre = self.camera.to_screen([stirrer.position])[0]
            pygame.draw.circle(screen, (255, 255, 255), centre, stirrer.radius * self.camera.scale, 1)
        if self.show_hud:
            self.draw_hud()

    def draw_obstacles(self):
        """Obstacles (systems/obstacle.py) as solid shapes, seen from the side in 3D."""
        from systems.obstacle import BOX, CIRCLE, Obstacles
        obstacles = self.sim.components_of(Obstacles)
        if obstacles is None:
            return
        cam = self.camera
        for kind, p, a, b in zip(obstacles.kinds, obstacles.params, obstacles.first, obstacles.last):
            if kind == CIRCLE:
                pygame.draw.circle(self.screen, WALLS, cam.to_screen([p[:2]])[0], p[3] * cam.scale)
            elif kind == BOX:
                pygame.draw.rect(self.screen, WALLS, cam.rect(p[:2], p[3:5]))
            else:
                pygame.draw.polygon(self.screen, WALLS, cam.to_screen(obstacles.vertices[a:b]))

    def draw_hud(self):
        """Two lines in the strip above the tank (the camera keeps the water below it)."""
        ms = self.frame_ms[-30:]
        fps = 1000.0 / (sum(ms) / len(ms)) if ms else 0.0
        sim = self.sim
        top = (f"{self.label}  ·  {sim.count} particles  ·  {sim.solver}  ·  {fps:4.1f} fps  ·  "
               f"t = {sim.time:5.2f} s" + ("  ·  slow motion" if sim.last_step.slow_motion else "")
               + ("  ·  paused" if self.paused else ""))
        systems = "  ".join(f"{k} {v:.1f}" for k, v in sim.timings.items())
        bottom = f"ms per frame: {systems}"
        if self.screen.get_width() >= 1200:
            bottom += f"   |   1-{len(DEMO_SCENES)} scenes  space pause  R reset  H hud"
        for k, text in enumerate((top, bottom)):
            self.screen.blit(self.font.render(text, True, HUD_TEXT), (10, 4 + 20 * k))

    def frame(self):
        """One frame: input, simulation, drawing. Returns the frame's wall time in ms."""
        t0 = time.perf_counter()
        self.handle_events()
        self.update()
        self.draw()
        pygame.display.flip()
        self.frame_ms.append(1e3 * (time.perf_counter() - t0))
        return self.frame_ms[-1]

    def run(self, frames=None, screenshot=None, record=None, progress=None):
        """Play until quit, or for ``frames`` frames; save the last frame to ``screenshot``
        and every frame to ``record`` (a Recorder)."""
        clock = pygame.time.Clock()
        k = 0
        while self.running and (frames is None or k < frames):
            self.frame()
            k += 1
            if record is not None:
                record.add(self.screen)
            if progress is not None:
                progress.update(k, f"{self.frame_ms[-1]:.0f} ms/frame")
            if frames is None:
                clock.tick(60)
        if screenshot:
            pygame.image.save(self.screen, screenshot)
        if record is not None:
            record.close()
        return k


class Recorder:
    """Frames to a numbered PNG sequence in a folder, or to a GIF (needs Pillow)."""

    def __init__(self, target, fps=30, every=2):
        self.target, self.fps, self.every = str(target), fps, every
        self.count = 0
        self.frames = []
        self.gif = self.target.lower().endswith(".gif")
        if self.gif:
            try:
                import PIL.Image  # noqa: F401
            except ImportError:
                raise SystemExit("--record FILE.gif needs Pillow (pip install pillow); "
                                 "give a folder instead for a numbered PNG sequence") from None
        else:
            import os
            os.makedirs(self.target, exist_ok=True)

    def add(self, surface):
        self.count += 1
        if (self.count - 1) % self.every:
            return
        if self.gif:
            import PIL.Image
            data = pygame.image.tobytes(surface, "RGB")
            self.frames.append(PIL.Image.frombytes("RGB", surface.get_size(), data))
        else:
            import os
            pygame.image.save(surface, os.path.join(self.target, f"frame_{len(self.frames):05d}.png"))
            self.frames.append(None)

    def close(self):
        if self.gif and self.frames:
            self.frames[0].save(self.target, save_all=True, append_images=self.frames[1:],
                                duration=int(round(1000 * self.every / 60)), loop=0)
