"""Parallel kernels and their serial twins (systems/core/parallel.py): the twins give the same
bits, whenever the switch comes, and a warm-up on a cold cache runs them until it ends."""
import json
import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from engine import Simulation, scenes
from systems.core import parallel
from systems.core.grid import build_neighbour_lists
from systems.viscosity_implicit import ImplicitViscosity
from systems.core.parallel import ParallelKernel, parallel_kernel

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def serial_off():
    """Whatever a test leaves, the next one starts parallel."""
    yield
    parallel.use_serial(False)


def state(sim):
    return [np.array(a, copy=True) for a in (sim.positions, sim.velocities, sim.densities)]


def run(solver, switch_at=None, dim=2):
    """Six frames of a small dam break; serial from the start where ``switch_at`` is 0, from
    that frame on otherwise (None: never)."""
    sim = scenes.dam_break(spacing=0.1, solver=solver, dim=dim, **(
        dict(column_width=0.5, column_height=0.8, tank_width=1.2, tank_height=1.0,
             tank_depth=0.5, column_depth=0.5) if dim == 3 else {}))
    for frame in range(6):
        if frame == switch_at:
            parallel.use_serial(True, keep_cached=False)     # every kernel's twin
        if switch_at is not None and frame == switch_at + 3:
            parallel.use_serial(False)       # and back, mid-run
        sim.step(1 / 60)
    out = state(sim)
    sim.close()
    parallel.use_serial(False)
    return out


@pytest.mark.parametrize("solver", ["wcsph", "dfsph", "pbf"])
def test_the_serial_twins_give_the_same_bits(solver, serial_off):
    reference = run(solver)
    for switch_at in (0, 2):
        for a, b in zip(reference, run(solver, switch_at)):
            assert np.array_equal(a, b), (solver, switch_at)


def test_the_same_bits_in_3d(serial_off):
    for a, b in zip(run("dfsph", dim=3), run("dfsph", 0, dim=3)):
        assert np.array_equal(a, b)


def test_the_switch_reaches_every_kernel_and_later_ones(serial_off):
    assert not parallel.serial_in_use()
    assert build_neighbour_lists.run is build_neighbour_lists.parallel
    told = []
    parallel.use_serial(True, keep_cached=False, on_twin=lambda: told.append(1))
    assert parallel.serial_in_use()
    assert all(k.run == k._choose for k in parallel.kernels())    # chosen at the first call

    @parallel_kernel()
    def doubled(a, out):
        for i in numba.prange(a.shape[0]):
            out[i] = 2.0 * a[i]

    out = np.zeros(4)
    for _ in range(2):
        doubled(np.arange(4.0), out)
    assert doubled.run is doubled.serial          # made while serial: serial
    assert out.tolist() == [0.0, 2.0, 4.0, 6.0]
    assert len(doubled.serial.signatures) == 1 and not doubled.parallel.signatures
    assert told == [1]                             # once, at the first twin
    parallel.use_serial(False)
    assert doubled.run is doubled.parallel
    # the twin caches under a name of its own (numba's index does not key on `parallel`)
    assert doubled.serial.py_func.__qualname__.endswith("doubled_serial")
    assert doubled.__name__ == "doubled" and doubled.py_func.__qualname__.endswith("doubled")


def test_while_serial_a_kernel_compiled_in_parallel_keeps_it(serial_off):
    sim = scenes.pool_at_rest(spacing=0.1, width=0.6, depth=0.3)
    sim.step(1 / 60)                   # compiles (or loads) the parallel kernels it runs
    parallel.use_serial(True)
    sim.step(1 / 60)
    assert build_neighbour_lists.parallel.signatures
    assert build_neighbour_lists.run is build_neighbour_lists.parallel
    sim.close()


def test_a_claimed_twin_is_waited_for_not_compiled_twice(tmp_path):
    index = str(tmp_path / "cache" / "k_serial-1.py311.nbi")
    claim = index + ".claim"
    seen = []

    def twin(x):                       # stands for the twin's compile: the claim is up meanwhile
        seen.append(open(claim).read())
        return 2 * x

    assert parallel._claimed(index, twin, (21,)) == 42
    assert seen == [str(os.getpid())] and not os.path.exists(claim)
    # the other process: it waits while the claimer lives and the index is missing
    with open(claim, "w") as f:
        f.write("12345")
    turns = []

    def alive():                       # counts the waiting loop's turns
        turns.append(1)
        if len(turns) == 5:            # the claimer writes the index at the fifth turn
            open(index, "w").close()
        return True

    parallel._wait_for_claim(index, 12345, alive)
    assert os.path.exists(index) and len(turns) == 5     # waited until the index came
    os.remove(index)
    for pid, alive_now in ((999, True),                # someone else's (stale) claim
                           (12345, False)):            # the claimer has ended
        turns.clear()
        parallel._wait_for_claim(index, pid, lambda live=alive_now: turns.append(1) or live)
        assert len(turns) == 1, pid                    # returned at the first turn
    os.remove(claim)
    turns.clear()
    parallel._wait_for_claim(index, 12345, lambda: turns.append(1) or True)     # no claim
    assert len(turns) == 1 and not os.path.exists(index)


@parallel_kernel()
def _halved(a, out):
    for i in numba.prange(a.shape[0]):
        out[i] = 0.5 * a[i]


@numba.njit
def _halved_twice(a, out):
    _halved(a, out)
    _halved(out.copy(), out)


def test_an_njit_caller_calls_the_parallel_kernel(serial_off):
    out = np.zeros(3)
    _halved_twice(np.array([4.0, 8.0, 12.0]), out)
    assert out.tolist() == [1.0, 2.0, 3.0]
    assert _halved.parallel.signatures and _halved._twin is None     # compiled in the caller
    # implicit viscosity's CG calls its kernels so: honey gives the same bits serial
    states = []
    for serial in (False, True):
        parallel.use_serial(serial, keep_cached=False)
        sim = Simulation(dim=2, domain=(1.0, 0.8), spacing=0.05, solver="dfsph",
                         material="honey", viscosity=False)
        sim.add_block((0.0, 0.0), (0.4, 0.5))
        sim.add_effect("viscosity", solver="implicit")
        for _ in range(3):
            sim.step(1 / 60)
        assert sim.component(ImplicitViscosity).iterations > 0     # the CG ran
        states.append(state(sim))
        sim.close()
    for a, b in zip(*states):
        assert np.array_equal(a, b)


def test_parallel_kernel_sets_parallel_and_cache_itself():
    with pytest.raises(TypeError, match="sets parallel and cache"):
        parallel_kernel(parallel=False)
    with pytest.raises(TypeError, match="sets parallel and cache"):
        parallel_kernel(cache=False)
    assert isinstance(build_neighbour_lists, ParallelKernel)


# a fresh process on an empty cache starts a warm-up; what it runs while the child compiles,
# and after
WHILE_WARMING = """
import json, time
import engine
from engine import scenes
from systems.core import parallel
warming = engine.warm_up("pool", particles=200)
during = parallel.serial_in_use()
sim = scenes.build("pool", particles=300)
sim.step(1 / 60)
stepped_serial = parallel.serial_in_use()
ok = warming.wait(timeout=600)
for _ in range(100):                    # the watcher thread switches back just after
    if not parallel.serial_in_use():
        break
    time.sleep(0.05)
print(json.dumps(dict(during=during, stepped_serial=stepped_serial, ok=ok,
                      after=parallel.serial_in_use())))
"""


@pytest.mark.slow
def test_a_warm_up_on_a_cold_cache_runs_the_twins_until_it_ends(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, "-c", WHILE_WARMING], env=env, check=True,
                         capture_output=True, text=True).stdout
    seen = json.loads(out.strip().splitlines()[-1])
    assert seen == dict(during=True, stepped_serial=True, ok=True, after=False), seen
    # the child cached both: the twins (for the game's first frames) and the parallel kernels
    names = {f.name.split("-")[0] for f in tmp_path.rglob("density.*.nbc")}
    assert {"density.compute_density", "density.compute_density_serial"} <= names, names
    # on a warm cache a warm-up keeps the kernels parallel: the twins would compile for nothing
    out = subprocess.run([sys.executable, "-c", WHILE_WARMING], env=env, check=True,
                         capture_output=True, text=True).stdout
    seen = json.loads(out.strip().splitlines()[-1])
    assert seen == dict(during=False, stepped_serial=False, ok=True, after=False), seen


STOPPED_EARLY = """
import time
import engine
from engine import scenes
warming = engine.warm_up("pool", particles=200)
scenes.build("pool", particles=300).step(1 / 60)      # the game runs twins: the child does too
time.sleep(1.0)
warming.stop()
"""


@pytest.mark.slow
def test_a_warm_up_stopped_while_compiling_leaves_no_claim(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=ROOT)
    subprocess.run([sys.executable, "-c", STOPPED_EARLY], env=env, check=True)
    assert list(tmp_path.rglob("*_serial-*.nbi")), "the child compiled no twin: nothing tested"
    assert not list(tmp_path.rglob("*.claim"))

