"""Threading set-up, done before numba starts its threads.

Imported first by ``engine/__init__.py``. Two settings, both read from the environment so a game
can choose them before importing Flot:

``FLOT_THREADS``
    Number of numba threads (default: all cores). ``set_threads(n)`` changes it at run time;
    results are bit-identical whatever the count (every parallel kernel is gather-form).
``FLOT_OMP_WAIT_POLICY``
    libgomp's idle policy, copied into ``OMP_WAIT_POLICY`` unless that is already set.
    ``active`` (spin) or ``passive`` (sleep). Default: libgomp's own default (spin for a while,
    then sleep). Measured on the 2-core machine (``python -m demo.bench --wait-policy both``): an
    idle parallel region costs ~2 µs spinning and ~60 µs passive, and a WCSPH substep runs 6–8
    regions, so the default is kept; choose ``passive`` when the game's own threads need the cores
    between fluid steps.

What is in force, not what was asked for: ``threading_layer()`` is the layer numba loaded,
``wait_policy()`` the policy the OpenMP runtime itself reports (libgomp reads
``OMP_WAIT_POLICY`` once, when numba first starts its threads, so the variable may say
something else by then), ``wait_policy_requested()`` the variable; ``threading_report()``
has them all.
"""
import ctypes
import os
import re
import sys
import tempfile

WAIT_POLICIES = ("default", "active", "passive")

_policy = os.environ.get("FLOT_OMP_WAIT_POLICY", "default").lower()
if _policy not in WAIT_POLICIES:
    raise ValueError(f"FLOT_OMP_WAIT_POLICY must be one of {WAIT_POLICIES}, got {_policy!r}")
if _policy != "default":
    os.environ.setdefault("OMP_WAIT_POLICY", _policy.upper())
# libgomp is the measured layer; fall back to numba's own choice only if the user set one.
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")

import numba  # noqa: E402  (must come after the environment is set)

FLOAT = numba.float64  # the simulation's float type (float64 arrays throughout)


REQUESTED_WAIT_POLICY = _policy      # what FLOT_OMP_WAIT_POLICY asked for, at import


def threading_layer() -> str:
    """The threading layer numba has loaded ('omp', 'tbb' or 'workqueue'), what is in force,
    not what was asked for (``NUMBA_THREADING_LAYER`` is a preference numba may fall back from).
    Starts numba's threads if no parallel kernel has run yet."""
    numba.get_num_threads()            # launches the threading layer if not yet launched
    return numba.threading_layer()


def _loaded_libgomp():
    """The path of the libgomp this process has loaded (numba's omp layer links it), or None."""
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                path = line.split()[-1]
                if "libgomp" in os.path.basename(path):
                    return path
    except OSError:
        pass
    return None


def openmp_settings() -> dict | None:
    """The internal control variables of the OpenMP runtime in force, as libgomp reports them
    (``omp_display_env(1)``, OpenMP 5.1: {name: value}, e.g. ``OMP_WAIT_POLICY``,
    ``GOMP_SPINCOUNT``), read from the runtime, not from the environment; None where numba's
    layer is not OpenMP, or its runtime is not libgomp 5.1 or later. libgomp prints them on C's
    stderr: file descriptor 2 is redirected for the call (output of other threads at that
    instant would be caught too)."""
    if threading_layer() != "omp":
        return None
    path = _loaded_libgomp()
    if path is None:
        return None
    try:
        gomp = ctypes.CDLL(path)
        display = gomp.omp_display_env
    except (OSError, AttributeError):
        return None
    display.argtypes = [ctypes.c_int]
    try:
        text = _captured_fd2(lambda: display(1))
    except OSError:                    # no file descriptor 2 to borrow (a windowed game)
        return None
    found = dict(re.findall(r"^\s*(?:\[[^]]*\]\s*)?([A-Z_]+)\s*=\s*'?([^'\n]*)'?", text, re.M))
    return found or None


def _captured_fd2(call):
    """What ``call()`` writes on file descriptor 2 (C's stderr), as text."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as out:
            os.dup2(out.fileno(), 2)
            try:
                call()
                ctypes.CDLL(None).fflush(None)     # C's stderr is unbuffered; to be sure
            finally:
                os.dup2(saved, 2)
            out.seek(0)
            return out.read().decode(errors="replace")
    finally:
        os.close(saved)


def wait_policy() -> str | None:
    """The OpenMP wait policy in force, read from the OpenMP runtime (``openmp_settings``):
    'active' (libgomp spins for good), 'passive' (sleeps at once), 'default' (libgomp's own:
    spins for ``GOMP_SPINCOUNT`` iterations, then sleeps), or None where it cannot be read
    (another threading layer, another OpenMP runtime): ``wait_policy_requested()`` then says
    what was asked for."""
    icvs = openmp_settings()
    if not icvs or "OMP_WAIT_POLICY" not in icvs:
        return None
    if icvs["OMP_WAIT_POLICY"].strip().upper() == "ACTIVE":
        return "active"
    spin = icvs.get("GOMP_SPINCOUNT", "").strip()
    return "passive" if spin == "0" else "default"


def wait_policy_requested() -> str:
    """The OpenMP wait policy asked for through the environment (``OMP_WAIT_POLICY``, which
    ``FLOT_OMP_WAIT_POLICY`` fills): what the OpenMP runtime reads when it starts, not
    necessarily what is in force (the variable may have changed since, or the layer may not be
    OpenMP at all)."""
    return os.environ.get("OMP_WAIT_POLICY", "default").strip().lower() or "default"


def threading_report() -> dict:
    """What is in force beside what was asked for: numba's loaded layer and thread count, the
    OpenMP wait policy and spin count read from the runtime (None where they cannot be), and
    the policy as requested (``OMP_WAIT_POLICY``, ``FLOT_OMP_WAIT_POLICY``)."""
    icvs = openmp_settings() or {}
    return dict(threading_layer=threading_layer(),
                threading_layer_requested=getattr(numba.config, "THREADING_LAYER", "default"),
                threads=threads(), wait_policy_in_force=wait_policy(),
                openmp_spin_count_in_force=icvs.get("GOMP_SPINCOUNT"),
                wait_policy_requested=wait_policy_requested(),
                flot_wait_policy_requested=REQUESTED_WAIT_POLICY)


def set_threads(n: int) -> None:
    """Use ``n`` numba threads from now on (1 ≤ n ≤ cores)."""
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= numba.config.NUMBA_NUM_THREADS:
        raise ValueError(f"threads must be an int in 1..{numba.config.NUMBA_NUM_THREADS}, got {n!r}")
    numba.set_num_threads(n)


def threads() -> int:
    """The number of numba threads in use."""
    return numba.get_num_threads()


_env_threads = os.environ.get("FLOT_THREADS")
if _env_threads:
    set_threads(int(_env_threads))


def record_pass(pass_seconds: dict, name: str, kind: str, seconds: float,
                particle_passes: int) -> None:
    """Add one pass's wall time to a solver's ``pass_seconds`` (name → (the limit probe's kind
    of pass, seconds, particle-passes)), which the benchmarks read and clear."""
    total = pass_seconds.get(name, (kind, 0.0, 0))
    pass_seconds[name] = (kind, total[1] + seconds, total[2] + particle_passes)
