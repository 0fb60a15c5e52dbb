"""Flot: real-time SPH water for Python games, as esper systems backed by numba.

    from engine import Simulation, scenes
    sim = scenes.build("dam_break")
    sim.step(1 / 60)
"""
from . import runtime  # noqa: F401  (first: sets the OpenMP environment before numba starts)
from . import materials, measures, presets, scenes
from .schedule import StepInfo
from .simulation import Simulation
from .world import embed

__all__ = ["Simulation", "embed", "scenes", "materials", "measures", "presets", "StepInfo",
           "runtime"]
