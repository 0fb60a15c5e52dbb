"""Emit: a nozzle that adds particles (the ``emitter`` effect).

An ``Emitter`` on a fluid body lays rows of particles across its mouth — ``width`` wide (2D:
a segment, 3D: a square), perpendicular to ``direction`` — one row each time the previous one
has moved a particle spacing, all at ``speed`` along ``direction``; so it delivers about
speed·width^(dim−1)/spacing^dim particles per second (``rate``; exactly speed/spacing rows of
round(width/spacing)^(dim−1) particles) of the body's own material, or of ``material`` (a
name of systems.core.materials.MATERIALS or a FluidMaterial: honey poured into water). ``on``
switches it. Rows go into the
body's free capacity (systems.core.particles), grown by doubling when full: no esper cache is
invalidated and no kernel recompiles. Runs at the start of a substep, before the neighbour grid.
"""
from dataclasses import dataclass

import esper
import numpy as np

from systems.core import checks, particles
from systems.core.components import Fluid, Kernel, StepControl
from systems.core.stages import SOURCES


@dataclass(eq=False)
class Emitter:
    position: np.ndarray         # centre of the nozzle's mouth (m)
    direction: np.ndarray        # unit vector
    speed: float                 # m/s
    width: float                 # m
    mass: float                  # kg per particle (its material's rest mass)
    on: bool = True
    phase: int = 0               # the material's index in the body (Simulation.materials)
    travelled: float = 0.0       # how far the last row has moved (m)
    emitted: int = 0

    def rate(self, spacing, dim):
        """Particles per second."""
        return self.speed * self.width ** (dim - 1) / spacing ** dim if self.on else 0.0

    def mouth(self, spacing):
        """(k, dim) offsets of one row's particles from ``position``."""
        dim = len(self.direction)
        k = max(1, int(round(self.width / spacing)))
        across = (np.arange(k) - 0.5 * (k - 1)) * spacing
        if dim == 2:
            normal = np.array([-self.direction[1], self.direction[0]])
            return across[:, None] * normal
        helper = np.array([1.0, 0.0, 0.0]) if abs(self.direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(self.direction, helper)
        u /= np.linalg.norm(u)
        w = np.cross(self.direction, u)
        a, b = np.meshgrid(across, across, indexing="ij")
        return a.ravel()[:, None] * u + b.ravel()[:, None] * w


class Emit(esper.Processor):
    name = "emit"
    effect = "emitter"
    sleeping_rows = True     # adds awake rows, writes none (systems/sleep.py)
    stage = SOURCES
    requires = (Fluid, Emitter, Kernel)

    @staticmethod
    def attach(sim, position, direction=(1.0, 0.0), speed=2.0, width=None, on=True,
               material=None):
        """Put a nozzle on the body (Simulation.add_effect("emitter", ...)); it emits the
        body's own material, or ``material``."""
        pos = checks.vector("position", position, sim.dim)
        lo, hi = sim.domain
        if np.any(pos < lo) or np.any(pos > hi):
            raise ValueError(f"emitter position {pos.tolist()} is outside the domain")
        d = checks.vector("direction", direction, sim.dim)
        if not np.linalg.norm(d) > 0:
            raise ValueError("emitter direction must not be zero")
        width = 4 * sim.spacing if width is None else checks.number("width", width, positive=True)
        if not isinstance(on, bool):
            raise TypeError(f"on must be True or False, got {on!r}")
        speed = checks.number("speed", speed, positive=True)
        phase = sim.add_material(material) if material is not None else 0
        emitter = Emitter(pos, d / np.linalg.norm(d), speed, width, sim.mass_of(phase), on,
                          phase=phase)
        sim.plan_height(float(pos[1] - lo[1]) + width)
        control = sim.component(StepControl)
        control.source_speed = max(control.source_speed, emitter.speed)
        sim.attach(emitter)
        return emitter

    @staticmethod
    def detach(sim):
        """The nozzle goes; the time step no longer counts its jet."""
        sim.detach(Emitter)
        sim.component(StepControl).source_speed = 0.0

    def at_rest(self, speed):
        """No nozzle is on (systems/sleep.py)."""
        return not any(e.on for _, (_, e, _) in esper.get_components(*self.requires))

    def wake_boxes(self, frame_dt):
        """Where a nozzle that is on lays rows within a frame: its mouth, and as far as the
        newest rows travel (the water they land in wakes before they reach it)."""
        boxes = []
        for _, (_fluid, emitter, kernel) in esper.get_components(*self.requires):
            if emitter.on:
                mouth = emitter.position + emitter.mouth(kernel.spacing)
                reach = (emitter.speed * frame_dt + kernel.spacing) * emitter.direction
                ends = np.concatenate([mouth, mouth + reach])
                boxes.append((ends.min(axis=0), ends.max(axis=0)))
        return boxes

    def process(self, dt):
        for ent, (_fluid, emitter, kernel) in esper.get_components(*self.requires):
            if not emitter.on or dt <= 0.0:
                continue
            emitter.travelled += emitter.speed * dt
            s = kernel.spacing
            rows = int(emitter.travelled // s)
            if rows == 0:
                continue
            emitter.travelled -= rows * s
            mouth = emitter.mouth(s)
            # the newest row sits `travelled` past the mouth, older ones a spacing further out
            ahead = emitter.travelled + s * np.arange(rows)[::-1]
            points = (emitter.position + ahead[:, None, None] * emitter.direction + mouth[None])
            points = points.reshape(-1, len(emitter.direction))
            velocity = np.broadcast_to(emitter.speed * emitter.direction, points.shape)
            particles.append(esper.components_for_entity(ent), points, velocity, emitter.mass,
                             emitter.phase)
            emitter.emitted += len(points)
