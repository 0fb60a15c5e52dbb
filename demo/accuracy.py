"""What accuracy costs in time: every solver setting against the same scenes, error against
milliseconds.

    python -m demo.accuracy --quick --out accuracy/      # a couple of minutes
    python -m demo.accuracy --out accuracy/              # more resolutions; takes longer

Runs a matrix — solver × CFL number × tolerance or iterations × resolution, and the presets —
on the dam break (Koshizuka & Oka's 1 × 2 m column in a 4 × 3 m tank) and a pool at rest, and
writes accuracy.csv (every run), accuracy.md (the table) and accuracy.png (error against cost,
log axes, one marker per solver, the Pareto front of each resolution drawn). Float64 runs
only (tests/test_stability.py holds a float32 body's aggregates to float64's).

Error measures (engine.measures), averaged over the run's frames:
  mean_density_error_pct   mean over particles of max(ρ/ρ0 − 1, 0), recomputed at frame ends
  max_density_error_pct    the same particle-wise maximum (the worst particle of each frame)
  front_error              mean |Z − Z_KO| of the dam break's surge front (Z = x/L) over KO's data
  hydrostatic_error_pct    pool: mean |p − ρ0 g d| / (ρ0 g H) over the middle of the column
  kinetic_energy_ratio     pool: kinetic energy at the end / (M g H): 0 for water at rest
  volume_change_pct        Σ m/ρ against the rest volume of the same mass, at the end
"""
import argparse
import csv
import os
import pathlib
import statistics
import time

import numpy as np

from demo.progress import Progress
from engine import measures, scenes

COLUMNS = ["scene", "solver", "preset", "cfl", "tolerance_pct", "iterations", "particles",
           "mean_density_error_pct", "max_density_error_pct", "front_error",
           "hydrostatic_error_pct", "kinetic_energy_ratio", "volume_change_pct",
           "substeps_per_frame", "ms_per_frame", "wall_s_per_sim_s", "ns_per_particle_substep",
           "sim_seconds"]

# (solver, preset, cfl, options): the settings measured; presets appear by name
SETTINGS = [
    ("wcsph", "-", 0.15, {}),
    ("wcsph", "-", 0.08, {}),
    ("dfsph", "-", 0.4, dict(tolerance=1.0, divergence_tolerance=1.0)),
    ("dfsph", "-", 0.4, dict(tolerance=0.1, divergence_tolerance=0.1)),
    ("dfsph", "-", 0.2, dict(tolerance=0.1, divergence_tolerance=0.1)),
    ("dfsph", "-", 0.4, dict(tolerance=0.01, divergence_tolerance=0.1)),
    ("pbf", "-", 0.5, dict(iterations=2)),
    ("pbf", "-", 0.5, dict(iterations=5)),
    ("pbf", "-", 0.5, dict(iterations=8)),
    ("pbf", "fast", None, None),
    ("dfsph", "balanced", None, None),
    ("dfsph", "accurate", None, None),
]


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m demo.accuracy", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="one small resolution, short runs")
    p.add_argument("--out", required=True, help="folder for accuracy.csv, .md and .png")
    p.add_argument("--particles", type=int, nargs="*", default=None,
                   help="resolutions (default: 1000 quick; 1000 5000 20000 otherwise)")
    return p.parse_args(argv)


def build(scene, solver, preset, cfl, options, particles):
    kwargs = dict(particles=particles)
    if preset != "-":
        kwargs["preset"] = preset
    else:
        kwargs.update(solver=solver, cfl=cfl)
    if options:                 # with a preset, over the preset's own
        kwargs["solver_options"] = options
    if scene == "pool_at_rest":
        kwargs.update(width=2.0, depth=1.0)
    return scenes.build(scene, **kwargs)


def measure(scene, solver, preset, cfl, options, particles, seconds):
    """Run one setting; returns a CSV row (dict)."""
    sim = build(scene, solver, preset, cfl, options, particles)
    rho0 = sim.rest_density
    means, maxima, fronts, hydro = [], [], [], []
    wall = 0.0
    substeps = 0
    frames = int(round(seconds * 60))
    for k in range(frames):
        t0 = time.perf_counter()
        info = sim.step(1 / 60)
        wall += time.perf_counter() - t0
        substeps += info.substeps
        mean, most = measures.compression_pct(measures.densities_now(sim), rho0)
        means.append(mean)
        maxima.append(most)
        if scene == "dam_break":
            T, err = measures.front_error(sim, 1.0)
            if np.isfinite(err):
                fronts.append(abs(err))
        elif k >= frames // 2:
            hydro.append(measures.hydrostatic_error_pct(sim, 1.0))
    settings = sim.solver_settings
    row = dict(scene=scene, solver=sim.solver, preset=preset, cfl=sim.cfl,
               tolerance_pct=getattr(settings, "tolerance", ""),
               iterations=getattr(settings, "iterations", "") if sim.solver == "pbf" else "",
               particles=sim.count,
               mean_density_error_pct=statistics.fmean(means),
               max_density_error_pct=statistics.fmean(maxima),
               front_error=statistics.fmean(fronts) if fronts else "",
               hydrostatic_error_pct=statistics.fmean(hydro) if hydro else "",
               kinetic_energy_ratio=(measures.kinetic_energy(sim) /
                                     (float(np.sum(sim.masses)) * 9.81 * 1.0)
                                     if scene == "pool_at_rest" else ""),
               volume_change_pct=measures.volume_change_pct(sim),
               substeps_per_frame=substeps / frames, ms_per_frame=1e3 * wall / frames,
               wall_s_per_sim_s=wall / sim.time,
               ns_per_particle_substep=1e9 * wall / (substeps * sim.count),
               sim_seconds=sim.time)
    sim.close()
    return row


def write_csv(rows, path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def fmt(v, digits=3):
    if v == "" or v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def write_markdown(rows, path):
    head = ("| scene | solver | preset | CFL | tol % / iters | N | mean ρ err % | max ρ err % | "
            "front err | hydro err % | substeps/frame (mean) | ms/frame (mean) | wall s / sim s |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        knob = r["tolerance_pct"] if r["solver"] == "dfsph" else r["iterations"]
        lines.append(f"| {r['scene']} | {r['solver']} | {r['preset']} | {fmt(r['cfl'])} | "
                     f"{fmt(knob)} | {r['particles']} | {fmt(r['mean_density_error_pct'])} | "
                     f"{fmt(r['max_density_error_pct'])} | {fmt(r['front_error'])} | "
                     f"{fmt(r['hydrostatic_error_pct'])} | {fmt(r['substeps_per_frame'])} | "
                     f"{fmt(r['ms_per_frame'])} | {fmt(r['wall_s_per_sim_s'])} |")
    pathlib.Path(path).write_text("\n".join(lines) + "\n")


def pareto(points):
    """Indices of the points no other point beats on both cost and error (lower is better)."""
    order = sorted(range(len(points)), key=lambda k: (points[k][0], points[k][1]))
    front, best = [], float("inf")
    for k in order:
        if points[k][1] < best:
            front.append(k)
            best = points[k][1]
    return front


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    markers = {"wcsph": "o", "dfsph": "s", "pbf": "^"}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, scene in zip(axes, ("dam_break", "pool_at_rest")):
        sub = [r for r in rows if r["scene"] == scene]
        for solver, marker in markers.items():
            pts = [r for r in sub if r["solver"] == solver]
            ax.scatter([r["ms_per_frame"] for r in pts],
                       [max(r["mean_density_error_pct"], 1e-4) for r in pts],
                       marker=marker, s=46, label=solver)
            for r in pts:
                if r["preset"] != "-":
                    ax.annotate(r["preset"], (r["ms_per_frame"], max(r["mean_density_error_pct"], 1e-4)),
                                textcoords="offset points", xytext=(5, 4), fontsize=8)
        for style, n in zip(("--", "-.", ":", "-"), sorted({r["particles"] for r in sub})):
            pts = [(r["ms_per_frame"], max(r["mean_density_error_pct"], 1e-4))
                   for r in sub if r["particles"] == n]
            front = [pts[k] for k in pareto(pts)]
            ax.plot([p[0] for p in front], [p[1] for p in front], "k" + style, lw=1,
                    label=f"Pareto front, {n} particles")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.set_xlabel("mean ms per 1/60 s frame (this machine, 2 threads)")
        ax.set_ylabel("mean density error % (compression)")
        ax.set_title(f"{scene.replace('_', ' ')}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Flot: what accuracy costs in time")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    args = parse_args(argv)
    sizes = args.particles or ([1000] if args.quick else [1000, 5000, 20000])
    seconds = {"dam_break": 0.6 if args.quick else 1.0, "pool_at_rest": 1.0 if args.quick else 2.0}
    runs = [(scene, *setting, n) for n in sizes for scene in ("dam_break", "pool_at_rest")
            for setting in SETTINGS]
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bar = Progress(len(runs), "accuracy")
    rows = []
    started = time.perf_counter()
    for k, (scene, solver, preset, cfl, options, n) in enumerate(runs):
        rows.append(measure(scene, solver, preset, cfl, options, n, seconds[scene]))
        bar.update(k + 1, f"{scene} {solver} {preset}")
    bar.close()
    write_csv(rows, out / "accuracy.csv")
    write_markdown(rows, out / "accuracy.md")
    plot(rows, out / "accuracy.png")
    print(f"{len(rows)} runs in {time.perf_counter() - started:.0f} s -> "
          f"{os.fspath(out / 'accuracy.csv')}, accuracy.md, accuracy.png")


if __name__ == "__main__":
    main()
