"""What a game asks of and does to the water, beyond building and stepping it: queries,
impulses, triggers, snapshots. ``Simulation`` inherits these; each is a one-line hand-off to
the module that owns it, so this file stays a table of contents.

* queries — ``engine.queries`` (SPH interpolation at arbitrary points through the neighbour grid);
* impulses — the ``impulse`` and ``blast`` effects (systems/impulse.py, systems/blast.py),
  queued and applied at the start of the next substep;
* triggers — the ``trigger`` effect (systems/trigger.py): regions that dispatch esper events
  ``fluid_entered`` / ``fluid_left`` in the caller's world after the frame;
* snapshots — ``engine.snapshot`` (in memory, and versioned ``.npz`` files);
* replay — ``engine.replay`` (the inputs of every frame, recorded and played back);
* floating bodies — ``engine.bodies`` (systems/rigid_body.py, systems/body_coupling.py).
"""
from systems.core.regions import Ball, Box
from systems.registry import EFFECTS

from . import bodies as rigid
from . import queries
from . import replay as replays
from . import snapshot as snapshots
from .replay import recorded


class GameAPI:
    """Mixin of ``engine.simulation.Simulation``: see the module docstring."""

    _recording: "replays.InputLog | None" = None

    # --- queries -------------------------------------------------------------------------
    def sample(self, points) -> queries.Sample:
        """Density (kg/m³), velocity (m/s), pressure (Pa) and wetness (0 in air, 1 in the
        bulk) at each of the (M, dim) ``points``, Shepard-normalised SPH interpolation of the
        particles within h; points with no particle within h read 0 (velocity 0, wetness 0).
        Costs O(M × neighbours), not O(N)."""
        return queries.sample(self, points)

    def surface_height(self, x):
        """Height (m) of the free surface above each ``x`` (2D: (M,) x; 3D: (M, 2) (x, z)):
        the highest level where the wetness crosses ½, NaN where there is no water."""
        return queries.surface_height(self, x)

    def amount_in(self, region) -> queries.Amount:
        """Count, rest volume (m³; m² in 2D), mass (kg) and mean velocity (m/s) of the
        particles whose centres lie in ``region`` (a Box, Circle or Sphere)."""
        return queries.amount_in(self, region)

    # --- impulses ------------------------------------------------------------------------
    @recorded
    def apply_impulse(self, region, delta_v):
        """Add ``delta_v`` (m/s) to the velocity of every particle in ``region`` at the start
        of the next substep. Several impulses in one frame all apply, in order."""
        return EFFECTS["impulse"].attach(self, region=region, delta_v=delta_v)

    @recorded
    def blast(self, centre, radius: float, strength: float):
        """A radial kick at the start of the next substep: particles within ``radius`` m of
        ``centre`` gain ``strength`` (m/s) × (1 − r/radius) away from it."""
        return EFFECTS["blast"].attach(self, centre=centre, radius=radius, strength=strength)

    # --- triggers ------------------------------------------------------------------------
    def add_trigger(self, region, threshold: float, **params):
        """A trigger over ``region``: after each frame it records the fluid inside, and it
        dispatches ``fluid_entered`` / ``fluid_left`` (esper events, in the caller's world)
        when the rest volume inside crosses ``threshold`` m³ (m² in 2D); see
        systems/trigger.py for the hysteresis and the handlers' arguments. Returns it."""
        return EFFECTS["trigger"].attach(self, region=region, threshold=threshold, **params)

    def remove_trigger(self, trigger):
        """Delete ``trigger`` (as returned by ``add_trigger``)."""
        EFFECTS["trigger"].remove(self, trigger)

    # --- floating bodies -----------------------------------------------------------------
    @recorded
    def add_body(self, shape: str, size=None, radius=None, points=None, density=None,
                 mass=None, position=None, angle: float = 0.0, velocity=None,
                 angular_velocity=None, restitution: float = 0.2, friction: float = 0.5,
                 drag=None, orientation=None) -> "rigid.Body":
        """A rigid body the water pushes and that pushes the water (docs/bodies.md). 2D:
        ``shape`` "box" (``size`` (w, h)), "circle" (``radius``) or "polygon" (``points``, a
        convex outline in the body frame about ``position``) at ``angle`` (rad). 3D: "sphere"
        (``radius``) or "box" (``size`` (x, y, z)) at ``orientation`` (a quaternion (w, x, y,
        z); ``angular_velocity`` a vector). With ``density`` (kg/m³) or ``mass``, at
        ``position`` (its centre of mass; a polygon's is its centroid). ``restitution`` and
        ``friction`` are its contacts with the walls; ``drag`` the viscosity (Pa·s) between it
        and the water (default the water's). The fluid inside it is removed. Returns its
        handle; bad input raises, naming the argument, and changes nothing."""
        return rigid.add_body(self, shape, size, radius, points, density, mass, position, angle,
                              velocity, angular_velocity, restitution, friction, drag,
                              orientation=orientation)

    @recorded
    def remove_body(self, body: "rigid.Body"):
        """Take ``body`` (from ``add_body``) out of the simulation."""
        rigid.remove_body(self, body)

    @recorded
    def drive_body(self, body: "rigid.Body", action: str, value, point=None):
        """What a body's handle does when the game pushes it (``action``: "velocity",
        "angular_velocity", "apply_force" or "apply_impulse" with its ``value`` and world
        ``point``): one method, so that a recording holds every push."""
        body._drive(action, value, point)

    @property
    def bodies(self) -> "list[rigid.Body]":
        """Handles of the floating bodies, in the order they were added."""
        return rigid.bodies(self)

    def submerged_fraction(self, body: "rigid.Body") -> float:
        """Share (0–1) of ``body``'s area (volume, 3D) below the local water surface:
        ``surface_height`` just beyond each side of the body, joined by a straight line (a
        plane) across it."""
        return rigid.submerged_fraction(self, body)

    # --- snapshots -----------------------------------------------------------------------
    def snapshot(self) -> snapshots.Snapshot:
        """The whole state, copied in memory (for rollback and checkpoints): ``restore`` it
        to continue exactly as from here."""
        return snapshots.take(self)

    def restore(self, snap: snapshots.Snapshot):
        """Put the state of ``snap`` (from ``snapshot()`` of this simulation or one built
        the same way) back."""
        snapshots.restore(self, snap)

    def save(self, path):
        """Write the whole state to ``path``, a versioned ``.npz`` (``Simulation.load``)."""
        snapshots.save(self, path)

    @classmethod
    def load(cls, path):
        """A Simulation continued from a file ``save`` wrote: bit for bit as the saved one
        would have continued. A file that is not one raises ``engine.SnapshotError``."""
        return snapshots.load(cls, path)


    # --- replay --------------------------------------------------------------------------
    def record_inputs(self) -> "replays.InputLog":
        """Start recording: a snapshot of now, then every step, stirrer move, impulse, effect
        and fluid added, in order (engine/replay.py). Returns the log, which grows until
        ``stop_recording``; ``engine.replay.replay(log, Simulation)`` plays it back."""
        self._recording = replays.InputLog(self.snapshot())
        return self._recording

    def stop_recording(self) -> "replays.InputLog | None":
        """Stop recording; returns the log (None if none was running)."""
        log, self._recording = self._recording, None
        return log


__all__ = ["GameAPI", "Box", "Ball"]
