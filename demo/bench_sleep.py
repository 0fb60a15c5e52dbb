"""``python -m demo.bench --sleep``: sleeping water (systems/sleep.py) on the game pool.

1. The stirred pool (``scenes.build("pool")``, fast preset, the ``sleep`` effect on): ms of
   simulation a frame while the sweep stirs it; the sweep is removed and the pool left alone
   until it sleeps (frames and simulated seconds that takes); ms a frame asleep, and the ratio
   (target ≤ 30 %). Its surface (the mean of ``surface_height`` over the middle half) and its
   mean density the frame before it fell asleep and after two seconds asleep.
2. A blob dropped into the sleeping pool against the same blob dropped into the same pool
   kept awake (the same snapshot, with ``after`` = ∞ so the drag is the same and it never
   sleeps), and into the awake pool with the blob 1e-9 m to the side: the crest height at 2 m
   from the impact and the wave's speed between 2 and 4 m (when the rise first reaches half
   its crest, interpolated between frames), on the float64 pool (1e-9 m is below a float32
   position's resolution 16 m from the origin). Target: asleep − awake within twice awake − awake(1e-9) for both.
Only the simulation is timed, the frame that wakes included.
"""
import math
import statistics
import time

import numpy as np

from engine import measures, scenes
from systems.core.components import CellGrid, Fluid, SleepRows
from systems.sleep import Sleep, wake_rows

FRAME = 1.0 / 60.0


def surface(sim, lo, hi):
    xs = np.linspace(lo, hi, 9)
    return float(np.nanmean(sim.surface_height(xs)))


def timed(sim, frames):
    ms, infos = [], []
    for _ in range(frames):
        t0 = time.perf_counter()
        infos.append(sim.step(FRAME))
        ms.append(1e3 * (time.perf_counter() - t0))
    return ms, infos


def fall_asleep(particles=20000, stirred_frames=120, limit_s=60.0, dtype="float32",
                per_particle=False):
    sim = scenes.build("pool", particles=particles, dtype=dtype)
    sim.add_effect("sleep", particles=per_particle)
    timed(sim, 60)                                   # compile, and the sweep gets going
    stirred, _ = timed(sim, stirred_frames)
    sim.remove_effect("sweep")
    width = float(sim.domain[1][0])
    frames, before = 0, None
    t0 = time.perf_counter()
    while frames < limit_s / FRAME:
        last = (surface(sim, 0.25 * width, 0.75 * width), mean_density(sim))
        frames += 1
        if sim.step(FRAME).asleep:
            before = last
            break
    settle_wall = time.perf_counter() - t0
    return sim, dict(particles=sim.count, stirred_ms=statistics.median(stirred),
                     frames_to_sleep=frames, asleep=before is not None,
                     settle_wall_s=settle_wall, before=before)


def mean_density(sim):
    return float(np.mean(measures.densities_now(sim)))


def blob_drop(snap, particles, awake, offset=0.0, wait=60, after=90, per_particle=False):
    """The pool from ``snap`` (asleep), ``wait`` frames on (asleep, or awake with the same
    drag), then a 0.5 m square blob 0.5 m above the middle: (crest m, speed m/s, ms of the
    frame that dropped it, the surface under the drop before it m). ``per_particle``: the
    snapshot's pool slept particle by particle, and wakes so."""
    sim = scenes.build("pool", particles=particles, stir=False, dtype="float64")
    sim.add_effect("sleep", particles=per_particle)
    sim.restore(snap)
    if awake:
        nap = sim.component(Sleep)
        nap.after = math.inf
        nap.wake()
        rows = sim.components_of(SleepRows)
        if rows is not None:                # every particle awake, for good
            rows.data[:] = 0.0
            wake_rows(sim.component(CellGrid), sim.component(Fluid), None)
    for _ in range(wait):
        sim.step(FRAME)
    width = float(sim.domain[1][0])
    x0 = 0.5 * width + offset
    top = surface(sim, 0.4 * width, 0.6 * width)
    s = sim.spacing
    sim.add_block((x0 - 0.25, top + 0.5), (x0 + 0.25, top + 1.0))
    probes = (x0 + 2.0, x0 + 4.0)
    rest = [float(np.mean(sim.surface_height(np.linspace(p - s, p + s, 3)))) for p in probes]
    t0 = time.perf_counter()
    sim.step(FRAME)
    wake_ms = 1e3 * (time.perf_counter() - t0)
    series = [[], []]
    for _ in range(after):
        sim.step(FRAME)
        for k, p in enumerate(probes):
            series[k].append(float(np.mean(sim.surface_height(np.linspace(p - s, p + s, 3))))
                             - rest[k])
    crest = float(np.nanmax(series[0]))
    arrival = [arrives(np.array(y)) for y in series]
    speed = (probes[1] - probes[0]) / ((arrival[1] - arrival[0]) * FRAME)
    return crest, speed, wake_ms, top


def arrives(y):
    """The frame (interpolated) at which the rise first reaches half its largest value."""
    half = 0.5 * np.nanmax(y)
    k = int(np.argmax(y >= half))
    if k == 0:
        return 0.0
    return k - 1 + (half - y[k - 1]) / (y[k] - y[k - 1])


def run(particles=20000, asleep_frames=120):
    sim, r = fall_asleep(particles)
    if not r["asleep"]:
        return r
    width = float(sim.domain[1][0])
    asleep, _ = timed(sim, asleep_frames)
    r["asleep_ms"] = statistics.median(asleep)
    r["ratio"] = r["asleep_ms"] / r["stirred_ms"]
    r["after"] = (surface(sim, 0.25 * width, 0.75 * width), mean_density(sim))
    r["spacing"] = sim.spacing
    # float64: 1e-9 m is below a float32 position's resolution at x ≈ 16 m (2e-6 m)
    sim64, r["float64"] = fall_asleep(particles, dtype="float64")
    if not r["float64"]["asleep"]:
        return r
    snap = sim64.snapshot()
    drops = {"asleep": blob_drop(snap, particles, awake=False),
             "awake": blob_drop(snap, particles, awake=True),
             "awake, blob 1e-9 m aside": blob_drop(snap, particles, awake=True, offset=1e-9)}
    rows, r["per_particle"] = fall_asleep(particles, dtype="float64", per_particle=True)
    if r["per_particle"]["asleep"]:
        snap = rows.snapshot()
        drops["asleep particle by particle"] = blob_drop(snap, particles, awake=False,
                                                         per_particle=True)
        drops["the same pool, kept awake"] = blob_drop(snap, particles, awake=True,
                                                       per_particle=True)
    r["drops"] = drops
    return r


def print_rows(r):
    print(f"sleeping water: the game pool ({r['particles']} particles, fast preset, sleep effect "
          "defaults), python -m demo.bench --sleep")
    if not r["asleep"]:
        print(f"  did not fall asleep within {r['frames_to_sleep']} frames")
        return
    print(f"  stirred: {r['stirred_ms']:.2f} ms a frame (median); left alone, asleep after "
          f"{r['frames_to_sleep']} frames ({r['frames_to_sleep'] * FRAME:.1f} s simulated, "
          f"{r['settle_wall_s']:.1f} s wall)")
    verdict = "met" if r["ratio"] <= 0.3 else "NOT met"
    print(f"  asleep: {r['asleep_ms']:.3f} ms a frame (median): {100 * r['ratio']:.2f} % of "
          f"stirred (target <= 30 %: {verdict})")
    (h0, rho0), (h1, rho1) = r["before"], r["after"]
    print(f"  surface {h0:.4f} m the frame before it slept, {h1:.4f} m after 2 s asleep "
          f"(Δ {abs(h1 - h0) / r['spacing']:.3f} spacings, bound 0.5); mean density "
          f"{rho0:.2f} → {rho1:.2f} kg/m³ (Δ {100 * abs(rho1 / rho0 - 1):.3f} %, bound 0.5 %)")
    d = r["drops"]
    f = r["float64"]
    print(f"  a 0.5 m blob dropped 0.5 m into the middle of the float64 pool (asleep after "
          f"{f['frames_to_sleep']} frames), one second after it fell asleep:")
    print("  | pool | surface under the drop (m) | crest at 2 m (mm) | wave speed 2→4 m (m/s) "
          "| ms of the first frame awake |")
    print("  |---|---|---|---|---|")
    for name, (crest, speed, ms, top) in d.items():
        print(f"  | {name} | {top:.4f} | {1e3 * crest:.2f} | {speed:.3f} | {ms:.2f} |")
    # what separates two awake runs: the awake pool and the same with the blob 1e-9 m aside
    (cb, sb, _, _), (cc, sc, _, _) = d["awake"], d["awake, blob 1e-9 m aside"]
    bounds = (2 * abs(cb - cc), 2 * abs(sb - sc))
    for name, against in (("asleep", "awake"),
                          ("asleep particle by particle", "the same pool, kept awake")):
        if name not in d:
            continue
        (ca, sa, _, _), (cw, sw, _, _) = d[name], d[against]
        for label, x, y, bound in (("crest", ca, cw, bounds[0]), ("wave speed", sa, sw, bounds[1])):
            ok = abs(x - y) <= bound
            print(f"  {name}, {label}: |asleep − {against}| {abs(x - y):.3g} vs 2 × |awake − "
                  f"awake(1e-9)| {bound:.3g}: {'met' if ok else 'NOT met'}")
