"""The speed a body's substeps are sized by, kept up to date as the water's height changes.

WCSPH's sound speed c = 10·√(2 g H) for the fluid's height H (Monaghan's c ≥ 10 v_max for the
fastest a fall from H produces), unless the caller or a stiff material fixed it; the
incompressible solvers' signal speed √(2 g H), so water at rest does not take steps it could
not survive once it moves (engine.schedule.substep_limit).
"""
import math

import numpy as np

from .body import FluidBody
from .settings import STANDARD_GRAVITY


class SignalSpeed:
    """Sound and signal speeds (m/s) of one body, from its height and its gravity."""

    def __init__(self, body: FluidBody, spacing: float, eos, solver_settings,
                 given: float | None):
        self.body = body
        self.spacing = spacing
        self.eos = eos                      # the WCSPH component, or None
        self.solver_settings = solver_settings
        self.given = given                  # the caller's sound speed, or None
        self.planned_height = 0.0

    def fluid_height(self) -> float:
        """Height (m) of the highest fluid above the floor, or of what an emitter plans."""
        body = self.body
        n = body.count
        if n == 0 and self.planned_height == 0.0:
            return float(body.domain.hi[1] - body.domain.lo[1])
        top = float(body.live("position")[:, 1].max() - body.domain.lo[1]) if n else 0.0
        return max(top + 0.5 * self.spacing, self.planned_height)

    def auto_sound_speed(self, height: float) -> float:
        """10·√(2 g H) for the height H (m)."""
        g = float(np.linalg.norm(self.body.gravity.vector)) or STANDARD_GRAVITY
        return 10.0 * math.sqrt(2.0 * g * height)

    def update(self):
        """c = 10·√(2 g H) for the current fluid height H (unless c was fixed); the step
        control's signal speed √(2 g H) for the incompressible solvers."""
        control = self.body.control
        control.correction_speed = self.auto_sound_speed(self.fluid_height())
        if getattr(self.solver_settings, "signal_speed_limited", False):
            control.signal_speed = control.correction_speed / 10.0
        if self.eos is None or not self.eos.auto_sound_speed:
            return
        self.eos.sound_speed = self.auto_sound_speed(self.fluid_height())

    def plan_height(self, height: float):
        self.planned_height = max(self.planned_height, height)
        self.update()

    def hydrostatic_heights(self, y, top):
        """Heights of lattice rows compressed as the state equation needs for p = ρ0 g d:
        to first order ρ/ρ0 = 1 + g d / c² for both state equations, so a row at uncompressed
        depth D sits at depth D − g D² / (2 c²) (for any material: ρ0 cancels)."""
        if self.eos is None:
            return y
        g = abs(float(self.body.gravity.vector[1]))
        c = self.eos.sound_speed
        if self.eos.auto_sound_speed:   # c as it will be once this block is in
            c = self.auto_sound_speed(max(self.fluid_height(), float(top - self.body.domain.lo[1])))
        c2 = c * c
        depth = top - y
        return top - (depth - g * depth * depth / (2.0 * c2))
