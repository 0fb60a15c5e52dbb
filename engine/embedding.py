"""Moving a Simulation's fluid into a game's own esper world."""
import esper

from systems.core import checks

from .schedule import FluidProcessor
from .simulation import Simulation


def embed(sim: Simulation, priority: int = 0) -> FluidProcessor:
    """Move ``sim``'s fluid into the caller's current esper world, driven by one entry
    processor registered there at ``priority``; returns that processor.

    Afterwards one ``esper.process(frame_dt)`` per game frame runs the game's processors once
    and the fluid's substeps inside its entry processor; ``sim``'s accessors keep working and
    ``sim.step`` still advances it (in that world)."""
    if not isinstance(sim, Simulation):
        raise TypeError(f"embed takes a Simulation, got {type(sim).__name__}")
    priority = checks.integer("priority", priority)
    target = esper.current_world
    if target == sim._world:
        raise ValueError(f"the simulation already lives in the current world {target!r}")
    sim.stop_stirring()
    sim._body.move_into_current_world(sim._processor, priority)
    return sim._processor
