"""Putting a Simulation's fluid into a game's own esper world."""
import esper

from systems.core import checks

from .schedule import FluidProcessor
from .simulation import Simulation


def embed(sim: Simulation, priority: int = 0) -> FluidProcessor:
    """Put ``sim``'s fluid into the caller's current esper world, driven by one entry
    processor registered there at ``priority``; returns that processor.

    The world gets an entity holding the fluid's own component objects (the same arrays: what
    the game's processors read is the simulation's state) and the entry processor. Afterwards
    one ``esper.process(frame_dt)`` per game frame runs the game's processors once and the
    fluid's substeps inside its entry processor. The systems run in the simulation's own world,
    so any number of simulations share one game world, each stepped once per frame, each
    exactly as it would run alone; the stirrer and the effects stay. ``sim``'s accessors keep
    working, ``sim.step`` still advances it, and ``sim.close()`` takes it out of the game's
    world again. ``esper.process(0)`` (a paused game) advances nothing."""
    if not isinstance(sim, Simulation):
        raise TypeError(f"embed takes a Simulation, got {type(sim).__name__}")
    priority = checks.integer("priority", priority)
    target = esper.current_world
    if target == sim._world:
        raise ValueError(f"the simulation already lives in the current world {target!r}")
    sim._body.embed_in_current_world(sim._processor, priority)
    return sim._processor
