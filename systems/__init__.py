"""The registration point: every system, by the snake_case name the schedule and
``sim.timings`` use. Adding a system is one file in this folder plus one line here (and its
name in ``engine.schedule.SUBSTEP`` where it runs).

Each system is an ``esper.Processor`` with a ``name`` and the tuple of components it
``requires``; it runs only over entities that have them all, and the schedule skips it
entirely when no entity does.
"""
import engine.runtime  # noqa: F401  (sets the OpenMP environment before numba loads)

from .collision import Collision
from .density import Density
from .dfsph import DFSPHDivergence, DFSPHPressure
from .integrate import Integrate
from .neighbour_grid import NeighbourGrid
from .pbf import PBFConstraints
from .pressure_force import PressureForce
from .stir import Stir
from .viscosity_force import ViscosityForce
from .viscosity_implicit import ImplicitViscositySolve
from .xsph import XSPHSmoothing

REGISTRY = {cls.name: cls for cls in (
    NeighbourGrid,
    Density,
    PressureForce,
    DFSPHDivergence,
    DFSPHPressure,
    PBFConstraints,
    ViscosityForce,
    ImplicitViscositySolve,
    XSPHSmoothing,
    Stir,
    Integrate,
    Collision,
)}

__all__ = ["REGISTRY", "NeighbourGrid", "Density", "PressureForce", "DFSPHDivergence",
           "DFSPHPressure", "PBFConstraints", "ViscosityForce", "ImplicitViscositySolve", "XSPHSmoothing", "Stir", "Integrate", "Collision"]
