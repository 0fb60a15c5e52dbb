"""Flot: real-time SPH water for Python games, as esper systems backed by numba.

    from engine import Simulation, scenes
    sim = scenes.build("dam_break")
    sim.step(1 / 60)
"""
from systems.core import materials, runtime  # runtime first: the OpenMP environment before numba

from systems.core.regions import Ball, Box, Circle, Sphere

from . import measures, presets, scenes
from .embedding import embed
from .schedule import StepInfo
from .simulation import Simulation
from .snapshot import SnapshotError
from .warm_up import WarmUp, warm_up

__all__ = ["Simulation", "embed", "scenes", "materials", "measures", "presets", "StepInfo",
           "runtime", "Box", "Ball", "Circle", "Sphere", "SnapshotError", "warm_up", "WarmUp"]
