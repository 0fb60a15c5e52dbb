"""``python -m demo.bench --pair-passes``: DFSPH's iteration passes over stored pair data
beside ../shared/tools/cached_pass_probe.py, the ceiling for such a pass on this machine.

The 2D dam break at 20,000 particles (1 cm spacing, h = 2 cm), 0.1 % density and divergence
tolerance, 0.25 s simulated after one warm-up frame, with pair data and without, and the
probe's two passes at the same N (float64, its own lattice of about 10 pairs per particle),
the three alternated ``runs`` times in one process: the machine's speed drifts between runs,
so each figure is a median and each run of ours sits beside a run of the probe.

``python -m demo.bench --pbf-iterations``: PBF's compression on the stirred pool against its
iteration count and Chebyshev ρ (``pbf_iterations``).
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


# (iterations, Chebyshev ρ) of the PBF iterations table (docs/performance.md)
PBF_SETTINGS = ((4, 0.0), (3, 0.0), (3, 0.5), (3, 0.7), (3, 0.75), (3, 0.8), (3, 0.85), (3, 0.9),
                (2, 0.8), (4, 0.7), (4, 0.9))


def pbf_iterations(particles=5000, frames=240, settings=PBF_SETTINGS, out=print):
    """The stirred pool with the fast preset's other settings at each (iterations, ρ): mean
    compression sampled every 10th frame after the 30th, and the fastest particle seen (the
    stirrer sweeps at 2 m/s: far above that, the iteration diverged)."""
    import numpy as np

    from engine import measures, scenes
    rows = []
    for iterations, rho in settings:
        sim = scenes.build("pool", particles=particles,
                           solver_options=dict(iterations=iterations, chebyshev=rho))
        errors, fastest = [], 0.0
        for k in range(frames):
            sim.step(1 / 60)
            fastest = max(fastest, float(np.abs(sim.velocities).max()))
            if k >= 30 and k % 10 == 0:
                errors.append(measures.compression_pct(measures.densities_now(sim),
                                                       sim.rest_density)[0])
        rows.append(dict(particles=sim.count, iterations=iterations, chebyshev=rho,
                         compression_pct=statistics.mean(errors), fastest=fastest))
        out(f"{sim.count} particles, {iterations} iterations, chebyshev {rho}: mean "
            f"compression {rows[-1]['compression_pct']:.2f} %, fastest particle {fastest:.2f} m/s")
    return rows
