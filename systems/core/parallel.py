"""Parallel kernels with a serial twin, for a cold start that cannot wait for numba.

Every ``prange`` kernel in Flot is declared with ``@parallel_kernel(...)`` instead of
``@numba.njit(parallel=True, cache=True, ...)``. The kernel runs its parallel dispatcher, as
before. It also has a serial twin: the same Python function compiled with ``parallel=False``.
The twin compiles in about half the time, because numba's parfor lowering is most of a
parallel kernel's compile. ``python -m demo.bench_compile`` shows this: a cold 20k pool spent
14 of its 23 compile seconds in ``native_parfor_lowering``.

``use_serial(True)`` makes every kernel run its twin until ``use_serial(False)``, except a
kernel whose parallel self is already compiled or in numba's cache: that one keeps it.
``engine.warm_up`` does this while its background process fills numba's cache with the
parallel kernels. A game's first frames then compile only the twins of what is not cached
yet. When the warm-up ends, the kernels go back to parallel, which loads from the cache in
milliseconds.

The twin is bit-identical to the parallel kernel. Every kernel gives the same bits for any
thread count: it is gather-form, and its only ``prange`` reductions are maxima and minima,
exact in any order. FASTMATH allows no reassociation or contraction, so LLVM cannot reorder
the serial loop either. A state thus does not depend on which runs, or when the switch comes.
``python tests/state_digests.py`` reads the same 27 lines with every kernel serial.

The twin has a cache file of its own: its qualified name ends in ``_serial``. numba's cache
index keys on the function's name and bytecode, not on its ``parallel`` flag, so without
that the two would overwrite each other's entries.

Two processes that compile twins at once (a game and its warm-up) split the work rather than
compile one twin twice. The one that ``claim``s writes a claim file beside the twin's cache
index while it compiles, holding its process id. The other one ``wait_for``s that process:
it waits for a claimed twin to reach the cache instead of compiling it too.
"""
import functools
import os
import threading
import time
import types
import weakref

import numba

_kernels: "weakref.WeakSet[ParallelKernel]" = weakref.WeakSet()   # factories make kernels too
_kernels_lock = threading.Lock()   # the warm-up's watcher thread switches while a scene may build
_serial = False
_keep_cached = True
_on_twin: list = []             # called once each, when a kernel first runs its twin
_claim = False                  # mark the twins this process compiles
_wait_for = None                # (process id, alive()) of a process whose claims are waited for


class ParallelKernel:
    """A ``parallel=True`` numba kernel (``.parallel``), and its serial twin (``.serial``,
    made on first use). Calling it runs whichever ``use_serial`` chose. Attributes it lacks
    (``signatures``, ``stats``, ``py_func``, …) are the parallel dispatcher's."""

    def __init__(self, func, options: dict):
        self.parallel = numba.njit(parallel=True, cache=True, **options)(func)
        self._func, self._options, self._twin = func, options, None
        functools.update_wrapper(self, func)
        with _kernels_lock:
            self.run = self._choose if _serial else self.parallel
            _kernels.add(self)

    def _choose(self, *args):
        """A first call while serial: the parallel self where it is compiled or cached, the
        twin otherwise (and whoever waits for that is told)."""
        if _keep_cached and self.parallel_is_cached():
            self.run = self.parallel
            return self.run(*args)
        self.run = twin = self.serial
        while _on_twin:
            _on_twin.pop()()
        index = _index_path(twin)
        if index is None or os.path.exists(index):
            return twin(*args)
        if _wait_for is not None:
            _wait_for_claim(index, *_wait_for)
        elif _claim:
            return _claimed(index, twin, args)
        return twin(*args)

    def parallel_is_cached(self) -> bool:
        """Whether the parallel self is compiled in this process, or numba's cache holds it
        for some signature (its index file, a detail of numba's)."""
        if self.parallel.signatures:
            return True
        index = _index_path(self.parallel)
        return index is not None and os.path.exists(index)

    @property
    def serial(self):
        """The serial twin: the same function, ``parallel=False``, cached under ``…_serial``."""
        if self._twin is None:
            f = self._func
            twin = types.FunctionType(f.__code__, f.__globals__, f.__name__, f.__defaults__,
                                      f.__closure__)
            twin.__qualname__ = f.__qualname__ + "_serial"
            twin.__module__ = f.__module__
            self._twin = numba.njit(parallel=False, cache=True, **self._options)(twin)
        return self._twin

    def __call__(self, *args):
        return self.run(*args)

    @property
    def _numba_type_(self):
        """What numba sees where an njit function calls this kernel (implicit viscosity's CG
        loop does): the parallel dispatcher. Compiled code does not switch to the twin."""
        return self.parallel._numba_type_

    def __getattr__(self, name):
        if name in ("parallel", "_twin", "_func", "_options", "run"):   # not yet set
            raise AttributeError(name)
        return getattr(self.parallel, name)


def _index_path(dispatcher):
    """The path of a dispatcher's numba cache index (a detail of numba's), or None."""
    try:
        return dispatcher._cache._cache_file._index_path
    except AttributeError:
        return None


def _claimed(index: str, twin, args):
    """Call ``twin`` (it compiles), with a claim file beside its index meanwhile."""
    claim = index + ".claim"
    try:
        os.makedirs(os.path.dirname(claim), exist_ok=True)
        with open(claim, "x") as f:
            f.write(str(os.getpid()))
    except OSError:                 # claimed already, or no room to write: just compile
        return twin(*args)
    try:
        return twin(*args)
    finally:
        try:
            os.remove(claim)
        except OSError:
            pass


def _wait_for_claim(index: str, pid: int, alive) -> None:
    """While the process ``pid`` claims the twin of ``index`` and lives, wait for the index."""
    claim = index + ".claim"
    while alive() and not os.path.exists(index):
        try:
            with open(claim) as f:
                if f.read() != str(pid):
                    return          # no claim, a stale one, or one being written
        except OSError:
            return
        time.sleep(0.01)


def parallel_kernel(**options):
    """``@parallel_kernel(fastmath=...)``: ``numba.njit(parallel=True, cache=True, **options)``
    with a serial twin (see the module's docstring)."""
    if "parallel" in options or "cache" in options:
        raise TypeError("parallel_kernel sets parallel and cache itself")
    return lambda func: ParallelKernel(func, options)


def use_serial(on: bool, *, keep_cached: bool = True, on_twin=None, claim: bool = False,
               wait_for=None) -> None:
    """Run every parallel kernel's serial twin (True) or its parallel self (False), from the
    next call on. Kernels made later follow the same choice. With ``keep_cached``, a kernel
    whose parallel self is compiled or cached keeps it. ``on_twin()`` is called once, when
    the first kernel runs its twin. ``claim`` and ``wait_for`` (a process id and a function
    saying whether that process is alive) are the module docstring's."""
    global _serial, _keep_cached, _claim, _wait_for
    with _kernels_lock:
        _serial, _keep_cached = bool(on), bool(keep_cached)
        _claim, _wait_for = (bool(claim), wait_for) if _serial else (False, None)
        if not _serial:
            _on_twin.clear()
        elif on_twin is not None:
            _on_twin.append(on_twin)
        for kernel in list(_kernels):
            kernel.run = kernel._choose if _serial else kernel.parallel


def serial_in_use() -> bool:
    """Whether the kernels run their serial twins (``use_serial``)."""
    return _serial


def kernels() -> list:
    """Every ParallelKernel made so far and still alive."""
    with _kernels_lock:
        return list(_kernels)
