"""engine.warm_up: a background process fills numba's cache, so a game's first step compiles
nothing (engine/warm_up.py)."""
import json
import os
import subprocess
import sys

import pytest

import engine

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# a fresh process: one frame of the pool, drawn, then numba's own count of the kernels it loaded
# from the cache (hits) and compiled (misses), over every kernel of systems/ and demo.render
CHECK = """
import json, sys
import numba
from demo.render import warm_up_kernels
from engine import scenes
from systems.core.parallel import ParallelKernel
sim = scenes.build("pool", particles=300)
sim.step(1 / 60)
warm_up_kernels()
hits = misses = 0
missed = []
for name, module in list(sys.modules.items()):
    if not (name.startswith("systems") or name == "demo.render"):
        continue
    for attr in vars(module).values():
        if isinstance(attr, (numba.core.registry.CPUDispatcher, ParallelKernel)):
            hits += sum(attr.stats.cache_hits.values())
            if sum(attr.stats.cache_misses.values()):
                missed.append(f"{name}.{attr.__name__}")
            misses += sum(attr.stats.cache_misses.values())
print(json.dumps(dict(hits=hits, misses=misses, missed=sorted(set(missed)))))
"""


def test_bad_arguments_start_nothing():
    with pytest.raises(ValueError, match="unknown scene 'no_such_scene'"):
        engine.warm_up("no_such_scene")
    with pytest.raises(TypeError, match="JSON"):
        engine.warm_up("pool", particles=object())
    with pytest.raises(ValueError, match="module:function"):
        engine.warm_up("pool", also=("demo.render",))


@pytest.mark.slow
def test_a_warm_up_leaves_the_first_step_nothing_to_compile(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))      # empty: a cold cache
    monkeypatch.setenv("PYTHONPATH", ROOT)
    cold = [sys.executable, "-c", "from engine.warm_up import cache_is_cold; print(cache_is_cold())"]
    assert subprocess.run(cold, check=True, capture_output=True, text=True).stdout.strip() == "True"
    warming = engine.warm_up("pool", particles=200, also=("demo.render:warm_up_kernels",))
    assert warming.wait(timeout=600), warming.error()
    assert subprocess.run(cold, check=True, capture_output=True, text=True).stdout.strip() == "False"
    assert warming.done() and warming.seconds is not None and warming.seconds > 0
    # PBF compiled backwards (PBFConstraints.compile_backwards): its correction pass was in
    # the cache before its λ pass, where a game that starts at once compiles the λ pass first
    written = {f.name.split(".")[-4].split("-")[0]: f.stat().st_mtime_ns
               for f in tmp_path.rglob("pbf_kernels.*.nbc")}
    assert written["apply_corrections"] < written["constraint_lambdas"], written
    out = subprocess.run([sys.executable, "-c", CHECK], env=dict(os.environ), check=True,
                         capture_output=True, text=True).stdout
    counts = json.loads(out.strip().splitlines()[-1])
    assert counts["hits"] > 10, counts           # the pool's kernels came from the cache...
    assert counts["misses"] == 0, counts         # ...and none had to be compiled


def test_a_failing_warm_up_says_why(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", ROOT)
    warming = engine.warm_up("pool", no_such_option=1)       # the scene's builder refuses it
    assert not warming.wait(timeout=120)
    assert "no_such_option" in warming.error()
