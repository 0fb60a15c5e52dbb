"""``python -m demo.bench --budget MS``: the frame budget (engine/frame_budget.py) on the stirred
pool, beside the same pool without one.

Two simulations of the pool are built in one process and stepped alternately, frame by frame
(so the machine's drift between runs falls on both alike): one without a budget, one with
``budget_ms``. Only the simulation is timed (the budget is simulation time; the renderer's
1–2 ms are the game's). Printed for each: the median and 95th-percentile ms a frame, the
substeps a frame, how many frames each quality level took, and the mean density error (the
solver's own after each frame, and a density pass of its own every 10th frame). The frame
after each such pass is not timed: the pass leaves the caches cold, and those frames, a tenth
of all, read up to a third slower, which is the 95th percentile.
"""
import statistics
import time

from engine import measures, scenes


def run(particles=20000, budget_ms=8.0, preset="fast", frames=300, warm=30):
    rows = []
    sims = [scenes.build("pool", particles=particles, preset=preset) for _ in range(2)]
    sims[1].budget_ms = budget_ms
    records = [dict(ms=[], substeps=[], levels={}, solver_error=[], error=[]) for _ in sims]
    for k in range(warm + frames):
        for sim, r in zip(sims, records):
            t0 = time.perf_counter()
            info = sim.step(1 / 60)
            ms = 1e3 * (time.perf_counter() - t0)
            if k < warm:
                continue
            if k % 10 != 1:
                r["ms"].append(ms)
            r["substeps"].append(info.substeps)
            r["levels"][info.quality] = r["levels"].get(info.quality, 0) + 1
            r["solver_error"].append(info.density_error)
            if k % 10 == 0:
                r["error"].append(measures.compression_pct(measures.densities_now(sim),
                                                           sim.rest_density)[0])
    for sim, r in zip(sims, records):
        ms = sorted(r["ms"])
        rows.append(dict(particles=sim.count, preset=preset, budget_ms=sim.budget_ms,
                         p50_ms=ms[len(ms) // 2], p95_ms=ms[int(0.95 * len(ms))],
                         substeps=statistics.mean(r["substeps"]),
                         levels=dict(sorted(r["levels"].items())),
                         solver_error_pct=statistics.mean(r["solver_error"]),
                         density_error_pct=statistics.mean(r["error"])))
        sim.close()
    return rows


def print_rows(rows):
    print(f"stirred pool, {rows[0]['particles']} particles, {rows[0]['preset']} preset, "
          "simulation ms a frame (the two alternated in one process):")
    for r in rows:
        budget = "no budget" if r["budget_ms"] is None else f"budget {r['budget_ms']:g} ms"
        verdict = ""
        if r["budget_ms"] is not None:
            held = r["p95_ms"] <= 1.1 * r["budget_ms"]
            verdict = f"   p95 within 10 % of the budget: {'met' if held else 'NOT met'}"
        print(f"   {budget:15s} median {r['p50_ms']:6.2f}  p95 {r['p95_ms']:6.2f}  substeps "
              f"{r['substeps']:.2f}  levels {r['levels']}  density error {r['density_error_pct']:.2f} % "
              f"(solver's {r['solver_error_pct']:.2f} %){verdict}")
