"""Warm-up: compile the kernels a scene will run in another process, behind a loading screen.

A fresh process with an empty numba cache compiles every kernel its first frame runs, one at
a time: the stirred 20,000-particle pool (fast preset) spends about 24 s of its first step
compiling, 11 s of it PBF's two pair passes (``python -m demo.bench --targets``, item 5, lists
where it goes). ``engine.warm_up(scene, **overrides)`` starts a separate Python process that
builds a small version of the scene (the same dimension, solver, float type and effects, so
the same kernel signatures) and runs it, so that every kernel lands in numba's on-disk cache
(all of Flot's kernels are ``cache=True``). It returns at once with a handle.

The order splits the work with a game that starts stepping at once. The game compiles a
frame's kernels in the schedule's order, then its renderer's. The child compiles first what
the game needs last: the functions named in ``also`` (``"module:function"``, imported and
called in the child only, e.g. ``"demo.render:warm_up_kernels"``, a renderer's or the game's
own kernels), then one substep's systems in reverse order (``sim.tick``; out of order a
system may raise, after its kernel compiled), then two frames of a new copy (``sim.step``)
for whatever that left. A system with several large kernels compiles them in reverse as
well (``compile_backwards``: PBF's correction pass and finish before its λ pass). Where the
two meet, both compile the same kernel (with serial twins, below, the game waits instead).

A process, not a thread: numba compiles while holding the GIL, so a thread would stall the
game's loading screen, where a process leaves it its own core. When the game's Simulation first
steps, each kernel the warm-up has finished loads from the cache in milliseconds. One it has not
reached yet the game compiles itself, as it would without a warm-up; both processes then
write the same cache entry, which numba replaces whole. So a warm-up can only save time. The
child runs with one numba thread (``FLOT_THREADS=1``): the code numba compiles is the same
for any thread count, and the game keeps the other cores.

Serial first. On a cold cache (``cache_is_cold()``) the warm-up also makes this process run
the serial twin of every parallel kernel not yet cached, until the child ends
(systems/core/parallel.py). A twin compiles in about half the time and gives the same bits,
so the game's first frames come sooner, at one thread, and nothing it computes changes. The
child then works in three passes:
- It waits ``GAME_STARTS_S`` for the game's first twin (the game says so on the child's
  stdin). If none comes, it compiles the parallel kernels in the order above until one
  comes: a game behind a long loading screen thus finds parallel kernels.
- Then the twins of what is not cached yet, in the same order, so that the game and the
  child split that work. It claims each twin while compiling it, and the game waits for a
  claimed twin instead of compiling it too.
- Then the remaining parallel kernels.
When it ends, a thread of this process switches the kernels back to parallel, and they load
from the cache. ``serial_first=False`` keeps the parallel kernels throughout; so does a warm
cache.

``python -c "import engine; engine.warm_up('pool', preset='fast').wait()"`` does the same from
a shell (an install script, a game's launcher).
"""
import importlib
import inspect
import json
import os
import signal
import subprocess
import sys
import threading
import time

from systems.core import parallel
from systems.core.grid import build_neighbour_lists

from . import scenes

SMALL = 1000            # particles of the warmed-up scene, where its builder takes a count
# how long the child waits for the game's first twin before it compiles parallel kernels: a
# game that steps at once runs one sooner (the 20k pool: 1.0–1.3 s after warm_up())
GAME_STARTS_S = 2.0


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

    def stop(self):
        """End it now if it still runs (a game that quits first): numba writes each cache entry
        whole, so what it had compiled stays cached."""
        if self.process.poll() is None:
            self.process.terminate()
            self.process.wait()

    def error(self) -> str:
        """What the ended warm-up printed on stderr ('' while it runs or if it printed nothing)."""
        if not self.done() or self.process.stderr is None:
            return ""
        return self.process.stderr.read().decode(errors="replace")


def warm_up(scene: str = "pool", /, *, also: tuple[str, ...] = (), serial_first: bool = True,
            **overrides) -> WarmUp:
    """Start compiling the kernels of ``scenes.build(scene, **overrides)`` in a background
    process (at ``SMALL`` particles where the scene's builder takes ``particles``), and of the
    ``also`` functions ("module:function", called first). The overrides must be JSON
    (numbers, strings, lists); the arguments are checked here, before it starts. With
    ``serial_first`` on a cold cache, this process runs the kernels' serial twins until the
    warm-up ends (the module's docstring)."""
    known = set(scenes.names())
    if scene not in known and not str(scene).endswith(".toml"):
        raise ValueError(f"unknown scene {scene!r}; known: {sorted(known)}")
    for name in also:
        if not isinstance(name, str) or name.count(":") != 1 or not all(name.split(":")):
            raise ValueError(f"warm_up: also takes 'module:function' names, got {name!r}")
    try:
        encoded = json.dumps(overrides)
    except TypeError as e:
        raise TypeError(f"warm_up: the overrides must be JSON values ({e})") from None
    serial = bool(serial_first) and cache_is_cold()
    env = dict(os.environ, FLOT_THREADS="1")
    code = "import sys; from engine.warm_up import run; run(*sys.argv[1:])"
    process = subprocess.Popen([sys.executable, "-c", code, str(scene), encoded,
                                "serial" if serial else "parallel", *also], env=env,
                               stdin=subprocess.PIPE if serial else subprocess.DEVNULL,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if serial:
        _hold_serial(process)
    return WarmUp(process, time.perf_counter())


_serial_holds = 0                  # warm-ups running that keep this process's kernels serial
_holds_lock = threading.Lock()


def _hold_serial(process: subprocess.Popen) -> None:
    """Run the serial twins until ``process`` ends (the last of such warm-ups, if several)."""
    global _serial_holds
    with _holds_lock:
        _serial_holds += 1
        parallel.use_serial(True, on_twin=lambda: _tell(process),
                            wait_for=(process.pid, lambda: process.poll() is None))

    def release():
        global _serial_holds
        process.wait()
        with _holds_lock:
            _serial_holds -= 1
            if _serial_holds == 0:
                parallel.use_serial(False)

    threading.Thread(target=release, name="flot-warm-up-watch", daemon=True).start()


def _tell(process: subprocess.Popen) -> None:
    """Tell the child that the game runs twins now (it may have ended: then nothing)."""
    if process.stdin is None:
        return
    try:
        process.stdin.write(b"\n")
        process.stdin.flush()
    except (OSError, ValueError):
        pass


def cache_is_cold() -> bool:
    """Whether numba's cache holds no neighbour-list kernel yet (every scene runs one): a first
    run, when a warm-up pays. Read from numba's cache index file (``parallel_is_cached``, a
    detail of numba's); where that cannot be read, True."""
    return not build_neighbour_lists.parallel_is_cached()


def run(scene: str, encoded: str, mode: str, *also: str) -> None:
    """The child's work: the ``also`` functions, then the scene (``encoded``: its overrides as
    JSON) built small, its substep's systems in reverse order, and two frames. Where ``mode``
    is "serial", the three passes of the module's docstring."""
    if mode != "serial":
        for _ in _compile(scene, encoded, also):
            pass
        return
    # stop() terminates the child: exit through the finally blocks, which drop its claims
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    waits = threading.Event()

    def listen():
        if sys.stdin.buffer.read(1):
            waits.set()

    threading.Thread(target=listen, daemon=True).start()
    if not waits.wait(GAME_STARTS_S):
        steps = _compile(scene, encoded, also)
        for _ in steps:
            if waits.is_set():
                steps.close()
                break
        else:
            return                  # every parallel kernel compiled before the game needed one
    parallel.use_serial(True, claim=True)
    for _ in _compile(scene, encoded, also):
        pass
    parallel.use_serial(False)
    for _ in _compile(scene, encoded, also):
        pass


def _compile(scene: str, encoded: str, also: tuple):
    """Run the ``also`` functions and the scene small, as ``run`` says; yields between steps."""
    yield from _call(also)
    yield
    overrides = json.loads(encoded)
    builder = scenes.SCENES.get(scene)
    if builder is not None and "particles" in inspect.signature(builder).parameters:
        overrides["particles"] = min(int(overrides.get("particles", SMALL)), SMALL)
    sim = scenes.build(scene, **overrides)
    # a system of several kernels compiles them in reverse too (PBF's passes)
    backwards = [type(s) for s in sim.processor.systems if hasattr(type(s), "compile_backwards")]
    try:
        for cls in backwards:
            cls.compile_backwards = True
        for system in reversed(sim.processor.systems):
            yield
            try:      # out of order a system may meet what it never does (ρ = 0): compiled anyway
                sim.tick(system.name, 1 / 120)
            except (ArithmeticError, ValueError):
                pass
    finally:
        for cls in backwards:
            cls.compile_backwards = False
        sim.close()
    sim = scenes.build(scene, **overrides)        # a state the systems ran in order
    try:
        for _ in range(2):
            yield
            sim.step(1 / 60)
    finally:
        sim.close()


def _call(also: tuple):
    """Call each "module:function" of ``also``; yields before each."""
    for name in also:
        yield
        module, function = name.split(":")
        getattr(importlib.import_module(module), function)()
