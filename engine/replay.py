"""Replay: the inputs a game gave the water, frame by frame, and playing them back.

``log = sim.record_inputs()`` starts a recording: the log takes a snapshot of the state now and
then appends every call of a recorded method (``RECORDED``: each frame's ``step(frame_dt)``,
stirrer moves, impulses and blasts, effects added, gravity changed, fluid added, bodies
added, removed and pushed) with its
arguments, after the call succeeded. ``replay(log)`` builds a Simulation from the snapshot and
makes the same calls in the same order; since a step is a pure function of the state and its
inputs (the same bits whatever the thread count: docs/physics.md, determinism), the replayed
state is bit-identical to the recorded one. A log is saved as one ``.npz`` (the snapshot's
arrays and the calls as JSON) and read back with the snapshot's checks, ``allow_pickle=False``.

Arguments are stored as JSON: numbers (a float's repr round-trips exactly), strings, lists,
regions and materials by their fields. A call whose argument has no such form (a callable,
as ``remove_particles`` takes) raises a TypeError while recording, instead of a replay that
silently differs. Triggers are not recorded: they observe the water and change nothing in it.
The stepper's decisions from the clock (a frame budget's quality level and substep cap) are
written into each ``step`` call, and a replay repeats them instead of asking its own clock.
"""
import dataclasses
import functools
import hashlib
import inspect
import json
import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from systems.core.materials import FluidMaterial
from systems.core.regions import Ball, Box

from . import snapshot as snapshots
from .bodies import Body

VERSION = 1
F = TypeVar("F", bound=Callable[..., Any])


def recorded(method: F, decisions: Callable[[Any], dict] | None = None) -> F:
    """Decorate a Simulation method whose calls a recording must hold: while ``sim`` records,
    each successful call is appended to its log with its arguments, and with the keywords
    ``decisions(sim)`` gives after it: what the call chose from the clock (``deciding``)."""
    signature = inspect.signature(method)
    name = method.__name__

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        log = self._recording
        if log is None:
            return method(self, *args, **kwargs)
        positional, keywords = arguments_of(signature.bind(self, *args, **kwargs))
        self._recording = None          # a recorded method that calls another records once
        try:
            result = method(self, *args, **kwargs)
        finally:
            self._recording = log
        if decisions is not None:
            keywords.update(decisions(self))
        log.calls.append([name, positional, keywords])
        return result
    return wrapper  # type: ignore[return-value]


def deciding(decisions: Callable[[Any], dict]) -> Callable[[F], F]:
    """``recorded``, with the decisions a call made from the clock written into its keywords,
    so that a replay makes the same ones: ``step``'s frame budget (engine/frame_budget.py)."""
    return lambda method: recorded(method, decisions)


def arguments_of(bound: inspect.BoundArguments) -> tuple[list, dict]:
    """The encoded (positional-only, keyword) arguments of a bound call, ``self`` left out:
    a ``**params`` dict spread into the keywords, as the call will take them back."""
    positional: list = []
    keywords: dict = {}
    for key, value in list(bound.arguments.items())[1:]:
        kind = bound.signature.parameters[key].kind
        if kind is inspect.Parameter.POSITIONAL_ONLY:
            positional.append(encode(key, value))
        elif kind is inspect.Parameter.VAR_POSITIONAL:
            positional.extend(encode(key, v) for v in value)
        elif kind is inspect.Parameter.VAR_KEYWORD:
            keywords.update({k: encode(k, v) for k, v in value.items()})
        else:
            keywords[key] = encode(key, value)
    return positional, keywords


def encode(name, value):
    """``value`` as JSON-able data that ``decode`` turns back into an equal argument."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{name}: a recorded argument must be finite, got {value}")
        return value
    if isinstance(value, Box):
        return {"__box__": [encode(name, value.lo), encode(name, value.hi)]}
    if isinstance(value, Ball):
        return {"__ball__": [encode(name, value.centre), encode(name, value.radius)]}
    if isinstance(value, Body):
        return {"__body__": value.id}
    if isinstance(value, FluidMaterial):
        return {"__material__": dataclasses.asdict(value)}
    if isinstance(value, dict):
        return {"__dict__": {str(k): encode(f"{name}.{k}", v) for k, v in value.items()}}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [encode(name, v) for v in value]
    raise TypeError(f"{name}: a {type(value).__name__} cannot be recorded for a replay "
                    "(only numbers, strings, sequences, regions and materials can)")


def decode(value, sim=None):
    """The argument ``encode`` stored (a body's handle is ``sim``'s)."""
    if isinstance(value, list):
        return [decode(v, sim) for v in value]
    if isinstance(value, dict):
        if len(value) != 1:
            raise snapshots.SnapshotError(f"inputs: an encoded argument has one key, got {sorted(value)}")
        (key, inner), = value.items()
        if key == "__body__" and isinstance(inner, int):
            return Body(sim, inner)
        if key == "__box__":
            return Box(*inner)
        if key == "__ball__":
            return Ball(*inner)
        if key == "__material__":
            return FluidMaterial(**inner)
        if key == "__dict__":
            return {k: decode(v, sim) for k, v in inner.items()}
        raise snapshots.SnapshotError(f"inputs: unknown encoded argument {key!r}")
    return value


class InputLog:
    """A recording: the state it started from and the calls made since, in order."""

    def __init__(self, start: snapshots.Snapshot, calls=None):
        self.start = start
        self.calls: list[list[Any]] = [] if calls is None else calls

    @property
    def frames(self) -> int:
        """How many ``step`` calls it holds."""
        return sum(1 for name, *_ in self.calls if name == "step")

    def save(self, path):
        """Write the log to ``path`` (an ``.npz``: the start snapshot and the calls)."""
        inputs = json.dumps({"version": VERSION, "calls": self.calls})
        snapshots.save_snapshot(self.start, path, extra={"inputs": inputs})

    @classmethod
    def load(cls, path) -> "InputLog":
        """A log ``save`` wrote; a file that is not one raises ``engine.SnapshotError``."""
        start, extra = snapshots.load_snapshot(path, extra=("inputs",))
        try:
            data = json.loads(extra["inputs"])
        except (KeyError, ValueError) as error:
            raise snapshots.SnapshotError(f"inputs: not a recorded input log ({error})") from None
        if not isinstance(data, dict) or data.get("version") != VERSION:
            raise snapshots.SnapshotError(f"inputs: unknown input-log version "
                                          f"{data.get('version') if isinstance(data, dict) else data!r}")
        calls = data.get("calls")
        if not isinstance(calls, list) or not all(
                isinstance(c, list) and len(c) == 3 and c[0] in RECORDED
                and isinstance(c[1], list) and isinstance(c[2], dict) for c in calls):
            raise snapshots.SnapshotError("inputs: calls must be [name, positional, keywords] of "
                                          f"recorded methods ({', '.join(RECORDED)})")
        return cls(start, calls)


# the Simulation methods a recording holds (each is decorated with @recorded)
RECORDED = ("step", "stir", "stop_stirring", "apply_impulse", "blast", "add_effect",
            "set_gravity", "plan_height", "add_block", "add_particles", "add_material",
            "add_body", "remove_body", "drive_body")


class Player:
    """Plays a log back frame by frame: ``sim`` is built from its start snapshot, and each
    ``frame()`` makes the calls up to and including the next ``step``."""

    def __init__(self, log: InputLog, cls):
        self.sim = snapshots.build(cls, log.start)
        self._calls = iter(log.calls)

    def frame(self) -> bool:
        """Play the next frame's calls; False when the log is over (its calls after the last
        step are made then)."""
        for name, positional, keywords in self._calls:
            getattr(self.sim, name)(*decode(positional, self.sim),
                                    **{k: decode(v, self.sim) for k, v in keywords.items()})
            if name == "step":
                return True
        return False


def replay(log: InputLog, cls, frames: int | None = None):
    """A ``cls`` (Simulation) built from ``log.start`` after playing the log back, up to its
    ``frames``-th step if given (default: all of it)."""
    player = Player(log, cls)
    played = 0
    while (frames is None or played < frames) and player.frame():
        played += 1
    return player.sim


def state_digest(sim) -> str:
    """A short hash of the particles' state (positions, velocities, ids) and the clock, to
    tell at a glance that a replay ended where the recording did."""
    digest = hashlib.sha256()
    for rows in (sim.positions, sim.velocities, sim.ids, np.array([sim.time])):
        digest.update(np.ascontiguousarray(rows).tobytes())
    return digest.hexdigest()[:16]
