"""``python -m demo.bench --pair-passes``: DFSPH's iteration passes over stored pair data
beside ../shared/tools/cached_pass_probe.py, the ceiling for such a pass on this machine.

The 2D dam break at 20,000 particles (1 cm spacing, h = 2 cm), 0.1 % density and divergence
tolerance, 0.25 s simulated after one warm-up frame, with pair data and without, and the
probe's two passes at the same N (float64, its own lattice of about 10 pairs per particle),
the three alternated ``runs`` times in one process: the machine's speed drifts between runs,
so each figure is a median and each run of ours sits beside a run of the probe.
"""
import statistics
import time

from demo.probes import CACHED_PASS_PROBE, load_probe


def dfsph_run(particles, seconds, pair_data):
    """Wall s per simulated s, substeps, pairs per particle and ns per particle per pass of
    each kind, over ``seconds`` simulated after the first frame."""
    from demo.bench_targets import solver_passes
    from engine import scenes
    from systems.core.components import FluidNeighbours
    sim = scenes.dam_break(particles=particles, solver="dfsph", solver_options=dict(
        tolerance=0.1, divergence_tolerance=0.1, pair_data=pair_data))
    sim.step(1 / 60)
    solver_passes(sim)
    substeps = 0
    start, t0 = sim.time, time.perf_counter()
    while sim.time < start + seconds - 1e-9:
        info = sim.step(1 / 60)
        substeps += info.substeps
    wall = time.perf_counter() - t0
    passes = {name.removeprefix("dfsph: "): ns for name, (_, ns) in solver_passes(sim).items()}
    nbrs = sim.component(FluidNeighbours)
    pairs = float(nbrs.count[:sim.count].mean()) - 1.0          # without the particle itself
    return dict(particles=sim.count, wall_s_per_sim_s=wall / (sim.time - start),
                substeps=substeps, pairs_per_particle=pairs, passes=passes)


def run(particles=20000, seconds=0.25, runs=5, out=print):
    probe = load_probe(str(CACHED_PASS_PROBE))
    import numpy as np
    rows = {True: [], False: [], "probe": []}
    for k in range(runs):
        for pair_data in (True, False):
            rows[pair_data].append(dfsph_run(particles, seconds, pair_data))
        if probe is not None:
            rows["probe"].append(probe.run(particles, np.float64))
        out(f"run {k + 1}/{runs}: with pair data {rows[True][-1]['wall_s_per_sim_s']:.2f}, "
            f"without {rows[False][-1]['wall_s_per_sim_s']:.2f} wall s per simulated s"
            + (f"; probe pressure pass {rows['probe'][-1]['pressure_pass_ns']:.1f} ns"
               if rows["probe"] else ""))
    summary = {}
    for key in (True, False):
        runs_ = rows[key]
        names = runs_[0]["passes"]
        summary["with pair data" if key else "without"] = dict(
            wall_s_per_sim_s=statistics.median(r["wall_s_per_sim_s"] for r in runs_),
            substeps=runs_[0]["substeps"], pairs_per_particle=runs_[0]["pairs_per_particle"],
            passes={name: statistics.median(r["passes"][name] for r in runs_) for name in names})
    if rows["probe"]:
        summary["probe"] = {key: statistics.median(r[key] for r in rows["probe"])
                            for key in ("pairs_per_particle", "precompute_ns",
                                        "pressure_pass_ns", "divergence_pass_ns")}
    for name, s in summary.items():
        out(f"{name}: " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                    for k, v in s.items() if k != "passes"))
        for pass_name, ns in s.get("passes", {}).items():
            out(f"    {pass_name}: {ns:.1f} ns per particle per pass")
    return summary
