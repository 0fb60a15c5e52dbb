"""The same scene gives the same state, bit for bit, whether its kernels were compiled in this
process or loaded from numba's cache (a game's replay recorded on a cold cache must play back
on a warm one). Each solver's dam break and a drop with surface tension run in two fresh
processes sharing an empty cache directory: the first compiles and writes the cache, the
second loads it. Measured before FASTMATH dropped "contract" (systems/core/kernels.py): DFSPH's
dam break differed after 40 frames; before it dropped "arcp", float32 PBF without pair data
differed by an ulp after 3."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import hashlib
import numpy as np
from engine import Simulation
digest = hashlib.sha1()
for solver in ("wcsph", "dfsph", "pbf"):
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.04, solver=solver)
    sim.add_block((0.0, 0.0), (0.4, 0.6))
    for _ in range(40):
        sim.step(1 / 60)
    digest.update(sim.positions.tobytes() + sim.velocities.tobytes())
for solver, pair_data in (("pbf", False), ("dfsph", True)):     # float32 compute
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.04, solver=solver, dtype="float32",
                     solver_options=dict(pair_data=pair_data))
    sim.add_block((0.0, 0.0), (0.4, 0.6))
    for _ in range(40):
        sim.step(1 / 60)
    digest.update(sim.positions.tobytes() + sim.velocities.tobytes())
axis = np.arange(-0.1, 0.1 + 1e-9, 0.02)
x, y = np.meshgrid(axis, axis)
disc = np.c_[x.ravel(), y.ravel()]
sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.02, solver="dfsph", gravity=(0.0, 0.0))
sim.add_particles(disc[np.sum(disc ** 2, axis=1) <= 0.01] + 0.5)
sim.add_effect("surface_tension", sigma=10.0)
for _ in range(40):
    sim.step(1 / 60)
digest.update(sim.positions.tobytes())
print(digest.hexdigest())
"""


def test_cold_and_warm_cache_give_the_same_state(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    runs = [subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, env=env, check=True,
                           capture_output=True, text=True).stdout.strip() for _ in range(2)]
    assert any(tmp_path.rglob("*.nbi")), "nothing was cached: the test would prove nothing"
    assert len(runs[0]) == 40 and runs[0] == runs[1]
