"""The pygame demo: water you can stir with the mouse.

    python -m demo                         # a window on the default scene
    python -m demo --headless --scene dam_break --frames 120 --screenshot out.png
    python -m demo --record-inputs run.npz      # play, quit; then: python -m demo --replay run.npz

Controls: left-drag pushes the water along the drag or throws a floating body (demo/grab.py),
right-drag attracts it, the wheel changes the stirrer's radius; number keys switch scenes, Tab
the same scene in the other dimension (where it has one), V the view of a 3D scene (3D or
side), space pauses, R resets, H toggles the HUD, Esc quits. In the 3D view (demo/view3d.py)
the mouse moves an orbit camera and Shift turns it into the stirrer. The stirrer is an ECS
entity (systems.core.components.Stirrer, systems/stir.py) that exists while a button is down.
"""
import time

import numpy as np
import pygame

from engine import Simulation, scenes
from engine.bodies import world_outline
from engine.replay import InputLog, Player
from systems.core.parallel import serial_in_use
from systems.obstacle import BOX, CIRCLE, Obstacles
from systems.stir_sweep import StirPath  # noqa: F401  (the --stir path; demo.app.StirPath)

from .bodies3d import BODY, BODY_EDGE
from .grab import Grab
from .render import HONEY, Camera, MetaballRenderer
from .view3d import View3D

FRAME_DT = 1.0 / 60.0
BACKGROUND, WALLS, HUD_TEXT = (18, 20, 26), (92, 98, 112), (205, 212, 224)
HUD_HEIGHT = 44

# (label, scene name, overrides): what the number keys load. Sized to play at 60 fps on a
# 2-core machine; override with --particles or --spacing. The dam breaks use the game preset
# with room for 8 substeps, so the surge (6–8 m/s) never runs in slow motion.
DEMO_SCENES = [
    ("dam break", "dam_break", dict(spacing=0.04, preset="fast", max_substeps=8)),
    ("game pool (fast preset, a scripted stirrer)", "pool", dict(particles=4000)),
    ("honey and water: two materials in one body", "honey_water", {}),
    ("3D dam break", "dam_break", dict(dim=3, spacing=0.08, tank_depth=0.32, preset="fast",
                                       max_substeps=8)),
    ("fountain: emitter into a drain", "fountain", {}),       # engine/scene_files/*.toml
    ("honey, 1e4 Pa·s (implicit viscosity)", "honey", {}),
    ("tilted tank (turning gravity)", "tilt", {}),
    ("obstacles the water flows around", "obstacles", {}),
    ("wave maker (a moving paddle, a beach)", "wave_maker", {}),
    ("a weightless drop with surface tension (a square pulls itself round)", "drop", {}),
    ("3D pool (fast preset, a scripted stirrer)", "pool_3d", {}),   # Tab from 2, 6
    ("3D honey (implicit viscosity)", "honey_3d", {}),
    ("crates, a ball and a plank: floating bodies", "crates", {}),
]


def entry_dim(index):
    """The dimension DEMO_SCENES[index] is built in (a scene file's own, else its options')."""
    _, name, options = DEMO_SCENES[index]
    if "dim" in options:
        return options["dim"]
    return 3 if str(name).endswith("_3d") else 2


def base_name(name):
    return name[:-3] if str(name).endswith("_3d") else name


def counterpart(index):
    """The DEMO_SCENES entry of the same scene in the other dimension, or None."""
    name, dim = base_name(DEMO_SCENES[index][1]), entry_dim(index)
    for k, (_, scene, _) in enumerate(DEMO_SCENES):
        if base_name(scene) == name and entry_dim(k) != dim:
            return k
    return None


def demo_scene(name, dim=None):
    """Index into DEMO_SCENES of the first entry built from scene ``name`` (in ``dim``
    dimensions if given: a Python builder takes ``dim=3``, a scene file ``X`` has its 3D
    version in ``X_3d``); a scene file's path or a scene not in the list is appended as an
    entry of its own."""
    if name not in scenes.names() and not str(name).endswith(".toml"):
        raise ValueError(f"unknown scene {name!r}; known: {scenes.names()} or a .toml file")
    if dim is not None and not str(name).endswith(".toml"):
        if dim == 3 and name not in scenes.SCENES and not str(name).endswith("_3d"):
            if f"{name}_3d" not in scenes.names():
                raise ValueError(f"scene {name!r} has no 3D version (3D: "
                                 f"{[n for n in scenes.names() if n.endswith('_3d')]} and "
                                 f"the builders {sorted(scenes.SCENES)})")
            name = f"{name}_3d"
        elif dim == 2 and str(name).endswith("_3d"):
            name = base_name(name)
    for k, (_, scene, _) in enumerate(DEMO_SCENES):
        if scene == name and (dim is None or entry_dim(k) == dim):
            return k
    options = {"dim": dim} if dim is not None and name in scenes.SCENES else {}
    for label, scene, given in list(DEMO_SCENES):                # the 2D entry's sizes
        if scene == name and options:
            label = f"3D {label}" if dim == 3 else label
            DEMO_SCENES.append((label, name, dict(given, **options)))
            return len(DEMO_SCENES) - 1
    DEMO_SCENES.append((str(name), name, options))
    return len(DEMO_SCENES) - 1


class DemoApp:
    """Owns the window, the simulation of the current scene, the renderer and the stirrer."""

    def __init__(self, scene=0, size=(1280, 720), overrides=None, stir_path=None, view=None,
                 record_inputs=None, replay=None):
        """``record_inputs``: a path the inputs of the first scene are saved to (engine/replay.py)
        when the demo quits or leaves that scene; ``replay``: a path of such a recording, played
        back instead of a scene (the mouse and the scene keys do nothing then)."""
        pygame.display.init()          # no mixer: the demo makes no sound
        pygame.font.init()
        pygame.display.set_caption("Flot — stir the water")
        self.screen = pygame.display.set_mode(size, pygame.RESIZABLE)
        self.renderer = MetaballRenderer()
        self.second_renderer = MetaballRenderer(colours=HONEY)
        self.font = pygame.font.Font(None, 20)
        self.overrides = dict(overrides or {})
        self.stir_path = stir_path
        self.view_choice = view        # None (3D scenes in 3D), "2d" or "3d"
        self.view3d = None
        self.paused, self.show_hud, self.running = False, True, True
        self.stir_radius = 0.25
        self.stir_mode = None          # "push" | "attract" while a button is held
        self.grab = Grab()             # a floating body held by the left button
        self.stir_at = self.stir_last = None
        self.frame_ms, self.player = [], None
        self.inputs_path, self.inputs = record_inputs, None
        if replay is not None:
            self.player = Player(InputLog.load(replay), Simulation)
            self.sim, self.scene_index = self.player.sim, -1
            self.label = f"replay of {replay}"
            self.stir_radius = 6 * self.sim.h
            self.set_view(self.view_choice)
        else:
            self.load(scene)
            if record_inputs is not None:
                self.inputs = self.sim.record_inputs()

    # --- scenes ------------------------------------------------------------------------------
    def load(self, index):
        if not 0 <= index < len(DEMO_SCENES) or self.player is not None:
            return
        self.finish_recording()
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
        self.stir_mode = None
        self.grab.release()
        self.set_view(self.view_choice)

    def finish_recording(self):
        """Save the recording of the inputs, if one is running (once: it covers one scene)."""
        if self.inputs is not None:
            self.sim.stop_recording()
            self.inputs.save(self.inputs_path)
            self.inputs = None

    def set_view(self, choice):
        """The 3D view for a 3D scene unless ``choice`` is "2d"; a 2D scene has only the 2D."""
        self.view = "3d" if self.sim.dim == 3 and choice != "2d" else "2d"
        self.view3d = View3D(self) if self.view == "3d" else None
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
            elif event.key == pygame.K_TAB:
                other = counterpart(self.scene_index)
                if other is not None:
                    self.load(other)
            elif event.key == pygame.K_v and self.sim.dim == 3:
                self.view_choice = "2d" if self.view == "3d" else "3d"
                self.set_view(self.view_choice)
            elif event.key == pygame.K_h:
                self.show_hud = not self.show_hud
            elif pygame.K_1 <= event.key <= pygame.K_9:
                self.load(event.key - pygame.K_1)
            elif event.key == pygame.K_0:
                self.load(9)
        elif self.view3d is not None and self.view3d.handle(event):
            pass
        elif self.player is not None:
            pass                            # a replay takes no stirring
        elif event.type == pygame.MOUSEBUTTONDOWN and event.button in (1, 3):
            at = self.camera.to_world(*event.pos)
            if event.button == 3 or not self.grab.start(self.sim, at):   # a body, or the water
                self.stir_mode = "push" if event.button == 1 else "attract"
                self.stir_at = self.stir_last = at
        elif event.type == pygame.MOUSEMOTION and (self.stir_mode or self.grab.active):
            self.stir_at = self.camera.to_world(*event.pos)
            self.grab.move(self.stir_at)
        elif event.type == pygame.MOUSEBUTTONUP and event.button in (1, 3):
            self.stir_mode = None
            self.grab.release()              # a thrown body flies on with its velocity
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
        if len(xy) == self.sim.dim:
            return np.asarray(xy, np.float64)
        lo, hi = self.sim.domain
        return np.array([xy[0], xy[1], 0.5 * (lo[2] + hi[2])])

    # --- frame -------------------------------------------------------------------------------
    def update(self):
        if self.paused:
            return
        if self.player is not None:
            self.running = self.player.frame() and self.running
            return
        self.apply_stir()
        self.grab.apply(FRAME_DT)
        self.sim.step(FRAME_DT)

    def draw(self):
        screen = self.screen
        screen.fill(BACKGROUND)
        if self.view3d is not None:
            self.view3d.draw(screen)
            if self.show_hud:
                self.draw_hud()
            return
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
        self.draw_bodies()
        self.screen.set_clip(None)
        stirrer = self.sim.stirrer
        if stirrer is not None:
            centre = self.camera.to_screen([stirrer.position])[0]
            pygame.draw.circle(screen, (255, 255, 255), centre, stirrer.radius * self.camera.scale, 1)
        if self.show_hud:
            self.draw_hud()

    def draw_obstacles(self):
        """Obstacles (systems/obstacle.py) as solid shapes, seen from the side in 3D."""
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

    def draw_bodies(self):
        """Floating bodies (engine/bodies.py) as wooden shapes with a dark outline (2D)."""
        for body in (self.sim.bodies if self.sim.dim == 2 else ()):
            outline = self.camera.to_screen(world_outline(self.sim, body))
            pygame.draw.polygon(self.screen, BODY, outline)
            pygame.draw.polygon(self.screen, BODY_EDGE, outline, 2)

    def draw_hud(self):
        """Two lines in the strip above the tank (the camera keeps the water below it)."""
        ms, sim = self.frame_ms[-30:], self.sim
        fps = 1000.0 / (sum(ms) / len(ms)) if ms else 0.0
        flags = [("slow motion", sim.last_step.slow_motion), ("asleep", sim.last_step.asleep),
                 ("paused", self.paused), ("warming up: serial kernels", serial_in_use())]
        top = "  ·  ".join([f"{self.label}", f"{sim.count} particles", sim.solver, f"{fps:4.1f} fps",
                            f"t = {sim.time:5.2f} s"]
                           + ([f"budget {sim.budget_ms:g} ms, quality {sim.last_step.quality}"]
                              if sim.budget_ms else []) + [name for name, on in flags if on])
        systems = "  ".join(f"{k} {v:.1f}" for k, v in sim.timings.items())
        bottom = f"ms per frame: {systems}"
        if self.screen.get_width() >= 1200:
            bottom += "   |   1-0 scenes  Tab 2D/3D  space pause  R reset  H hud"
        lines = [top, bottom]
        if self.view3d is not None:
            lines.append(self.view3d.hud_line() + "   |   drag rotate (a body: grab), right-drag pan, wheel zoom,"
                         " Shift stirs, V side view")
        for k, text in enumerate(lines):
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
            if not self.running:            # quit, or the replay is over: not a frame played
                break
            k += 1
            if record is not None:
                record.add(self.screen)
            if progress is not None:
                progress.update(k, f"{self.frame_ms[-1]:.0f} ms/frame")
            if frames is None:
                clock.tick(60)
        self.finish_recording()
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
