"""esper worlds: a Simulation's own, and moving one into a game's (``embed``)."""
import esper

from . import checks


class WorldSwitch:
    """Context manager: make ``world`` current, restore the caller's world afterwards."""

    def __init__(self, world):
        self.world = world

    def __enter__(self):
        self.previous = esper.current_world
        if self.previous != self.world:
            esper.switch_world(self.world)

    def __exit__(self, *exc):
        if esper.current_world != self.previous:
            esper.switch_world(self.previous)


def embed(sim, priority: int = 0):
    """Move ``sim``'s fluid into the caller's current esper world, driven by one entry
    processor registered there at ``priority``; returns that processor.

    Afterwards one ``esper.process(frame_dt)`` per game frame runs the game's processors once
    and the fluid's substeps inside its entry processor; ``sim``'s accessors keep working and
    ``sim.step`` still advances it (in that world)."""
    from .simulation import Simulation
    if not isinstance(sim, Simulation):
        raise TypeError(f"embed takes a Simulation, got {type(sim).__name__}")
    priority = checks.integer("priority", priority)
    target = esper.current_world
    if target == sim._world:
        raise ValueError(f"the simulation already lives in the current world {target!r}")
    comps = sim.components
    old = sim._world
    sim.stop_stirring()
    entity = esper.create_entity(*comps)
    esper.add_processor(sim._processor, priority)
    sim._world, sim._entity = target, entity
    if old in esper.list_worlds():
        esper.delete_world(old)
    return sim._processor
