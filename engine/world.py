"""esper worlds: switching into a Simulation's own world and back."""
import esper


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

