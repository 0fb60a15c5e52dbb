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

The twin is bit-identical to the parallel kernel. Every kernel is gather-form (no ``prange``
reduction), and FASTMATH allows no reassociation or contraction. So a state does not depend
on which runs, or when the switch comes. The same holds for the thread count.
``python tests/state_digests.py`` reads the same 27 lines with every kernel serial.

The twin has a cache file of its own: its qualified name ends in ``_serial``. numba's cache
index keys on the function's name and bytecode, not on its ``parallel`` flag, so without
that the two would overwrite each other's entries.
"""
import functools
import os
import types
import weakref

import numba

_kernels: "weakref.WeakSet[ParallelKernel]" = weakref.WeakSet()   # factories make kernels too
_serial = False
_keep_cached = True
_on_twin: list = []             # called once each, when a kernel first runs its twin


class ParallelKernel:
    """A ``parallel=True`` numba kernel (``.parallel``), and its serial twin (``.serial``,
    made on first use). Calling it runs whichever ``use_serial`` chose. Attributes it lacks
    (``signatures``, ``stats``, ``py_func``, …) are the parallel dispatcher's."""

    def __init__(self, func, options: dict):
        self.parallel = numba.njit(parallel=True, cache=True, **options)(func)
        self._func, self._options, self._twin = func, options, None
        functools.update_wrapper(self, func)
        self.run = self._choose if _serial else self.parallel
        _kernels.add(self)

    def _choose(self, *args):
        """A first call while serial: the parallel self where it is compiled or cached, the
        twin otherwise (and whoever waits for that is told)."""
        if _keep_cached and self.parallel_is_cached():
            self.run = self.parallel
        else:
            self.run = self.serial
            while _on_twin:
                _on_twin.pop()()
        return self.run(*args)

    def parallel_is_cached(self) -> bool:
        """Whether the parallel self is compiled in this process, or numba's cache holds it
        for some signature (its index file, a detail of numba's)."""
        if self.parallel.signatures:
            return True
        try:
            return os.path.exists(self.parallel._cache._cache_file._index_path)
        except AttributeError:
            return False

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

    def __getattr__(self, name):
        if name in ("parallel", "_twin", "_func", "_options", "run"):   # not yet set
            raise AttributeError(name)
        return getattr(self.parallel, name)


def parallel_kernel(**options):
    """``@parallel_kernel(fastmath=...)``: ``numba.njit(parallel=True, cache=True, **options)``
    with a serial twin (see the module's docstring)."""
    if "parallel" in options or "cache" in options:
        raise TypeError("parallel_kernel sets parallel and cache itself")
    return lambda func: ParallelKernel(func, options)


def use_serial(on: bool, *, keep_cached: bool = True, on_twin=None) -> None:
    """Run every parallel kernel's serial twin (True) or its parallel self (False), from the
    next call on. Kernels made later follow the same choice. With ``keep_cached``, a kernel
    whose parallel self is compiled or cached keeps it. ``on_twin()`` is called once, when
    the first kernel runs its twin."""
    global _serial, _keep_cached
    _serial, _keep_cached = bool(on), bool(keep_cached)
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
    return list(_kernels)
