"""The effects a body simulates (systems.registry.EFFECTS), and the stirrer, the mouse's hand.

An effect is attached by its system's own ``attach(sim, **params)``, which puts its
components on the body; a body without an effect's components never runs its system. It is
taken off again by its system's ``detach(sim)`` where the system has one (an effect that also
changed shared state: the obstacles' boundary particles, the viscous time-step limit), else by
taking every component its module defines off the body. The stirrer is an entity of its own
that exists only while the water is being stirred.
"""
import sys

import esper
import numpy as np

from systems.core import checks
from systems.core.components import Stirrer
from systems.registry import EFFECTS
from systems.stir import MODES

from .body import FluidBody


class Effects:
    """Names of the effects added, in order, and the stirrer (or None)."""

    def __init__(self, body: FluidBody):
        self.body = body
        self.names: list[str] = []
        self.stirrer: Stirrer | None = None
        self._stirrer_entity = None

    def add(self, sim, name, params):
        checks.choice("effect", name, EFFECTS)
        try:
            attached = EFFECTS[name].attach(sim, **params)
        except TypeError as error:
            raise TypeError(f"effect {name!r}: {error}") from None
        if not getattr(EFFECTS[name], "one_shot", False):     # a kick is not kept as an effect
            self.names.append(name)
        return attached

    def remove(self, sim, name):
        """Take every instance of the effect ``name`` off (module docstring)."""
        checks.choice("effect", name, EFFECTS)
        if name not in self.names:
            raise ValueError(f"effect {name!r} is not on this simulation (it has {self.names})")
        system = EFFECTS[name]
        detach = getattr(system, "detach", None)
        if detach is not None:
            detach(sim)
        else:
            module = sys.modules[system.__module__]
            for kind in vars(module).values():
                if isinstance(kind, type) and kind.__module__ == module.__name__:
                    sim.detach(kind)
        self.names = [n for n in self.names if n != name]

    def stir(self, position, velocity, radius, strength, mode):
        dim = self.body.fluid.dim
        pos = checks.vector("position", position, dim)
        vel = np.zeros(dim) if velocity is None else checks.vector("velocity", velocity, dim)
        radius = checks.number("radius", radius, positive=True)
        strength = checks.number("strength", strength, positive=True)
        checks.choice("mode", mode, MODES)
        if self.stirrer is None:
            self.stirrer = Stirrer(pos, vel, radius, strength, mode)
            with self.body.in_world():
                self._stirrer_entity = esper.create_entity(self.stirrer)
        else:
            st = self.stirrer
            st.position[:], st.velocity[:] = pos, vel
            st.radius, st.strength, st.mode = radius, strength, mode
        return self.stirrer

    def stop_stirring(self):
        if self.stirrer is not None:
            with self.body.in_world():
                esper.delete_entity(self._stirrer_entity, immediate=True)
            self.stirrer = self._stirrer_entity = None
