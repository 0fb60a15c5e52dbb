"""The package's kernels compile once, not per scene: a second scene, of another size, shape and
solver setting, adds no new signature to any numba dispatcher (so no recompile, no stall)."""
import sys

import numba.core.registry
import pytest

from engine import scenes
from systems.core.parallel import ParallelKernel


def signatures():
    """{qualified name: number of compiled signatures} of every numba dispatcher in Flot's
    modules loaded so far."""
    out = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith(("engine", "systems", "demo")) or module is None:
            continue
        for obj in vars(module).values():
            if isinstance(obj, (numba.core.registry.CPUDispatcher, ParallelKernel)):
                out[f"{obj.py_func.__module__}.{obj.py_func.__qualname__}"] = len(obj.signatures)
    return out


def run(name, frames=3, **options):
    sim = scenes.build(name, **options)
    for _ in range(frames):
        sim.step(1 / 60)
    sim.close()


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("solver", ["wcsph", "dfsph", "pbf"])
def test_second_scene_compiles_nothing(solver, dtype):
    run("dam_break", solver=solver, dtype=dtype, spacing=0.1, column_width=0.5,
        column_height=1.0, tank_width=2.0, tank_height=1.5)
    run("pool", solver=solver, dtype=dtype, particles=900)
    before = signatures()
    assert sum(before.values()) > 5, "no compiled kernels found: the test would prove nothing"
    # the same kinds of scene again at other sizes, spacings and domains, and a third scene:
    # every kernel is called with the argument types it was compiled for
    run("dam_break", solver=solver, dtype=dtype, spacing=0.07)
    run("pool", solver=solver, dtype=dtype, particles=2500, stir_speed=3.0)
    run("pool_at_rest", solver=solver, dtype=dtype, spacing=0.07, width=1.0, depth=0.5)
    after = signatures()
    grown = {k: (before.get(k, 0), v) for k, v in after.items() if v != before.get(k, 0)}
    assert not grown, f"compiled again for a second scene: {grown}"
