"""Splash: events where particles leave the surface fast (the ``splash`` effect).

``sim.add_effect("splash", speed=2.0, cluster=0.2, max_events=8, cooldown=0.25,
neighbour_fraction=0.5)`` puts a ``Splash`` on the body and returns it. At the end of each
frame that simulated (``stage = FRAME``) a particle is *spray* when

* it has few neighbours: fewer than ``neighbour_fraction`` × those of a particle in the bulk
  at rest (the rest lattice's sites within h, itself included: 13 in 2D, 33 in 3D at
  h = 2 × spacing), counting fluid and wall particles (the last substep's FluidNeighbours and
  BoundaryNeighbours: water in a corner is not spray);
* it is faster than ``speed`` (m/s);
* it moves away from the water: its velocity points away from the centre of its neighbours
  (a particle with none but itself is spray on speed alone).

A particle *leaves the surface* in the frame it becomes spray (by its stable id: one that
stays spray fires nothing more until it has rejoined the water). The frame's leaving particles
are clustered into cubic cells of ``cluster`` m from the domain's corner; each cell gives at
most one event, none while the cell is in its ``cooldown`` (s, of simulated time) after its
last event, and the frame at most ``max_events``, the most populous cells first (ties: cell
order). So one wave is a handful of events, not one per particle. Serial and in a fixed order:
the events do not depend on the thread count. Handlers take the splash and the event::

    def on_splash(splash, event): ...         # esper.set_handler("splash", on_splash)

``event`` is a ``SplashEvent`` (centroid ``position``, mean ``velocity``, ``count``,
``max_speed``, and each particle's ``positions`` (count, dim) and ``speeds`` (count,)),
dispatched after the frame in the world that stepped the simulation, as triggers' events are
(systems/trigger.py, which also says why a handler must be kept referenced). ``splash.events``
counts those dispatched, ``splash.leaving`` the particles that left in the last frame
(throttled or not). Cost: one serial pass over the live rows per frame, O(N) (about 30 µs at
20,000), plus numpy work on the few spray particles; nothing for a body without the effect.
"""
from dataclasses import dataclass, field
from typing import NamedTuple

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.components import (BoundaryNeighbours, CellGrid, Domain, Fluid, FluidNeighbours,
                                     ParticleId, Position, Velocity)
from systems.core.lattice import lattice_sites
from systems.core.stages import FRAME

from systems.trigger import outbox_of_world

EVENT = "splash"


class SplashEvent(NamedTuple):
    """One cluster of particles that left the surface in a frame."""
    position: np.ndarray     # (dim,) m, their centroid
    velocity: np.ndarray     # (dim,) m/s, their mean velocity
    count: int
    max_speed: float         # m/s
    positions: np.ndarray    # (count, dim) m
    speeds: np.ndarray       # (count,) m/s


@dataclass(eq=False)
class Splash:
    speed: float                 # m/s: spray is faster than this
    cluster: float               # m: side of a cluster cell
    max_events: int              # per frame
    cooldown: float              # s: a cell's quiet time after its event
    neighbour_fraction: float    # spray has fewer than this × ``full`` neighbours
    full: int                    # neighbours of a particle in the bulk at rest (lattice)
    clock: float = 0.0           # simulated time seen by the effect (s)
    events: int = 0              # splash events dispatched so far
    leaving: int = 0             # particles that left the surface in the last frame
    spray: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # sorted ids
    last: dict = field(default_factory=dict)     # cell (tuple) -> clock of its last event


class Splashes(esper.Processor):
    """Once a frame: the particles that left the surface, clustered, throttled, queued."""
    name = "splash"
    effect = "splash"
    sleeping_rows = True     # reads the awake rows only: a sleeping one is not spray (systems/sleep.py)
    stage = FRAME
    requires = (Fluid, Splash, Position, Velocity, FluidNeighbours, BoundaryNeighbours,
                ParticleId, Domain)

    @staticmethod
    def attach(sim, speed=2.0, cluster=0.2, max_events=8, cooldown=0.25,
               neighbour_fraction=0.5):
        """Splash events on the body (Simulation.add_effect("splash", ...)); replaces one
        already there."""
        speed = checks.number("speed", speed, positive=True)
        cluster = checks.number("cluster", cluster, positive=True)
        max_events = checks.integer("max_events", max_events, minimum=1)
        cooldown = checks.number("cooldown", cooldown, non_negative=True)
        fraction = checks.number("neighbour_fraction", neighbour_fraction, positive=True,
                                 maximum=1.0)
        _, r = lattice_sites(sim.spacing, sim.h, sim.dim)
        full = int(np.count_nonzero(r <= sim.h * (1.0 + 1e-9)))
        splash = Splash(speed, cluster, max_events, cooldown, fraction, full)
        with sim._body.in_world():
            outbox_of_world()
        sim.attach(splash)
        return splash

    def process(self, dt):
        outbox = outbox_of_world()
        for ent, (fluid, splash, pos, vel, nbrs, walls, ids, domain) in esper.get_components(
                *self.requires):
            splash.clock += dt
            # plain PBF leaves lists of its sort of x*: list k is row order[k]'s (grid.indirect)
            grid = esper.try_component(ent, CellGrid)
            indirect = grid is not None and grid.indirect
            order = grid.order if indirect else NO_ORDER
            rows = np.sort(spray_rows(pos.data, vel.data, fluid.awake, nbrs.index, nbrs.count,
                                      walls.count, order, indirect,
                                      splash.neighbour_fraction * splash.full, splash.speed ** 2))
            spray = ids.data[rows]
            leaving = rows[~np.isin(spray, splash.spray, assume_unique=True)]
            splash.spray = np.sort(spray)
            splash.leaving = len(leaving)
            for event in throttle(splash, pos.data[leaving], vel.data[leaving], domain.lo):
                outbox.queue(EVENT, splash, event)
                splash.events += 1


def throttle(splash: Splash, x, v, origin) -> list[SplashEvent]:
    """The frame's events from the leaving particles at ``x`` with velocities ``v``: one per
    cluster cell out of its cooldown, the most populous first, at most ``max_events``."""
    quiet = splash.clock - splash.cooldown * (1.0 - 1e-9)
    splash.last = {cell: t for cell, t in splash.last.items() if t > quiet}
    if len(x) == 0:
        return []
    cells = np.floor((np.asarray(x, np.float64) - origin) / splash.cluster).astype(np.int64)
    keys, which, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    which = which.reshape(-1)
    order = np.argsort(-counts, kind="stable")
    events = []
    for k in order:
        cell = tuple(int(c) for c in keys[k])
        if cell in splash.last:
            continue
        members = which == k
        xs = np.asarray(x[members], np.float64)
        vs = np.asarray(v[members], np.float64)
        speeds = np.sqrt((vs * vs).sum(axis=1))
        events.append(SplashEvent(xs.mean(axis=0), vs.mean(axis=0), int(counts[k]),
                                  float(speeds.max()), xs, speeds))
        splash.last[cell] = splash.clock
        if len(events) == splash.max_events:
            break
    return events


NO_ORDER = np.zeros(0, np.int32)


@numba.njit(cache=True)
def spray_rows(pos, vel, n, index, count, wall_count, order, indirect, fewer_than, speed2):
    """Rows 0..n−1 that are spray: fewer than ``fewer_than`` fluid and wall neighbours (self
    included), |v|² > ``speed2``, and moving away from the centre of their fluid neighbours.
    With ``indirect`` the lists are in sorted order: list s and its entries j are rows
    ``order[s]`` and ``order[j]``. Serial."""
    dim = pos.shape[1]
    rows = np.empty(n, np.int64)
    k = 0
    for s in range(n):
        i = order[s] if indirect else s
        c = count[s]
        if c + wall_count[s] >= fewer_than:
            continue
        v2 = 0.0
        for d in range(dim):
            v2 += np.float64(vel[i, d]) * vel[i, d]
        if v2 <= speed2:
            continue
        if c > 1:
            away = 0.0
            for d in range(dim):
                centre = 0.0
                for q in range(c):
                    j = order[index[s, q]] if indirect else index[s, q]
                    centre += pos[j, d]
                away += vel[i, d] * (pos[i, d] - centre / c)
            if away <= 0.0:
                continue
        rows[k] = i
        k += 1
    return rows[:k]
