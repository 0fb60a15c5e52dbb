"""``python -m demo.bench --targets``: the six speed figures of a game-scale scene.

    1. ``pool``, 20,000 particles, the ``fast`` preset: simulation + metaball render (1280×720)
       per 1/60 s frame, median over ``--frames`` (600) frames; mean density error.
    2. ``pool``, 50,000 particles: the same, over a third as many frames.
    3. ns per particle per substep from 1,000 to 1,000,000 particles in 2D and to 300,000 in 3D
       (``pool``, fast preset, stirred): flat within 25 % from 10,000 up?
    4. every neighbour pass — grid build, density, each solver pass, XSPH, viscosity — in ns per
       particle per pass, beside the matching pass of ../shared/tools/limit_probe.py at the same N
       (loaded through demo/probes.py); a pass that reads stored pair data beside
       ../shared/tools/cached_pass_probe.py's pressure pass.
    5. the first frame of a fresh process (import, scene, one step, one render), with an empty
       numba cache and with a warm one.
    6. bytes per particle at 1,000,000 particles in 2D: (peak RSS − RSS once the kernels are
       loaded) / N, in a fresh process.

Targets are printed beside the figures, never asserted (tests/test_compile.py checks that a
second scene compiles nothing). ``--quick`` runs small sizes, to see that it all works.
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from demo.probes import CACHED_PASS_PROBE, load_probe

TARGETS = dict(frame_20k_ms=16.7, frame_50k_ms=33.3, density_error_pct=3.0, flatness=1.25,
               probe_ratio=1.3, cold_s=10.0, warm_s=1.5,
               # with pair data on (issue #18: under 450; 249 without it)
               bytes_per_particle=450.0)


def _render_setup(sim, size=(1280, 720)):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    from demo.render import Camera, MetaballRenderer
    pygame.display.init()
    screen = pygame.display.set_mode(size)
    lo, hi = sim.domain
    camera = Camera.fit(lo, hi, size, top=44)
    return screen, camera, camera.rect(lo, hi), MetaballRenderer()


def game_frames(particles, frames, preset="fast", bodies=0):
    """Median ms per frame of simulation, of render and of both, over ``frames`` frames of the
    stirred pool after 30 frames of warm-up; the mean density error over the run (%). With
    ``bodies``, that many crates (0.6 × 0.3 m, density 500) float evenly across it."""
    from engine import measures, scenes
    sim = scenes.build("pool", particles=particles, preset=preset)
    width = float(sim.domain[1][0])
    surface = float(sim.positions[:, 1].max()) + 0.5 * sim.spacing
    for k in range(bodies):
        sim.add_body("box", size=(0.6, 0.3), density=500.0,
                     position=(width * (k + 0.5) / bodies, surface))
    screen, camera, tank, renderer = _render_setup(sim)
    errors, sim_ms, draw_ms, total_ms, substeps = [], [], [], [], 0
    for k in range(30 + frames):
        t0 = time.perf_counter()
        info = sim.step(1 / 60)
        t1 = time.perf_counter()
        screen.fill((18, 20, 26))
        renderer.draw(screen, sim.positions, sim.velocities, camera, sim.spacing, tank)
        t2 = time.perf_counter()
        if k < 30:
            continue
        sim_ms.append(1e3 * (t1 - t0))
        draw_ms.append(1e3 * (t2 - t1))
        total_ms.append(1e3 * (t2 - t0))
        substeps += info.substeps
        if k % 10 == 0:           # a density pass of its own: sampled, outside the timing
            errors.append(measures.compression_pct(measures.densities_now(sim),
                                                   sim.rest_density)[0])
    return dict(particles=sim.count, frames=frames, substeps_per_frame=substeps / frames,
                sim_ms=statistics.median(sim_ms), render_ms=statistics.median(draw_ms),
                frame_ms=statistics.median(total_ms), density_error_pct=statistics.mean(errors))


def per_substep_ns(particles, dim, frames):
    """ns per particle per substep of the stirred pool (fast preset), over ``frames`` frames
    after 3 of warm-up, and the systems' share of it."""
    from engine import scenes
    sim = scenes.build("pool", particles=particles, dim=dim)
    for _ in range(3):
        sim.step(1 / 60)
    substeps, wall, systems = 0, 0.0, {}
    for _ in range(frames):
        t0 = time.perf_counter()
        substeps += sim.step(1 / 60).substeps
        wall += time.perf_counter() - t0
        for name, ms in sim.timings.items():
            systems[name] = systems.get(name, 0.0) + ms
    scale = 1e6 / (substeps * sim.count)
    systems = {k: v * scale for k, v in systems.items()}
    # what no system accounts for: the schedule's Python between systems, the step control
    systems["(between systems)"] = 1e9 * wall / (substeps * sim.count) - sum(systems.values())
    return dict(particles=sim.count, dim=dim, ns=1e9 * wall / (substeps * sim.count),
                systems=systems, sim=sim)


def flatness(sizes_2d, sizes_3d, work=4e6):
    """Rows of per_substep_ns at each size (frames chosen so each size does similar work)."""
    rows = []
    for dim, sizes in ((2, sizes_2d), (3, sizes_3d)):
        for n in sizes:
            frames = int(min(60, max(2, work / n)))
            r = per_substep_ns(n, dim, frames)
            r.pop("sim")
            rows.append(r)
    return rows


def flat_ratio(rows, dim, smallest=10000):
    ns = [r["ns"] for r in rows if r["dim"] == dim and r["particles"] >= 0.9 * smallest]
    return max(ns) / min(ns) if ns else None


def _fresh_process(code, env=None):
    """Wall seconds of ``python -c code`` from spawn to exit, and what it printed."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, **(env or {})),
                         check=True, capture_output=True, text=True).stdout
    return time.perf_counter() - t0, out


FIRST_FRAME = """
import json, os, time
t0 = time.perf_counter()
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
from engine import scenes, warm_up
from demo.bench_targets import _render_setup
warming = warm_up("pool", also=("demo.render:warm_up_kernels",)) if {warm_up} else None
t1 = time.perf_counter()
sim = scenes.build("pool", particles={n})
screen, camera, tank, renderer = _render_setup(sim)
t2 = time.perf_counter()
sim.step(1 / 60)
t3 = time.perf_counter()
renderer.draw(screen, sim.positions, sim.velocities, camera, sim.spacing, tank)
t4 = time.perf_counter()
if warming is not None:
    warming.stop()
print(json.dumps(dict(imports=t1 - t0, scene=t2 - t1, step=t3 - t2, draw=t4 - t3,
                      systems={{k: v / 1e3 for k, v in sim.timings.items()}})))
"""


def first_frame(particles=20000):
    """Seconds to the first rendered frame of a fresh process: numba cache empty (a private
    NUMBA_CACHE_DIR), then warm (the same directory, filled by the first run); and cold again,
    with engine.warm_up (and the renderer's) started as the process starts."""
    code = FIRST_FRAME.format(n=particles, warm_up=False)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(NUMBA_CACHE_DIR=cache)
        cold, parts = _fresh_process(code, env)
        warm = min(_fresh_process(code, env)[0] for _ in range(2))
    with tempfile.TemporaryDirectory() as cache:
        helped = _fresh_process(FIRST_FRAME.format(n=particles, warm_up=True),
                                dict(NUMBA_CACHE_DIR=cache))[0]
    return dict(particles=particles, cold_s=cold, warm_s=warm, cold_warm_up_s=helped,
                cold_parts=json.loads(parts))


WARM_UP = """
import json, os, time
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
import engine
from engine import scenes
from demo.bench_targets import _render_setup
warming = (engine.warm_up("pool", also=("demo.render:warm_up_kernels",))
           if {loading} >= 0 else None)
time.sleep(max({loading}, 0))                # the game's loading screen
t0 = time.perf_counter()
sim = scenes.build("pool", particles={n})
screen, camera, tank, renderer = _render_setup(sim)
sim.step(1 / 60)
renderer.draw(screen, sim.positions, sim.velocities, camera, sim.spacing, tank)
first = time.perf_counter() - t0
ended = warming is not None and warming.done()
if warming is not None:
    warming.wait()
print(json.dumps(dict(first_frame=first, warm_up_ended=ended, warm_up_s=warming and warming.seconds)))
"""


def warm_up_rows(particles=20000, loading=(-1, 0, 10, 20)):
    """For each loading-screen length (s; -1: no warm-up at all), a fresh process on an empty
    numba cache: engine.warm_up("pool") with the renderer's kernels, the loading screen, then
    the seconds to the first rendered frame of the pool at ``particles`` (build, step, draw)."""
    rows = []
    for seconds in loading:
        with tempfile.TemporaryDirectory() as cache:
            _, out = _fresh_process(WARM_UP.format(n=particles, loading=seconds),
                                    dict(NUMBA_CACHE_DIR=cache))
        rows.append(dict(loading_s=seconds, **json.loads(out.strip().splitlines()[-1])))
    return rows


def print_warm_up(rows):
    print("first rendered frame of the 20k pool in a fresh process, empty numba cache, after "
          "engine.warm_up('pool', also=renderer) and a loading screen of L s (s after it):")
    for r in rows:
        what = "no warm-up" if r["loading_s"] < 0 else f"L = {r['loading_s']:4.0f} s"
        note = "" if r["loading_s"] < 0 else (f"   (warm-up {'had ended' if r['warm_up_ended'] else 'still running'}"
                                               f", {r['warm_up_s']:.1f} s in all)")
        print(f"   {what:12s} first frame {r['first_frame']:5.1f} s{note}")


MEMORY = """
import json
from engine import scenes
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS"):
            return 1024 * int(line.split()[1])
warm = scenes.build("pool", particles=2000)
warm.step(1 / 60)
warm.close()
del warm
loaded = rss()
try:                      # reset the high-water mark to now (Linux)
    open("/proc/self/clear_refs", "w").write("5")
except OSError:
    pass
sim = scenes.build("pool", particles={n})
for _ in range({frames}):
    sim.step(1 / 60)
peak = [1024 * int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM")][0]
print(json.dumps(dict(particles=sim.count, loaded=loaded, peak=peak)))
"""


def memory(particles=1_000_000, frames=2):
    """(peak RSS − RSS with the kernels loaded) / N of a fresh process that builds the pool at
    ``particles`` and steps it ``frames`` frames."""
    _, out = _fresh_process(MEMORY.format(n=particles, frames=frames))
    r = json.loads(out.strip().splitlines()[-1])
    r["bytes_per_particle"] = (r["peak"] - r["loaded"]) / r["particles"]
    return r


def probe_passes(module, n, reps=10):
    """ns per particle of each pass of the limit probe at about n particles (float64): its grid
    build + reorder, its density pass, its fused pressure + viscosity pass (median of reps)."""
    import math

    import numpy as np
    spacing, h = 1.0, 2.0
    side = int(math.sqrt(n))
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2) * spacing + 0.5
    pos = g + np.random.default_rng(0).normal(0, 0.05, g.shape)
    nx = ny = int(side * spacing / h) + 2
    vel, rho, acc = np.zeros_like(pos), np.zeros(len(pos)), np.zeros_like(pos)
    timings = {"grid": [], "density": [], "force": []}
    for k in range(reps + 1):                    # the first compiles or loads the cache
        t0 = time.perf_counter()
        order, start = module.build(pos, h, nx, ny)
        pos, vel = pos[order], vel[order]
        t1 = time.perf_counter()
        module.density(pos, start, h, nx, ny, 1.0, rho)
        t2 = time.perf_counter()
        module.forces(pos, vel, rho, start, h, nx, ny, 1.0, 10.0, 1.0, 0.1, acc)
        t3 = time.perf_counter()
        if k:
            for key, dt in (("grid", t1 - t0), ("density", t2 - t1), ("force", t3 - t2)):
                timings[key].append(1e9 * dt / len(pos))
    return {key: statistics.median(v) for key, v in timings.items()}


# what kind of probe pass each of our systems' passes matches, and how many it makes a substep
PASS_KIND = {"neighbour_grid": "grid", "density": "density", "xsph": "force",
             "viscosity_force": "force", "pressure_force": "force"}


def pass_table(systems_ns, solver_passes, probe_ns):
    """Rows (pass, ns per particle per pass, probe's matching pass, ratio)."""
    rows = []
    for name, ns in systems_ns.items():
        # under 1 ns a particle the system made no pass (PBF's one_search left it nothing)
        if name in PASS_KIND and ns >= 1.0:
            kind = PASS_KIND[name]
            rows.append((name, ns, kind, probe_ns[kind], ns / probe_ns[kind]))
    for name, (kind, ns) in solver_passes.items():
        kind = kind if kind in probe_ns else "force"    # no cached-pass probe: the force pass
        rows.append((name, ns, kind, probe_ns[kind], ns / probe_ns[kind]))
    return rows


def solver_passes(sim):
    """{pass name: (probe kind, ns per particle per pass)} of the body's pressure solver, from
    the pass timings it keeps (PBF and DFSPH record ``pass_seconds``: name → (kind, s, passes,
    particle-passes)), reset here."""
    out = {}
    for comp in sim.components:
        record = getattr(comp, "pass_seconds", None)
        if record:
            for name, (kind, seconds, particle_passes) in record.items():
                out[name] = (kind, 1e9 * seconds / max(particle_passes, 1))
            record.clear()
    return out


def run_targets(quick=False, frames=600, probe_path=None):
    """Every figure, as one dict."""
    small = quick
    r = {}
    r["game_20k"] = game_frames(2000 if small else 20000, 30 if small else frames)
    r["game_50k"] = game_frames(5000 if small else 50000, 10 if small else max(frames // 3, 30))
    sizes_2d = [1000, 10000] if small else [1000, 10000, 100000, 1000000]
    sizes_3d = [1000, 10000] if small else [1000, 10000, 100000, 300000]
    r["flatness"] = flatness(sizes_2d, sizes_3d, work=2e5 if small else 4e6)
    r["flat_ratio_2d"], r["flat_ratio_3d"] = flat_ratio(r["flatness"], 2), flat_ratio(r["flatness"], 3)
    n = 20000 if not small else 5000
    measured = per_substep_ns(n, 2, 10 if small else 60)
    module = load_probe(probe_path)
    if module is not None:
        probe_ns = probe_passes(module, measured["particles"])
        cached = load_probe(str(CACHED_PASS_PROBE))
        if cached is not None:       # the ceiling of a pass over stored pair data
            import numpy as np
            probe_ns["cached"] = cached.run(measured["particles"], np.float64)["pressure_pass_ns"]
        r["passes"] = pass_table(measured["systems"], solver_passes(measured.pop("sim")), probe_ns)
        r["probe_ns"] = probe_ns
    else:
        measured.pop("sim")
        r["passes"] = None
    r["first_frame"] = first_frame(2000 if small else 20000)
    r["memory"] = memory(20000 if small else 1_000_000)
    return r


def print_targets(r):
    t = TARGETS
    g, h = r["game_20k"], r["game_50k"]

    def verdict(ok):
        return "met" if ok else "NOT met"
    print("Flot speed figures (python -m demo.bench --targets), fast preset, 1280x720 render")
    for label, row, target in (("1.", g, t["frame_20k_ms"]), ("2.", h, t["frame_50k_ms"])):
        print(f"{label} pool {row['particles']} particles, {row['substeps_per_frame']:.1f} substeps/frame (mean):"
              f" sim {row['sim_ms']:.1f} + render {row['render_ms']:.1f} = {row['frame_ms']:.1f} ms"
              f" per frame (median of {row['frames']}), target <= {target} ms: "
              f"{verdict(row['frame_ms'] <= target)}; mean density error (every 10th frame) "
              f"{row['density_error_pct']:.2f} % (target <= {t['density_error_pct']} %: "
              f"{verdict(row['density_error_pct'] <= t['density_error_pct'])})")
    print("3. ns per particle per substep (pool, stirred; total wall / particle-substeps over the"
          " frames, a mean):")
    print("   dim  particles      ns   top systems (ns, same mean)")
    for row in r["flatness"]:
        top = sorted(row["systems"].items(), key=lambda kv: -kv[1])[:4]
        print(f"   {row['dim']}D  {row['particles']:9d} {row['ns']:7.0f}   "
              + ", ".join(f"{k} {v:.0f}" for k, v in top))
    for dim in (2, 3):
        ratio = r[f"flat_ratio_{dim}d"]
        if ratio:
            print(f"   {dim}D max/min from 10,000 up: {ratio:.2f} (target <= {t['flatness']}: "
                  f"{verdict(ratio <= t['flatness'])})")
    print("4. neighbour passes vs the limit probe (ns per particle per pass, same N, same run; "
          "ours a mean over the frames, the probe's a median of 10 runs; a pass over pair data "
          "vs cached_pass_probe.py's pressure pass, median of 50):")
    if r["passes"] is None:
        print("   (limit probe not found: pass --probe PATH)")
    else:
        worst = max(row[4] for row in r["passes"])
        for name, ns, kind, probe_ns, ratio in r["passes"]:
            print(f"   {name:26s} {ns:7.1f}   probe {kind:8s} {probe_ns:6.1f}   ratio {ratio:.2f}")
        print(f"   worst ratio {worst:.2f} (target <= {t['probe_ratio']}: {verdict(worst <= t['probe_ratio'])})")
    f = r["first_frame"]
    cold, warm = f["cold_s"], f["warm_s"]
    print(f"5. first frame of a fresh process ({f['particles']} particles, rendered; wall s from "
          f"spawn to exit): cold cache (one run) {cold:.1f} s (target <= {t['cold_s']}: "
          f"{verdict(cold <= t['cold_s'])}), warm (best of 2) {warm:.2f} s (target <= "
          f"{t['warm_s']}: {verdict(warm <= t['warm_s'])}); cold with engine.warm_up at the "
          f"start {f['cold_warm_up_s']:.1f} s ({verdict(f['cold_warm_up_s'] <= t['cold_s'])})")
    c = f["cold_parts"]
    slowest = sorted(c["systems"].items(), key=lambda kv: -kv[1])[:6]
    print(f"   cold, where it goes (s): imports {c['imports']:.1f}, scene {c['scene']:.1f}, first step "
          f"{c['step']:.1f} (" + ", ".join(f"{k} {v:.1f}" for k, v in slowest) + f"), first draw "
          f"{c['draw']:.1f}")
    m = r["memory"]
    print(f"6. memory at {m['particles']} particles (2D): (peak {m['peak'] / 2**20:.0f} MiB - loaded "
          f"{m['loaded'] / 2**20:.0f} MiB) / N = {m['bytes_per_particle']:.0f} bytes per particle "
          f"(target <= {t['bytes_per_particle']:.0f}: {verdict(m['bytes_per_particle'] <= t['bytes_per_particle'])})")
