"""The registration point: every system, by the snake_case name the schedule and
``sim.timings`` use, and every effect a scene can ask for.

Adding a system or an effect is one file in systems/ plus its module name in ``MODULES`` here.
Each system is an ``esper.Processor`` with a ``name`` and the tuple of components it
``requires``; it runs only over entities that have them all, and the schedule skips it
entirely when no entity does. Where it runs: the core systems are named in
``engine.schedule.SUBSTEP``; an effect's system says ``stage = SOURCES`` (systems.core.stages) (adds, removes or
moves things, start of the substep), ``FORCES`` (a non-pressure force) or ``CONSTRAINTS``
(keeps particles out of places, right after the drift) and is slotted there automatically;
``FRAME`` runs it once a frame, after the substeps (triggers, splashes). A
system that is an effect also says ``effect = "<name>"`` and has an
``attach(sim, **params)`` that puts its components on the body
(``Simulation.add_effect(name, **params)``, a scene file's ``[effects.<name>]`` table).
"""
import importlib

import esper

import systems.core.runtime  # noqa: F401  (sets the OpenMP environment before numba loads)

MODULES = (
    "neighbour_grid",
    "density",
    "pressure_force",
    "dfsph",
    "pbf",
    "viscosity_force",
    "viscosity_implicit",
    "xsph",
    "stir",
    "stir_sweep",
    "emit",
    "drain",
    "gravity_turn",
    "body_reaction",
    "rigid_body",
    "body_coupling",
    "body_film",
    "obstacle",
    "surface_tension",
    "sleep",
    "impulse",
    "blast",
    "trigger",
    "splash",
    "integrate",
    "collision",
)


def _systems(module):
    mod = importlib.import_module(f"systems.{module}")
    return [obj for obj in vars(mod).values()
            if isinstance(obj, type) and issubclass(obj, esper.Processor)
            and obj.__module__ == mod.__name__ and isinstance(getattr(obj, "name", None), str)]


REGISTRY = {cls.name: cls for module in MODULES for cls in _systems(module)}
EFFECTS = {cls.effect: cls for cls in REGISTRY.values() if getattr(cls, "effect", None)}

__all__ = ["REGISTRY", "EFFECTS", "MODULES"]
