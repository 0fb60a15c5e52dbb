"""Stir sweep: a scripted stirrer (the ``sweep`` effect) — a hand that moves back and forth
along a polyline at a steady speed, pushing the water, so a benchmark or a game level never
has a still pool.

The sweep owns a ``Stirrer`` of its own, on an entity of its own, created on the first
substep; systems/stir.py does the pushing, exactly as for the mouse's stirrer (the two can
act at once). This system only moves it, at the start of every substep, on the sweep's own
clock.
"""
from dataclasses import dataclass, field

import esper
import numpy as np

from systems.core import checks
from systems.core.components import Fluid, Stirrer
from systems.core.stages import SOURCES


class StirPath:
    """Back and forth along a polyline of points (m) at ``speed`` m/s."""

    def __init__(self, points, speed=2.0):
        self.points = np.asarray(points, np.float64)
        if self.points.ndim != 2 or len(self.points) < 2 or not np.isfinite(self.points).all():
            raise ValueError(f"a stir path needs at least two finite points, got {points!r}")
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.cumulative = np.concatenate([[0.0], np.cumsum(seg)])
        if self.cumulative[-1] <= 0.0:
            raise ValueError("a stir path must have a length > 0")
        self.speed = checks.number("speed", speed, positive=True)

    @classmethod
    def parse(cls, text, speed=2.0):
        """'x0,y0:x1,y1[:...]' in metres."""
        try:
            return cls([[float(v) for v in p.split(",")] for p in text.split(":")], speed)
        except ValueError:
            raise ValueError(f"--stir wants 'x0,y0:x1,y1[:...]' in metres, got {text!r}") from None

    def at(self, t):
        """(position, velocity) at time t."""
        length = self.cumulative[-1]
        s = (self.speed * t) % (2 * length)
        direction = 1.0
        if s > length:
            s, direction = 2 * length - s, -1.0
        k = min(np.searchsorted(self.cumulative, s, side="right") - 1, len(self.points) - 2)
        a, b = self.points[k], self.points[k + 1]
        seg = self.cumulative[k + 1] - self.cumulative[k]
        u = (s - self.cumulative[k]) / seg if seg > 0 else 0.0
        return a + u * (b - a), direction * self.speed * (b - a) / max(seg, 1e-12)


@dataclass(eq=False)
class StirSweep:
    path: StirPath
    stirrer: Stirrer
    clock: float = 0.0           # s since the sweep began
    entity: int = field(default=None)


class SweepStirrer(esper.Processor):
    name = "stir_sweep"
    sleeping_rows = True     # touches no rows (systems/sleep.py)
    effect = "sweep"
    stage = SOURCES
    requires = (Fluid, StirSweep)

    @staticmethod
    def attach(sim, points, speed=2.0, radius=0.25, strength=30.0):
        """A stirrer sweeping back and forth along ``points`` at ``speed`` m/s, pushing the water
        within ``radius`` m at rate ``strength`` (Simulation.add_effect("sweep", ...))."""
        path = StirPath(points, speed)
        if path.points.shape[1] != sim.dim:
            raise ValueError(f"sweep points must be {sim.dim}D, got {path.points.shape[1]}D")
        radius = checks.number("radius", radius, positive=True)
        strength = checks.number("strength", strength, positive=True)
        pos, vel = path.at(0.0)
        sweep = StirSweep(path, Stirrer(pos.copy(), vel.copy(), radius, strength, "push"))
        sim.attach(sweep)
        return sweep

    def wake_boxes(self, frame_dt):
        """None: it moves only its stirrer, whose pushing is systems/stir.py's."""
        return []

    @staticmethod
    def detach(sim):
        """The sweep and the stirrer entity it moves."""
        sweep = sim.components_of(StirSweep)
        if sweep is not None and sweep.entity is not None:
            with sim._body.in_world():
                if esper.entity_exists(sweep.entity):
                    esper.delete_entity(sweep.entity, immediate=True)
        sim.detach(StirSweep)

    def process(self, dt):
        for _, (_, sweep) in esper.get_components(*self.requires):
            if sweep.entity is None or not esper.entity_exists(sweep.entity):
                sweep.entity = esper.create_entity(sweep.stirrer)
            pos, vel = sweep.path.at(sweep.clock)
            sweep.stirrer.position[:] = pos
            sweep.stirrer.velocity[:] = vel
            sweep.clock += dt
