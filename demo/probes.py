"""The machine's ceilings in ../shared/tools, loaded as modules for the benchmarks.

``limit_probe.py`` (a tight 2D SPH substep) and ``cached_pass_probe.py`` (an implicit solver's
pass over stored pair data). Both demo/bench.py and demo/bench_targets.py use them from here.
Nothing here imports the engine, so importing it leaves the OpenMP environment alone.
"""
import contextlib
import importlib.util
import io
import os
import pathlib
import re
import statistics
import sys
import zlib

TOOLS = pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "tools"
LIMIT_PROBE = TOOLS / "limit_probe.py"
CACHED_PASS_PROBE = TOOLS / "cached_pass_probe.py"


def module_name(path):
    """The name a probe file is registered under: its file name's stem, made an identifier
    (``limit_probe``, ``cached_pass_probe``)."""
    stem = re.sub(r"\W", "_", pathlib.Path(path).stem)
    return stem if stem.isidentifier() else f"probe_{stem}"


def load_probe(path=None):
    """The probe at ``path`` (default: the limit probe) as a module, or None where the file is
    not found ('' skips). Each file gets its own module name (``module_name``), registered in
    sys.modules, so numba's cache records a module it can import again (unregistered, the
    cache names "<dynamic>" and the next run fails to load it). A file already loaded is
    returned as it is, not run again; a name already taken by another file gets a suffix."""
    path = str(LIMIT_PROBE) if path is None else str(path)
    if not path or not os.path.exists(path):
        return None
    path = os.path.realpath(path)
    name = module_name(path)
    loaded = sys.modules.get(name)
    if loaded is not None:
        if os.path.realpath(getattr(loaded, "__file__", "") or "") == path:
            return loaded
        name = f"{name}_{zlib.crc32(path.encode()):08x}"     # stable across runs (the cache)
        if name in sys.modules:
            return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def limit_probe_ns(path, n):
    """ns per particle per substep of the limit probe at about n particles (float64): the
    median of three runs after one that compiles or loads the cache (the machine is shared and
    noisy); None where the probe is not found."""
    module = load_probe(path)
    if module is None:
        return None
    import numpy as np
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for _ in range(4):
            module.run(n, np.float64)
    found = [float(x) for x in re.findall(r"ns/particle/step\s+([\d.]+)", out.getvalue())]
    return statistics.median(found[1:]) if len(found) > 1 else None
