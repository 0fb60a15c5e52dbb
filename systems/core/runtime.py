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
"""
import os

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


def wait_policy() -> str:
    """The OpenMP wait policy in force: 'default', 'active' or 'passive'."""
    return os.environ.get("OMP_WAIT_POLICY", "default").lower()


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
