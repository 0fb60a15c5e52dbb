"""SPlisHSPlasH beside Flot, one after the other on this machine (issue #18's comparison).

The scene is the 2D dam break of ``../shared/peers.md``: a 1 × 2 m water column at the left
wall of a 4 × 3 m tank, 20,000 particles at 1 cm spacing, support radius 2 cm (Flot's h),
DFSPH with a mean density error of at most 0.1 % in both, 0.25 s simulated, 2 threads.
SPlisHSPlasH (``pip install pysplishsplash``, the ``peers`` extra; its wheel is built with
float32 and AVX) takes its fixed step of 1 ms, volume-map walls (Bender et al. 2019) and a
standard viscosity of water's 1e-6 m²/s; Flot runs ``scenes.dam_break`` at its defaults.

Each side runs in a fresh process. SPlisHSPlasH's figure leaves out its start-up (building the
volume map) and its first step: it is timed from its first time-step callback to its last.
Flot's is ``python -m demo.bench``'s wall seconds per simulated second, after its kernels are
compiled. The rounds alternate, so both see the same state of the machine.
"""
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile

PARTICLE_RADIUS = 0.005          # SPlisHSPlasH's radius: spacing 1 cm, support 4 r = 2 cm
SIMULATED = 0.25

SCENE = {
    "Configuration": {
        "pause": False, "sim2D": True, "particleRadius": PARTICLE_RADIUS,
        "simulationMethod": 4,                    # DFSPH
        "gravitation": [0, -9.81, 0], "cflMethod": 0, "timeStepSize": 0.001,
        "boundaryHandlingMethod": 2,              # volume maps
        "enablePartioExport": False, "enableVTKExport": False,
        "DFSPH": {"minIterations": 2, "maxIterations": 100, "maxError": 0.1,
                  "maxIterationsV": 100, "maxErrorV": 0.1, "enableDivergenceSolver": True},
    },
    "Materials": [{"id": "Fluid", "density0": 1000, "viscosityMethod": 1, "vorticityMethod": 0,
                   "viscosity": 1e-6}],
    "RigidBodies": [{"geometryFile": "box.obj", "translation": [2.0, 1.5, 0], "scale": [4, 3, 1],
                     "isDynamic": False, "isWall": True, "mapInvert": True,
                     "mapThickness": 0.0, "mapResolution": [40, 30, 20]}],
    # 100 × 200 particles: SPlisHSPlasH fills [start, end) a diameter apart
    "FluidBlocks": [{"denseMode": 0, "start": [0.0, 0.0, -1], "end": [1.01, 2.01, 1],
                     "translation": [0.0, 0.0, 0.0], "scale": [1, 1, 1]}],
}

# a unit cube around the origin, its faces wound outwards (the tank, scaled and moved by the
# scene; the volume map takes the inside as fluid with mapInvert)
UNIT_BOX = "\n".join(
    [f"v {x} {y} {z}" for x, y, z in ((-0.5, -0.5, 0.5), (0.5, -0.5, 0.5), (-0.5, 0.5, 0.5),
                                      (0.5, 0.5, 0.5), (-0.5, 0.5, -0.5), (0.5, 0.5, -0.5),
                                      (-0.5, -0.5, -0.5), (0.5, -0.5, -0.5))]
    + [f"f {a} {b} {c}" for a, b, c in ((1, 2, 3), (3, 2, 4), (3, 4, 5), (5, 4, 6), (5, 6, 7),
                                        (7, 6, 8), (7, 8, 1), (1, 8, 2), (2, 8, 4), (4, 8, 6),
                                        (7, 1, 5), (5, 1, 3))]) + "\n"

# The child: SPlisHSPlasH headless to ``until`` s. Its wheel crashes on import unless the GL
# dispatch library it ships is loaded first, globally.
PEER_RUN = """
import ctypes, glob, importlib.util, json, os, sys, time
libs = os.path.join(os.path.dirname(importlib.util.find_spec("pysplishsplash").origin),
                    "pysplishsplash.libs")
for lib in glob.glob(os.path.join(libs, "libGLdispatch*")):
    ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
import pysplishsplash as sph
scene, until, out = sys.argv[1:4]
base = sph.Exec.SimulatorBase()
base.init(["splishsplash", "--no-gui", "--no-cache", "--stopAt", until, "--output-dir", out,
           scene], "dam break")
steps = []      # (wall, simulated) after each step: the start-up (the volume map) left out
base.setTimeStepCB(lambda: steps.append((time.perf_counter(),
                                         sph.TimeManager.getCurrent().getTime())))
base.initSimulation()
base.runSimulation()
(w0, t0), (w1, t1) = steps[0], steps[-1]
fluid = sph.Simulation.getCurrent().getFluidModel(0)
n = fluid.numActiveParticles()
front = float(max(fluid.getPosition(i)[0] for i in range(n)))
compression = float(sum(max(fluid.getDensity(i) / 1000.0 - 1.0, 0.0) for i in range(n))) / n
print(json.dumps(dict(wall_s=w1 - w0, simulated_s=t1, timed_s=t1 - t0, particles=n,
                      front_m=front, compression_pct=100.0 * compression)))
"""

# The child: Flot's dam break, timed from t = 0 after its kernels are compiled (demo.bench's).
FLOT_RUN = """
import json, sys, time
from demo.bench import warm_up
from engine import measures, scenes
frames = int(sys.argv[1])
warm_up(2, "dfsph")
sim = scenes.build("dam_break", particles=20000, solver="dfsph")
wall = simulated = 0.0
substeps = 0
for _ in range(frames):
    t0 = time.perf_counter()
    info = sim.step(1 / 60)
    wall += time.perf_counter() - t0
    simulated += info.simulated
    substeps += info.substeps
compression = measures.compression_pct(measures.densities_now(sim), sim.rest_density)[0]
print(json.dumps(dict(wall_s=wall, simulated_s=simulated, substeps=substeps, particles=sim.count,
                      front_m=float(sim.positions[:, 0].max()), compression_pct=compression)))
"""


def available() -> bool:
    """Whether SPlisHSPlasH's Python package is installed."""
    return importlib.util.find_spec("pysplishsplash") is not None


def _child(argv, env):
    out = subprocess.run(argv, env=dict(os.environ, **env), check=True, capture_output=True,
                         text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def splishsplash(folder, threads=2):
    """SPlisHSPlasH's wall seconds per simulated second (from the end of its first step), and
    where its water is at the end."""
    r = _child([sys.executable, "-c", PEER_RUN, os.path.join(folder, "dam_break.json"),
                str(SIMULATED), folder], dict(OMP_NUM_THREADS=str(threads)))
    return dict(r, wall_s_per_sim_s=r["wall_s"] / r["timed_s"])


def flot(threads=2):
    """Flot's wall seconds per simulated second on the same dam break, and where its water is
    at the end."""
    r = _child([sys.executable, "-c", FLOT_RUN, str(round(60 * SIMULATED))],
               dict(FLOT_THREADS=str(threads)))
    return dict(r, wall_s_per_sim_s=r["wall_s"] / r["simulated_s"],
                substeps_per_sim_s=r["substeps"] / r["simulated_s"])


def run(rounds=5, out=print):
    """``rounds`` alternations of SPlisHSPlasH and Flot; each side's figures and the median
    ratio."""
    if not available():
        raise SystemExit("SPlisHSPlasH is not installed: pip install pysplishsplash "
                         "(or the project's 'peers' extra)")
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        with open(os.path.join(folder, "dam_break.json"), "w") as f:
            json.dump(SCENE, f)
        with open(os.path.join(folder, "box.obj"), "w") as f:
            f.write(UNIT_BOX)
        for k in range(rounds):
            peer, ours = splishsplash(folder), flot()
            rows.append(dict(splishsplash=peer, flot=ours,
                             ratio=peer["wall_s_per_sim_s"] / ours["wall_s_per_sim_s"]))
            out(f"round {k + 1}: SPlisHSPlasH {peer['wall_s_per_sim_s']:.2f} wall s per "
                f"simulated s, Flot {ours['wall_s_per_sim_s']:.2f} "
                f"({ours['substeps_per_sim_s']:.0f} substeps per simulated s): "
                f"{rows[-1]['ratio']:.2f}x")
    for name, r in (("SPlisHSPlasH", peer), ("Flot", ours)):
        out(f"  {name}: {r['particles']} particles; at {r['simulated_s']:.3f} s the front at "
            f"{r['front_m']:.3f} m, mean compression {r['compression_pct']:.3f} %")
    ratios = [r["ratio"] for r in rows]
    ratio = statistics.median(ratios)
    out(f"2D dam break, DFSPH at 0.1 %, {SIMULATED} s simulated, 2 threads: Flot "
        f"{ratio:.2f}x as fast as SPlisHSPlasH (median of {rounds}, {min(ratios):.2f}-"
        f"{max(ratios):.2f}; target 2x, longer goal 5x)")
    return dict(rounds=rows, ratio=ratio)
