"""Trigger: a region that watches how much fluid is in it (the ``trigger`` effect).

``sim.add_trigger(region, threshold, hysteresis=None, name=None)`` (or
``sim.add_effect("trigger", region=..., threshold=...)``) puts a ``Trigger`` on an entity of
its own in the body's world and returns it; ``sim.remove_trigger(trigger)`` deletes it. The
region is a ``Box``, ``Circle`` or ``Sphere`` (systems.core.regions; or a scene file's
``{lo, hi}`` / ``{centre, radius}`` table); move a trigger by assigning ``trigger.region =
Box(...)`` (changing the old region's arrays in place does not move it).

At the end of each frame that simulated (``stage = FRAME``: not each substep) it records the
fluid whose particle centres lie in the region, as a ``Reading``: ``count``, ``volume`` (the
space the particles fill at rest, m³; m² in 2D: Σ mᵢ/ρ0ᵢ scaled to the rest lattice's cell,
spacing^dim a particle, as ``sim.amount_in`` reads it, so a block that ``add_block`` fills
over an area A reads A), ``mass`` (kg) and ``velocity`` (mass-weighted mean, m/s; zeros when
empty). Read them as ``trigger.count``, ``trigger.volume``, ``trigger.mass``,
``trigger.velocity`` (or ``trigger.reading``), and the state as ``trigger.inside``.

Events, dispatched with ``esper.dispatch_event`` after the frame, in the world that stepped
the simulation (the current world for ``sim.step``; the game's world for an embedded one
driven by ``esper.process``)::

    def on_entered(trigger, reading): ...     # esper.set_handler("fluid_entered", on_entered)
    def on_left(trigger, reading): ...        # esper.set_handler("fluid_left", on_left)

``fluid_entered`` fires when the volume rises to ≥ ``threshold`` while the trigger is not
inside; ``fluid_left`` when it falls below ``threshold − hysteresis`` while inside.
``hysteresis`` is a volume (m³; m² in 2D), default a tenth of the threshold, ≥ 0 and below the
threshold: a sloshing edge that moves the volume by less than it fires once, not every frame.
A trigger's first state is the water's when it is attached: one put in a basin already full
starts ``inside`` and fires nothing until the basin drains; one put where the water is not
yet fires ``fluid_entered`` when it arrives. Events of one frame come in the order the
triggers were added. Tell triggers apart by identity or ``trigger.name``.

esper holds handlers by weak reference: a lambda or a bound method of an object nobody else
keeps is dropped silently, and its events go nowhere. Keep a reference to the handler (a
module-level function, or a method of an object the game holds), and remove it with
``esper.remove_handler`` in the world it was set in (esper 3.9 tidies a dead handler away in
whichever world is current, and reports a KeyError when that is another).

Cost: one serial @njit pass over the live rows per trigger per frame, O(N): measured 56 µs for
a box and 110 µs for a circle at 20,000 rows in cell order (as the grid leaves them), on a
loaded 2-core machine. Serial, so the sums do not depend on the thread count. A body without
triggers runs nothing.
"""
from typing import NamedTuple

import esper
import numba
import numpy as np

from systems.core import checks, regions
from systems.core.components import (Fluid, Kernel, Mass, Material, Outbox, Phase, Position,
                                     Velocity)
from systems.core.query import cell_volume_per_rest_volume
from systems.core.regions import inside
from systems.core.stages import FRAME

ENTERED, LEFT = "fluid_entered", "fluid_left"


class Reading(NamedTuple):
    """The fluid in a region at the end of a frame."""
    count: int
    volume: float            # the space the particles fill at rest: m³ (m² in 2D)
    mass: float              # kg
    velocity: np.ndarray     # (dim,) m/s, mass-weighted mean; zeros when empty


class Trigger:
    """A region that watches the fluid in it (see the module docstring). Plain data: the
    system updates ``reading`` and ``inside`` at the end of each frame."""

    def __init__(self, region, threshold: float, hysteresis: float, name: str | None,
                 dim: int, reading: Reading):
        self.dim = dim
        self.region = region
        self.threshold = threshold
        self.hysteresis = hysteresis
        self.name = name
        self.reading = reading
        self.inside = reading.volume >= threshold
        self.entered = 0          # fluid_entered events so far
        self.left = 0             # fluid_left events so far

    @property
    def region(self):
        """The Box, Circle or Sphere watched; assign a new one to move the trigger."""
        return self._region

    @region.setter
    def region(self, value):
        region = regions.as_region("region", value)
        self._packed = region.packed(self.dim)
        self._region = region

    count = property(lambda self: self.reading.count, doc="Particles inside, last frame.")
    volume = property(lambda self: self.reading.volume, doc="Volume inside (m³; m² in 2D).")
    mass = property(lambda self: self.reading.mass, doc="Mass inside (kg).")
    velocity = property(lambda self: self.reading.velocity.copy(),
                        doc="(dim,) mass-weighted mean velocity inside (m/s), a copy.")

    def update(self, reading: Reading) -> str | None:
        """Record ``reading``; the event it causes (ENTERED, LEFT) or None."""
        self.reading = reading
        if not self.inside and reading.volume >= self.threshold:
            self.inside = True
            self.entered += 1
            return ENTERED
        if self.inside and reading.volume < self.threshold - self.hysteresis:
            self.inside = False
            self.left += 1
            return LEFT
        return None

    def __repr__(self):
        name = f"{self.name!r}, " if self.name is not None else ""
        return (f"Trigger({name}{type(self._region).__name__}, threshold={self.threshold:g}, "
                f"inside={self.inside}, volume={self.volume:g}, count={self.count})")


class Triggers(esper.Processor):
    """Once a frame: each trigger's reading, its state, and the events it causes."""
    name = "trigger"
    effect = "trigger"
    sleeping_rows = True     # reads every row (sleeping ones too), writes none (systems/sleep.py)
    stage = FRAME
    requires = (Trigger,)
    fluid = (Fluid, Position, Velocity, Mass, Material, Kernel)

    @staticmethod
    def attach(sim, region, threshold, hysteresis=None, name=None):
        """A trigger over ``region`` (sim.add_trigger); returns it."""
        region = regions.as_region("region", region)
        packed = region.packed(sim.dim)
        threshold = checks.number("threshold", threshold, positive=True)
        if hysteresis is None:
            hysteresis = 0.1 * threshold
        hysteresis = checks.number("hysteresis", hysteresis, non_negative=True)
        if hysteresis >= threshold:
            raise ValueError(f"hysteresis must be below the threshold ({threshold:g}), "
                             f"got {hysteresis:g}")
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a str or None, got {type(name).__name__} {name!r}")
        with sim._body.in_world():
            (entity, body), = esper.get_components(*Triggers.fluid)
            phase = esper.try_component(entity, Phase)
            trigger = Trigger(region, threshold, hysteresis, name, sim.dim,
                              read(body, phase, packed))
            outbox_of_world()
            esper.create_entity(trigger)
        return trigger

    @staticmethod
    def remove(sim, trigger):
        """Delete ``trigger``'s entity: it records and fires nothing more."""
        if not isinstance(trigger, Trigger):
            raise TypeError(f"remove_trigger takes a Trigger, got {type(trigger).__name__}")
        with sim._body.in_world():
            for entity, candidate in esper.get_component(Trigger):
                if candidate is trigger:
                    esper.delete_entity(entity, immediate=True)
                    return
        raise ValueError(f"{trigger!r} is not a trigger of this simulation (removed already?)")

    @staticmethod
    def detach(sim):
        """Every trigger's entity goes."""
        with sim._body.in_world():
            for entity, _ in list(esper.get_component(Trigger)):
                esper.delete_entity(entity, immediate=True)

    def process(self, dt):
        triggers = sorted(esper.get_component(Trigger), key=lambda pair: pair[0])
        outbox = outbox_of_world()
        for ent, body in esper.get_components(*self.fluid):
            phase = esper.try_component(ent, Phase)
            for _, trigger in triggers:
                reading = read(body, phase, trigger._packed)
                event = trigger.update(reading)
                if event is not None:
                    outbox.queue(event, trigger, reading)


def outbox_of_world() -> Outbox:
    """The current world's Outbox, created on an entity of its own if there is none yet (call
    inside the body's world)."""
    found = esper.get_component(Outbox)
    if found:
        return found[0][1]
    outbox = Outbox()
    esper.create_entity(outbox)
    return outbox


def read(body, phase, packed) -> Reading:
    """The fluid of ``body`` (Fluid, Position, Velocity, Mass, Material, Kernel) whose centres
    lie in the region ``packed`` (systems.core.regions.region)."""
    fluid, pos, vel, mass, material, kernel = body
    if phase is not None:
        rest, which = np.asarray(phase.rest_density, np.float64), phase.data
    else:
        rest, which = np.array([material.rest_density], np.float64), np.zeros(0, np.int32)
    kind, a, b = packed
    momentum = np.zeros(fluid.dim)
    count, volume, total = measure(pos.data, vel.data, mass.data, which, rest, fluid.count,
                                   kind, a, b, momentum)
    velocity = momentum / total if total > 0.0 else momentum
    volume *= cell_volume_per_rest_volume(kernel.spacing, kernel.h, fluid.dim, kernel.density_code)
    return Reading(int(count), float(volume), float(total), velocity)


@numba.njit(cache=True)
def measure(pos, vel, mass, phase, rest, n, kind, a, b, momentum):
    """Count, rest volume and mass of rows 0..n−1 inside the region (kind, a, b); their
    momentum is added to ``momentum``. ``phase`` empty: every row has ρ0 ``rest[0]``. Serial:
    the sums come out the same whatever the thread count."""
    dim = pos.shape[1]
    count = 0
    volume = 0.0
    total = 0.0
    for i in range(n):
        if not inside(pos, i, kind, a, b):
            continue
        m = np.float64(mass[i])
        rho0 = rest[phase[i]] if phase.shape[0] > 0 else rest[0]
        count += 1
        volume += m / rho0
        total += m
        for d in range(dim):
            momentum[d] += m * vel[i, d]
    return count, volume, total
