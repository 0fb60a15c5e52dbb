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


def dfsph_run(particles, seconds, pair_data, **options):
    """Wall s per simulated s, substeps, pairs per particle, ns per particle per pass of each
    kind and iterations per substep of each solve, over ``seconds`` simulated after the first
    frame, with the mean density error the solves left (``options``: more DFSPH options)."""
    from engine import scenes
    sim = scenes.dam_break(particles=particles, solver="dfsph", solver_options=dict(
        dict(tolerance=0.1, divergence_tolerance=0.1, pair_data=pair_data), **options))
    sim.step(1 / 60)
    solver_pass_rows(sim, 1)
    substeps, errors = 0, []
    start, t0 = sim.time, time.perf_counter()
    while sim.time < start + seconds - 1e-9:
        info = sim.step(1 / 60)
        substeps += info.substeps
        errors.append(sim.solver_settings.density_error_pct)
    wall = time.perf_counter() - t0
    rows = solver_pass_rows(sim, substeps)
    passes = {name.removeprefix("dfsph: "): r["ns_per_particle"] for name, r in rows.items()}
    iterations = {solve: rows[f"dfsph: {solve} correction pass"]["passes_per_substep"]
                  for solve in ("divergence", "density")}
    return dict(particles=sim.count, wall_s_per_sim_s=wall / (sim.time - start),
                substeps=substeps, pairs_per_particle=pairs_per_particle(sim)[0],
                passes=passes, iterations=iterations,
                density_error_pct=statistics.mean(errors))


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
            iterations_per_substep=runs_[0]["iterations"],
            wall_s_per_sim_s=statistics.median(r["wall_s_per_sim_s"] for r in runs_),
            substeps=runs_[0]["substeps"], pairs_per_particle=runs_[0]["pairs_per_particle"],
            passes={name: statistics.median(r["passes"][name] for r in runs_) for name in names})
    if rows["probe"]:
        summary["probe"] = {key: statistics.median(r[key] for r in rows["probe"])
                            for key in ("pairs_per_particle", "precompute_ns",
                                        "pressure_pass_ns", "divergence_pass_ns")}
    for name, s in summary.items():
        out(f"{name}: " + ", ".join(_figure(k, v) for k, v in s.items() if k != "passes"))
        for pass_name, ns in s.get("passes", {}).items():
            out(f"    {pass_name}: {ns:.1f} ns per particle per pass")
    return summary


def _figure(key, value):
    if isinstance(value, dict):
        return f"{key} " + "/".join(f"{v:.2f}" for v in value.values())
    return f"{key} {value:.1f}" if isinstance(value, float) else f"{key} {value}"


# DFSPH settings of the iterations table (docs/performance.md): today's, then one change each
DFSPH_SETTINGS: tuple[dict, ...] = (dict(), dict(warm_start=0.0), dict(warm_start=1.0), dict(min_iterations=1),
                  dict(min_iterations=0), dict(min_iterations=3))


def dfsph_iterations(particles=20000, seconds=0.25, settings=DFSPH_SETTINGS, runs=2, out=print):
    """The dam break of ``run`` at 0.1 % with each setting (warm start share, minimum
    iterations), alternated ``runs`` times: wall s per simulated s (median), substeps,
    iterations per substep of each solve and the mean density error left."""
    rows = [[] for _ in settings]
    for _ in range(runs):
        for k, options in enumerate(settings):
            rows[k].append(dfsph_run(particles, seconds, True, **options))
    table = []
    for options, runs_ in zip(settings, rows):
        r = dict(runs_[0], settings=options or "defaults",
                 wall_s_per_sim_s=statistics.median(x["wall_s_per_sim_s"] for x in runs_))
        table.append(r)
        out(f"{r['settings']}: {r['wall_s_per_sim_s']:.2f} wall s per simulated s, "
            f"{r['substeps']} substeps, iterations per substep (divergence/density) "
            + "/".join(f"{v:.2f}" for v in r["iterations"].values())
            + f", mean density error {r['density_error_pct']:.3f} %")
    return table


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


# which pass of cached_pass_probe.py each kind of DFSPH iteration pass matches
PROBE_PASS = {"error pass": "divergence_pass_ns", "correction pass": "pressure_pass_ns"}


def pairs_per_particle(sim):
    """(fluid pairs, wall pairs) per particle of the lists now: the particle itself left out."""
    from systems.core.components import BoundaryNeighbours, FluidNeighbours
    n = sim.count
    fluid = float(sim.component(FluidNeighbours).count[:n].mean()) - 1.0
    walls = sim.components_of(BoundaryNeighbours)
    return fluid, float(walls.count[:n].mean()) if walls is not None else 0.0


def solver_pass_rows(sim, substeps):
    """{pass: ns per particle, ns per pair (fluid and wall pairs), passes per substep} of what
    the body's solver recorded since the last read (DFSPH and PBF keep ``pass_seconds``),
    which is then cleared."""
    records = [r for r in (getattr(c, "pass_seconds", None) for c in sim.components) if r]
    if not records:
        return {}
    fluid, walls = pairs_per_particle(sim)
    rows = {}
    for record in records:
        for name, (_, seconds, particle_passes) in record.items():
            ns = 1e9 * seconds / max(particle_passes, 1)
            rows[name] = dict(ns_per_particle=ns, ns_per_pair=ns / max(fluid + walls, 1e-9),
                              passes_per_substep=particle_passes / (sim.count * max(substeps, 1)))
        record.clear()
    return rows


def probe_ratios(rows, probe):
    """{pass: ratio to the probe's matching pass} of the DFSPH iteration passes in ``rows``."""
    out = {}
    for name, row in rows.items():
        for suffix, key in PROBE_PASS.items():
            if name.endswith(suffix):
                out[name] = row["ns_per_particle"] / probe[key]
    return out


def one_search(particles=20000, frames=300, warm=30, out=print):
    """``--one-search``: the stirred pool (fast preset) with PBF's one search a substep and
    with a grid of its own each substep, stepped alternately in one process; ms of simulation
    a frame (median) and ns per particle per substep from it, the systems' shares (their
    means over the frames, in ns per particle per substep), the mean compression
    (a density pass of its own every 10th frame, outside the timing)."""
    from engine import measures, presets, scenes
    fast = presets.PRESETS["fast"]["solver_options"]
    sims = {flag: scenes.build("pool", particles=particles, preset="fast",
                               solver_options=dict(fast, one_search=flag))
            for flag in (False, True)}
    ms = {flag: [] for flag in sims}
    shares = {flag: {} for flag in sims}
    errors = {flag: [] for flag in sims}
    substeps = dict.fromkeys(sims, 0)
    for k in range(warm + frames):
        for flag, sim in sims.items():
            t0 = time.perf_counter()
            info = sim.step(1 / 60)
            seconds = time.perf_counter() - t0
            if k < warm:
                continue
            ms[flag].append(1e3 * seconds)
            substeps[flag] += info.substeps
            for name, t in sim.timings.items():
                shares[flag][name] = shares[flag].get(name, 0.0) + t
            if k % 10 == 0:
                errors[flag].append(measures.compression_pct(measures.densities_now(sim),
                                                             sim.rest_density)[0])
    rows = []
    for flag, sim in sims.items():
        per = 1e6 / (substeps[flag] * sim.count)      # ms summed → ns per particle-substep
        median = statistics.median(ms[flag])
        rows.append(dict(one_search=flag, particles=sim.count, frames=frames, sim_ms=median,
                         substeps_per_frame=substeps[flag] / frames,
                         ns_per_particle=1e6 * median * frames / (substeps[flag] * sim.count),
                         systems_ns={n: per * t for n, t in shares[flag].items()},
                         compression_pct=statistics.mean(errors[flag])))
        r = rows[-1]
        out(f"one_search={flag}: {r['particles']} particles, {r['sim_ms']:.2f} ms a frame "
            f"(median of {frames}), {r['substeps_per_frame']:.2f} substeps, "
            f"{r['ns_per_particle']:.0f} ns/particle/substep, mean compression "
            f"{r['compression_pct']:.3f} %")
        out("    " + ", ".join(f"{n} {v:.1f}" for n, v in r["systems_ns"].items()))
    out(f"one search / own grid: {rows[1]['sim_ms'] / rows[0]['sim_ms']:.3f} of the frame")
    return rows
