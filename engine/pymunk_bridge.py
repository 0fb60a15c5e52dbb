"""The pymunk bridge (2D, the optional extra ``flot[pymunk]``): a pymunk game's bodies float.

    import pymunk
    from engine.pymunk_bridge import couple

    coupling = couple(sim, space, scale=100.0, y_down=True)   # pixels, y down
    while running:
        coupling.step(1 / 60)          # the water and the pymunk space, one frame

or, in a game's own esper world, ``coupling.embed()`` once and ``esper.process(1 / 60)`` each
frame (``PymunkStep``, the one processor that steps both, in order).

``couple`` turns every shape of the space's dynamic and kinematic bodies into an external
Flot body (engine/bodies.py): its collider read with ``Poly.get_vertices`` (a ``Poly.radius``
rounds its corners: the outline grows by it, each corner an arc of ``ARC_POINTS``) and
``Circle.radius``/``Circle.offset``, its boundary particles sampled like any body's. pymunk
integrates those bodies, not Flot: Flot sums the water's push (pressure, drag, push-out) on
each shape into one impulse and one angular impulse and hands them back, divided by the
step, with ``Body.apply_force_at_world_point`` (the angular part as a couple of two opposite
forces), so pymunk's contacts see the push as they see gravity. Between pymunk's steps
Flot moves a body as pymunk will (symplectic Euler with gravity and the water's push, no
contacts), and takes pymunk's pose again at the next step.
pymunk keeps gravity, contacts, stacking and joints. Static shapes (``Circle``, ``Poly``,
``Segment``, the last as a rectangle at least h thick) become obstacles, so the water stands
on the game's level; kinematic bodies push the water and take nothing back.

How the clocks meet: a round reads pymunk's poses, steps the water, applies the water's
push and steps the space. ``step(frame_dt)`` runs as many rounds of frame_dt/n as the
water needs substeps (``sim.substep_length``), so pymunk steps with each substep, as Flot's own
bodies do; ``split=1`` steps pymunk once a frame with the frame's summed push, which then
reaches the body a frame late (docs/bodies.md measures both).

Units: pymunk lengths are ``scale`` units per metre (pixels, say), with y up or, with
``y_down``, down from the domain's top; its masses are ``mass_scale`` kg per unit (per metre
of depth, as all of Flot's 2D masses). Replays do not record pymunk's state.
"""
import math
from dataclasses import dataclass

import esper
import numpy as np
import pymunk

from engine import bodies as rigid
from engine.world import WorldSwitch
from systems.core import checks
from systems.rigid_body import EXTERNAL, KINEMATIC, RigidBodies

ARC_POINTS = 4           # points on each rounded corner of a Poly with a radius


def rounded(points, radius):
    """The convex outline ``points`` (either winding) grown by ``radius``: each edge moved out
    by it, each corner an arc of ARC_POINTS points between the two edges' normals."""
    p = np.asarray(points, float)
    if radius <= 0.0:
        return p
    x, y = p[:, 0], p[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        p = p[::-1]                                   # counter-clockwise: outward is right
    edge = np.roll(p, -1, axis=0) - p
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.hypot(edge[:, 0], edge[:, 1])[:, None]
    out = []
    for k in range(len(p)):
        a = math.atan2(*normal[k - 1][::-1])          # the edge before the corner, then after
        b = math.atan2(*normal[k][::-1])
        b += 2 * math.pi if b < a else 0.0
        for t in np.linspace(a, b, ARC_POINTS):
            out.append(p[k] + radius * np.array([math.cos(t), math.sin(t)]))
    return np.array(out)


@dataclass
class _Link:
    """One pymunk shape and the Flot body that stands for it."""
    body: pymunk.Body
    shape: pymunk.Shape
    flot: rigid.Body
    centre: np.ndarray          # the Flot body's centre in the pymunk body's frame (Flot m)


class PymunkCoupling:
    """The link between one Simulation and one ``pymunk.Space`` (module docstring)."""

    def __init__(self, sim, space: pymunk.Space, scale: float = 1.0, y_down: bool = False,
                 mass_scale: float = 1.0, drag=None, walls: bool = False):
        if sim.dim != 2:
            raise ValueError("the pymunk bridge is 2D: the simulation has dim=3")
        if not isinstance(space, pymunk.Space):
            raise TypeError(f"space must be a pymunk.Space, got {type(space).__name__}")
        for name, value in (("scale", scale), ("mass_scale", mass_scale)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        self.sim, self.space = sim, space
        self.scale, self.y_down, self.mass_scale, self.drag = float(scale), bool(y_down), float(mass_scale), drag
        self.links: list[_Link] = []
        self._processors: list[PymunkStep] = []
        self.obstacles = 0
        if walls:
            self._add_walls()
        for shape in list(space.static_body.shapes) + [
                s for b in space.bodies if b.body_type == pymunk.Body.STATIC for s in b.shapes]:
            self._add_static(shape)
        for body in space.bodies:
            if body.body_type != pymunk.Body.STATIC:
                self.add(body)

    # --- units ---------------------------------------------------------------------------
    def to_flot(self, p):
        """A pymunk point (its units, its y) → Flot metres."""
        lo, hi = self.sim.domain
        x, y = p[0] / self.scale, p[1] / self.scale
        return np.array([lo[0] + x, hi[1] - y if self.y_down else lo[1] + y])

    def to_pymunk(self, x):
        """A Flot point (m) → pymunk's units and y."""
        lo, hi = self.sim.domain
        y = (hi[1] - x[1]) if self.y_down else (x[1] - lo[1])
        return pymunk.Vec2d((x[0] - lo[0]) * self.scale, y * self.scale)

    def _vector(self, v):
        """A pymunk direction or velocity → Flot's (no offset)."""
        return np.array([v[0], -v[1] if self.y_down else v[1]]) / self.scale

    def _turn(self, a):
        """An angle or angular velocity, pymunk's sense → Flot's (counter-clockwise)."""
        return -a if self.y_down else a

    # --- shapes ----------------------------------------------------------------------------
    def _collider(self, shape):
        """(add_body keywords, in the pymunk body's frame converted to Flot m) of a shape."""
        if isinstance(shape, pymunk.Circle):
            return dict(shape="circle", radius=shape.radius / self.scale), self._vector(shape.offset)
        if isinstance(shape, pymunk.Poly):
            points = rounded([self._vector(v) for v in shape.get_vertices()],
                             shape.radius / self.scale)
            return dict(shape="polygon", points=[tuple(v) for v in points]), np.zeros(2)
        raise ValueError(f"shape: a {type(shape).__name__} on a moving body cannot float "
                         f"(circles and polygons can)")

    def add(self, body: pymunk.Body):
        """Couple one dynamic or kinematic pymunk body (each of its shapes a Flot body)."""
        if body.body_type == pymunk.Body.STATIC:
            raise ValueError("body: a static body is a wall, not a floating body")
        if not body.shapes:
            raise ValueError(f"body: the pymunk body at {tuple(body.position)} has no shape")
        dynamic = body.body_type == pymunk.Body.DYNAMIC
        if dynamic and not (math.isfinite(body.mass) and body.mass > 0):
            raise ValueError(f"mass: the pymunk body at {tuple(body.position)} has mass "
                             f"{body.mass!r}; give it a mass or its shapes a density")
        shapes = list(body.shapes)           # in the order they were made: deterministic
        colliders = [self._collider(s) for s in shapes]       # all checked before any is added
        share = 1.0 / len(shapes)
        mass = body.mass * self.mass_scale * share if dynamic else 1.0
        moment = (body.moment * self.mass_scale * share / self.scale ** 2
                  if dynamic and math.isfinite(body.moment) else None)
        origin, angle = self.to_flot(body.position), self._turn(body.angle)
        before, links = self.sim.snapshot(), len(self.links)
        try:
            for shape, (keywords, offset) in zip(shapes, colliders):
                c, s = math.cos(angle), math.sin(angle)
                position = origin + (c * offset[0] - s * offset[1], s * offset[0] + c * offset[1])
                flot = rigid.add_body(self.sim, mass=mass, inertia=moment, position=position,
                                      angle=angle, drag=self.drag,
                                      external=EXTERNAL if dynamic else KINEMATIC, **keywords)
                centre = flot.position - origin
                local = np.array([c * centre[0] + s * centre[1], -s * centre[0] + c * centre[1]])
                self.links.append(_Link(body, shape, flot, local))
        except (ValueError, TypeError):
            self.sim.restore(before)          # the water removed for the shapes added comes back
            del self.links[links:]
            raise
        self.pull()

    def remove(self, body: pymunk.Body):
        """Uncouple ``body``: its Flot bodies leave the water."""
        for link in [k for k in self.links if k.body is body]:
            rigid.remove_body(self.sim, link.flot)
            self.links.remove(link)

    def _add_static(self, shape):
        body = shape.body

        def world(v):
            return self.to_flot(body.local_to_world(v))
        if isinstance(shape, pymunk.Circle):
            self.sim.add_effect("obstacle", shape="circle", centre=tuple(world(shape.offset)),
                                radius=shape.radius / self.scale)
        elif isinstance(shape, pymunk.Poly):
            outline = rounded([world(v) for v in shape.get_vertices()], shape.radius / self.scale)
            self.sim.add_effect("obstacle", shape="polygon", points=[tuple(v) for v in outline])
        elif isinstance(shape, pymunk.Segment):
            a, b = world(shape.a), world(shape.b)
            t = b - a
            length = float(np.hypot(*t))
            if length == 0.0:
                return
            n = np.array([-t[1], t[0]]) / length
            half = 0.5 * max(2.0 * shape.radius / self.scale, 1.01 * self.sim.h)
            lo, hi = self.sim.domain
            corners = [a - half * n, b - half * n, b + half * n, a + half * n]
            if all(np.any(p < lo) or np.any(p > hi) for p in (a, b)) or self._on_wall(a, b):
                return          # the domain's own walls already hold the water there
            self.sim.add_effect("obstacle", shape="polygon", points=[tuple(p) for p in corners])
        else:
            raise ValueError(f"shape: a static {type(shape).__name__} cannot be a wall")
        self.obstacles += 1

    def _add_walls(self):
        """The domain's four walls as static segments of the space (thick: 1 m beyond)."""
        lo, hi = self.sim.domain
        r = self.scale                       # a 1 m radius: nothing tunnels through
        corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
        out = [np.array(c, float) for c in corners]
        centre = 0.5 * (lo + hi)
        for a, b in zip(out, out[1:] + out[:1]):
            mid = 0.5 * (a + b)
            push = (mid - centre) / np.abs(mid - centre).max() * 1.0     # 1 m outward
            seg = pymunk.Segment(self.space.static_body, self.to_pymunk(a + push),
                                 self.to_pymunk(b + push), r)
            seg.friction = 0.5
            self.space.add(seg)

    def _on_wall(self, a, b):
        """Whether the segment a–b lies along one of the domain's walls (within h)."""
        lo, hi = self.sim.domain
        near = self.sim.h
        return any(abs(a[d] - w) <= near and abs(b[d] - w) <= near
                   for d in range(2) for w in (lo[d], hi[d]))

    # --- the frame ---------------------------------------------------------------------------
    def pull(self):
        """Give each Flot body its pymunk body's pose and velocity (at the Flot centre)."""
        rows = self.sim.components_of(RigidBodies)
        for link in self.links:
            k = rows.row(link.flot.id)
            b = link.body
            angle = self._turn(b.angle)
            c, s = math.cos(angle), math.sin(angle)
            x = self.to_flot(b.position) + (c * link.centre[0] - s * link.centre[1],
                                            s * link.centre[0] + c * link.centre[1])
            rows.position[k] = x
            rows.angle[k] = angle
            rows.velocity[k] = self._vector(b.velocity_at_world_point(self.to_pymunk(x)))
            rows.omega[k] = self._turn(b.angular_velocity)
        if self.links:
            rigid.place_all(self.sim)

    def push(self, dt=None):
        """Hand the impulses the water gave since the last push to the dynamic pymunk bodies:
        as forces (impulse / ``dt``) for the ``space.step(dt)`` that follows, or, without
        ``dt``, as impulses at once. A force enters pymunk's velocity update with gravity,
        where its contacts see it; an impulse reaches the position first, and a heavy box
        on pymunk's floor sank into it (docs/bodies.md)."""
        rows = self.sim.components_of(RigidBodies)
        for link in self.links:
            k = rows.row(link.flot.id)
            j, ang = rows.frame_impulse[k].copy(), float(rows.frame_angular_impulse[k])
            rows.frame_impulse[k] = 0.0
            rows.frame_angular_impulse[k] = 0.0
            if link.body.body_type != pymunk.Body.DYNAMIC:
                continue
            units = self.scale / self.mass_scale / (1.0 if dt is None else dt)
            apply = (link.body.apply_impulse_at_world_point if dt is None
                     else link.body.apply_force_at_world_point)
            at = self.to_pymunk(rows.position[k])
            apply((j[0] * units, (-j[1] if self.y_down else j[1]) * units), at)
            turn = self._turn(ang) * units * self.scale / 2.0       # a couple, arms of 1 unit
            apply((0.0, turn), at + (1.0, 0.0))
            apply((0.0, -turn), at - (1.0, 0.0))

    def step(self, frame_dt: float, split=None):
        """One frame of water and pymunk, as ``split`` rounds of pull, ``sim.step``, push,
        ``space.step`` of frame_dt/split each. ``split=None`` (the default) takes as many
        rounds as the water needs substeps now (``sim.substep_length``), so pymunk steps
        with each substep and feels each substep's push; ``split=1`` steps it once a frame with
        the frame's push (cheaper, a frame late: docs/bodies.md)."""
        if split is None:
            split = min(max(math.ceil(frame_dt / self.sim.substep_length - 1e-9), 1),
                        self.sim.max_substeps)
        if not (isinstance(split, int) and split >= 1):
            raise ValueError(f"split must be None or an int ≥ 1, got {split!r}")
        dt = frame_dt / split
        for _ in range(split):
            self.pull()
            self.sim.step(dt)
            self.push(dt)
            self.space.step(dt)
        return split

    def embed(self, priority: int = 0) -> "PymunkStep":
        """Put the fluid into the caller's current esper world (as ``engine.embed`` does) with
        one processor, at ``priority``, that steps the water and the pymunk space in order
        (``step``) once per ``esper.process(frame_dt)``; returns it. ``close()`` takes both
        out again."""
        processor = PymunkStep(self)
        self.sim._body.embed_in_current_world(processor, checks.integer("priority", priority))
        self._processors.append(processor)
        return processor

    def close(self):
        """Take the embedded processors out of the game's worlds and close the simulation."""
        for processor in self._processors:
            for world in esper.list_worlds():
                with WorldSwitch(world):
                    if processor in esper._processors:     # by instance, as engine.body does
                        esper._processors.remove(processor)
        self._processors = []
        self.sim.close()

    def flot_bodies(self, body: pymunk.Body) -> list:
        """The Flot bodies standing for ``body``'s shapes (``sim.submerged_fraction`` reads them)."""
        return [k.flot for k in self.links if k.body is body]


class PymunkStep(esper.Processor):
    """A game world's processor for a coupled simulation: each ``esper.process(frame_dt)``
    runs ``coupling.step(frame_dt)`` — the water's substeps and pymunk's steps, in order."""

    def __init__(self, coupling: PymunkCoupling):
        self.coupling = coupling

    def process(self, frame_dt=None, *args, **kwargs):
        if not isinstance(frame_dt, (int, float)) or isinstance(frame_dt, bool):
            frame_dt = self.coupling.sim.processor.frame_dt     # esper.process() with no dt
        if frame_dt > 0.0:                                      # 0: a paused game
            self.coupling.step(float(frame_dt))


def couple(sim, space, scale: float = 1.0, y_down: bool = False, mass_scale: float = 1.0,
           drag=None, walls: bool = False) -> PymunkCoupling:
    """Make ``space``'s dynamic and kinematic bodies float in ``sim`` and its static shapes
    walls (module docstring). ``scale``: pymunk units per metre; ``y_down``: pymunk's y
    points down from the domain's top; ``mass_scale``: kg per pymunk mass unit; ``drag``:
    the water's viscosity on them (default the water's); ``walls``: add the domain's walls to
    the space as static segments, so its bodies rest on the pool's floor."""
    return PymunkCoupling(sim, space, scale, y_down, mass_scale, drag, walls)
