"""Warm-up: compile the kernels a scene will run in another process, behind a loading screen.

A fresh process with an empty numba cache compiles every kernel its first frame runs, one at
a time: the stirred 20,000-particle pool (fast preset) spends about 24 s of its first step
compiling, 11 s of it PBF's two pair passes (``python -m demo.bench --targets``, item 5, lists
where it goes). ``engine.warm_up(scene, **overrides)`` starts a separate Python process that
builds a small version of the scene (the same dimension, solver, float type and effects, so
the same kernel signatures) and steps it two frames, so that every kernel lands in numba's
on-disk cache (all of Flot's kernels are ``cache=True``). It returns at once with a handle.

A process, not a thread: numba compiles while holding the GIL, so a thread would stall the
game's loading screen, where a process leaves it its own core. When the game's Simulation first
steps, each kernel the warm-up has finished loads from the cache in milliseconds. One it has not
reached yet the game compiles itself, as it would without a warm-up; both processes then
write the same cache entry, which numba replaces whole. So a warm-up can only save time. The
child runs with one numba thread (``FLOT_THREADS=1``): the code numba compiles is the same
for any thread count, and the game keeps the other cores.

``python -c "import engine; engine.warm_up('pool', preset='fast').wait()"`` does the same from
a shell (an install script, a game's launcher).
"""
import inspect
import json
import os
import subprocess
import sys
import time

from . import scenes

SMALL = 1000            # particles of the warmed-up scene, where its builder takes a count


class WarmUp:
    """A running warm-up: ``done()`` without waiting, ``wait()`` until it ends."""

    def __init__(self, process: subprocess.Popen, started: float):
        self.process = process
        self.started = started
        self.seconds: float | None = None     # wall seconds it took, once ended

    def done(self) -> bool:
        """Whether it has ended (successfully or not)."""
        if self.process.poll() is None:
            return False
        if self.seconds is None:
            self.seconds = time.perf_counter() - self.started
        return True

    def wait(self, timeout: float | None = None) -> bool:
        """Wait (at most ``timeout`` s); True if it ended and compiled everything it ran.
        A warm-up that failed leaves the game no worse off: it compiles what it needs itself."""
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return False
        self.done()
        return self.process.returncode == 0

    def error(self) -> str:
        """What the ended warm-up printed on stderr ('' while it runs or if it printed nothing)."""
        if not self.done() or self.process.stderr is None:
            return ""
        return self.process.stderr.read().decode(errors="replace")


def warm_up(scene: str = "pool", /, **overrides) -> WarmUp:
    """Start compiling the kernels of ``scenes.build(scene, **overrides)`` in a background
    process (at ``SMALL`` particles where the scene's builder takes ``particles``). The
    arguments must be JSON (numbers, strings, lists); they are checked here, before it starts."""
    known = set(scenes.names())
    if scene not in known and not str(scene).endswith(".toml"):
        raise ValueError(f"unknown scene {scene!r}; known: {sorted(known)}")
    try:
        encoded = json.dumps(overrides)
    except TypeError as e:
        raise TypeError(f"warm_up: the overrides must be JSON values ({e})") from None
    env = dict(os.environ, FLOT_THREADS="1")
    code = "import sys; from engine.warm_up import run; run(sys.argv[1], sys.argv[2])"
    process = subprocess.Popen([sys.executable, "-c", code, str(scene), encoded], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return WarmUp(process, time.perf_counter())


def run(scene: str, encoded: str) -> None:
    """The child's work: build the scene (``encoded``: its overrides as JSON) small, step it
    two frames."""
    overrides = json.loads(encoded)
    builder = scenes.SCENES.get(scene)
    if builder is not None and "particles" in inspect.signature(builder).parameters:
        overrides["particles"] = min(int(overrides.get("particles", SMALL)), SMALL)
    sim = scenes.build(scene, **overrides)
    for _ in range(2):
        sim.step(1 / 60)
    sim.close()
