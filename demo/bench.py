"""Benchmark: wall time per frame and per particle-substep of a scene, per system, beside the
machine's ceiling (../shared/tools/limit_probe.py) measured in the same run.

Modes (one per run):

    python -m demo.bench --scene dam_break --particles 20000 --frames 60 [--dim 3] [--json]
    python -m demo.bench --wait-policy both      # the same run under each OpenMP wait policy
    python -m demo.bench --render --particles 20000   # the metaball renderer at 1280×720
    python -m demo.bench --render --view 3d --particles 20000   # the 3D view (demo/render3d.py)
    python -m demo.bench --targets [--quick]     # the six speed figures (demo/bench_targets.py)
    python -m demo.bench --effects               # what each effect costs (demo/bench_effects.py)
    python -m demo.bench --drops [--rows 1,11]   # drop periods vs Lamb's (demo/bench_drops.py)
    python -m demo.bench --snapshot              # snapshot/restore/save/load costs
    python -m demo.bench --bodies                # floating boxes (demo/bench_bodies.py)
    python -m demo.bench --budget MS             # a frame budget on the pool (bench_budget.py)
    python -m demo.bench --warm-up               # first step after engine.warm_up, cold cache
    python -m demo.bench --lists                 # lasting neighbour lists (bench_lists.py)
    python -m demo.bench --one-search            # PBF's one search a substep (bench_passes.py)
    python -m demo.bench --peer                  # SPlisHSPlasH's dam break beside Flot's

Kernel compilation (or the numba cache load) happens in a warm-up run on a small scene first
and is reported as ``compile_s``, excluded from every other figure.
"""
import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import time

from demo.probes import CACHED_PASS_PROBE, LIMIT_PROBE, limit_probe_ns, load_probe
from demo.progress import Progress

# The engine (and the mode modules, which import it) are imported inside the functions that
# run a benchmark, not here: importing the engine sets the OpenMP environment (systems/core/
# runtime.py), and main() must first re-run itself under another --wait-policy with the
# environment untouched; --help stays quick too.
PROBE = LIMIT_PROBE


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m demo.bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="dam_break", help="a key of engine.scenes.SCENES")
    p.add_argument("--particles", type=int, default=20000, help="about this many particles")
    p.add_argument("--frames", type=int, default=60, help="1/60 s frames to time")
    p.add_argument("--dim", type=int, choices=(2, 3), default=2)
    p.add_argument("--solver", default="wcsph")
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    p.add_argument("--wait-policy", choices=("default", "active", "passive", "both"),
                   default=None, help="OpenMP wait policy; 'both' runs active and passive and "
                   "the default, each in a fresh process, and compares them")
    p.add_argument("--probe", default=str(PROBE), help="path of limit_probe.py ('' to skip)")
    p.add_argument("--render", action="store_true",
                   help="time the metaball renderer on the scene's state after --frames frames")
    p.add_argument("--size", default="1280x720", help="render size WxH (with --render)")
    p.add_argument("--view", choices=("2d", "3d"), default="2d", help="with --render: 2D, or "
                   "the 3D view (the 3D dam break, fast, 30 frames unless told otherwise)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--targets", action="store_true", help="the six speed figures of the "
                   "game-scale pool (demo/bench_targets.py)")
    p.add_argument("--quick", action="store_true", help="with --targets: small sizes only")
    p.add_argument("--effects", action="store_true", help="time a base scene and each effect "
                   "added to it (demo/bench_effects.py; --particles defaults to 5000 there)")
    p.add_argument("--drops", action="store_true", help="drop periods beside Lamb's, 2D and 3D")
    p.add_argument("--snapshot", action="store_true", help="what snapshot, restore, save and "
                   "load cost at 20,000 and 100,000 particles (demo/bench_snapshot.py)")
    p.add_argument("--pair-passes", action="store_true",
                   help="DFSPH's passes over stored pair data beside the cached-pass probe "
                   "(demo/bench_passes.py; 20,000 particles, 5 alternated runs, ~2 min)")
    p.add_argument("--dfsph-iterations", action="store_true", help="DFSPH's warm start and "
                   "minimum iterations, 20,000-particle dam break (bench_passes.py; ~2 min)")
    p.add_argument("--pbf-iterations", action="store_true",
                   help="PBF's compression against iterations and Chebyshev ρ on the stirred "
                   "pool (demo/bench_passes.py; --particles, default here 5,000; ~1 min)")
    p.add_argument("--bodies", action="store_true",
                   help="floating boxes of density 250, 500, 2000 moved by Flot and by pymunk "
                   "(once a frame, each substep): draught, bobbing, tilt (demo/bench_bodies.py)")
    p.add_argument("--budget", type=float, metavar="MS", help="the pool with a budget of MS")
    p.add_argument("--preset", default="fast", help="with --budget: the pool's preset")
    p.add_argument("--warm-up", action="store_true", help="the 20k pool after engine.warm_up")
    p.add_argument("--lists", action="store_true", help="lasting neighbour lists against none")
    p.add_argument("--one-search", action="store_true", help="the pool, PBF's one search or not")
    p.add_argument("--sleep", action="store_true", help="the game pool stirred, then asleep")
    p.add_argument("--sleep-rows", action="store_true", help="per-particle sleep, two basins")
    p.add_argument("--peer", action="store_true", help="SPlisHSPlasH and Flot alternated, 5 "
                   "rounds (demo/bench_peers.py; pip install pysplishsplash; ~1 min)")
    p.add_argument("--rows", default=None, help="with --drops: the rows (demo/bench_drops.py) "
                   "to run, e.g. 1,4 or 1-3,11 (default: all 13, 10-15 min; 1-11 about 2 min)")
    return p.parse_args(argv)


def warm_up(dim, solver):
    """Compile (or load from cache) every kernel the run will use; returns seconds."""
    t0 = time.perf_counter()
    from engine import scenes
    sim = scenes.build("dam_break", dim=dim, solver=solver, spacing=0.1 if dim == 2 else 0.2,
                       tank_depth=0.4)
    sim.step(1 / 60)
    return time.perf_counter() - t0


def run(args):
    from engine import runtime, scenes
    if args.threads:
        runtime.set_threads(args.threads)
    compile_s = warm_up(args.dim, args.solver)
    from demo.bench_passes import probe_ratios, solver_pass_rows
    sim = scenes.build(args.scene, particles=args.particles, dim=args.dim, solver=args.solver)
    sim.step(1 / 60)                         # first frame: lists sized, caches warm
    solver_pass_rows(sim, 1)                 # its pass times hold the kernels' compiling
    frame_ms, substeps, simulated, per_system = [], 0, 0.0, {}
    bar = Progress(args.frames, f"{args.scene} {sim.count} particles")
    for k in range(args.frames):
        t0 = time.perf_counter()
        info = sim.step(1 / 60)
        frame_ms.append(1e3 * (time.perf_counter() - t0))
        substeps += info.substeps
        simulated += info.simulated          # < 1/60 s in slow motion
        for name, ms in sim.timings.items():
            per_system[name] = per_system.get(name, 0.0) + ms
        bar.update(k + 1, f"{frame_ms[-1]:.0f} ms/frame")
    bar.close()
    total_ms = sum(frame_ms)
    ns = 1e6 * total_ms / (substeps * sim.count)
    passes = solver_pass_rows(sim, substeps)
    probe_ns = limit_probe_ns(args.probe, sim.count) if args.dim == 2 else None
    cached = None
    if args.dim == 2 and args.solver == "dfsph" and args.probe:
        probe = load_probe(str(CACHED_PASS_PROBE))
        if probe is not None:
            import numpy as np
            cached = probe.run(sim.count, np.float64)
    return {
        "scene": args.scene, "solver": args.solver, "dim": args.dim, "particles": sim.count,
        "frames": args.frames, **runtime.threading_report(),
        "substeps_per_frame": substeps / args.frames,
        "ms_per_frame": total_ms / args.frames,
        "ms_per_frame_median": statistics.median(frame_ms),
        "ns_per_particle_substep": ns,
        "simulated_s": simulated,
        # total wall time over total simulated time of the measured frames (slow motion counts)
        "wall_s_per_sim_s": total_ms / 1e3 / simulated if simulated else None,
        "systems_ms": {k: v / args.frames for k, v in per_system.items()},
        "systems_ns_per_particle_substep": {k: 1e6 * v / (substeps * sim.count)
                                            for k, v in per_system.items()},
        "compile_s": compile_s,
        "probe_ns_per_particle_substep": probe_ns,
        "ratio_to_probe": ns / probe_ns if probe_ns else None,
        "substeps_per_sim_s": substeps / simulated if simulated else None,
        "solver_passes": passes,
        "cached_pass_probe": cached,
        "ratio_to_cached_probe": probe_ratios(passes, cached) if cached else None,
    }


def run_render(args, argv=()):
    """Median and best ms of MetaballRenderer.draw (or with --view 3d WaterRenderer3D.draw)
    over 100 draws of one simulation state."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame
    if args.view == "3d":
        return run_render_3d(args, argv)

    from demo.render import Camera, MetaballRenderer
    from engine import scenes
    w, h = (int(v) for v in args.size.lower().split("x"))
    pygame.display.init()
    screen = pygame.display.set_mode((w, h))
    sim = scenes.build(args.scene, particles=args.particles, dim=args.dim, solver=args.solver)
    for _ in range(args.frames):
        sim.step(1 / 60)
    lo, hi = sim.domain
    camera = Camera.fit(lo, hi, (w, h), top=44)
    renderer = MetaballRenderer()
    pos, vel = sim.positions, sim.velocities
    tank = camera.rect(lo, hi)
    renderer.draw(screen, pos, vel, camera, sim.spacing, tank)    # compile / cache load
    times = []
    for _ in range(100):
        screen.fill((18, 20, 26))
        t0 = time.perf_counter()
        renderer.draw(screen, pos, vel, camera, sim.spacing, tank)
        times.append(1e3 * (time.perf_counter() - t0))
    return {"scene": args.scene, "particles": sim.count, "size": [w, h],
            "sim_time_s": sim.time, "render_ms_median": statistics.median(times),
            "render_ms_min": min(times)}


def run_render_3d(args, argv):
    """The 3D view: median and best ms of a draw (floor, water and tank), and each pass's
    median, over 100 draws of one state, seen by the demo's camera."""
    import pygame

    from demo.render3d import OrbitCamera, WaterRenderer3D, fluid_views
    from engine import scenes
    w, h = (int(v) for v in args.size.lower().split("x"))
    pygame.display.init()
    screen = pygame.display.set_mode((w, h))
    given = lambda flag: any(a == flag or a.startswith(flag + "=") for a in argv)   # noqa: E731
    options = dict(particles=args.particles, dim=3)
    if given("--solver"):
        options["solver"] = args.solver
    elif not given("--scene") or args.scene == "dam_break":
        options["preset"] = "fast"
    frames = args.frames if given("--frames") else 30
    sim = scenes.build(args.scene, **options)
    for _ in range(frames):
        sim.step(1 / 60)
    box = sim.domain
    camera = OrbitCamera.fit(*box, (w, h))
    renderer = WaterRenderer3D()
    pos, vel, _ = fluid_views(sim)
    renderer.draw(screen, pos, vel, camera, sim.spacing, box)      # compile / cache load
    times, passes = [], {}
    for _ in range(100):
        screen.fill((18, 20, 26))
        t0 = time.perf_counter()
        renderer.draw(screen, pos, vel, camera, sim.spacing, box)
        times.append(1e3 * (time.perf_counter() - t0))
        for name, ms in renderer.timings.items():
            passes.setdefault(name, []).append(ms)
    return {"scene": args.scene, "view": "3d", "particles": sim.count, "size": [w, h],
            "internal_size": list(renderer._size), "sim_time_s": sim.time,
            "render_ms_median": statistics.median(times), "render_ms_min": min(times),
            "passes_ms_median": {k: statistics.median(v) for k, v in passes.items()}}


def report(r):
    policy = r["wait_policy_in_force"] or f"unreadable (requested {r['wait_policy_requested']})"
    print(f"{r['scene']} ({r['solver']}, {r['dim']}D): {r['particles']} particles, "
          f"{r['threads']} threads, numba layer {r['threading_layer']}, OpenMP wait policy "
          f"in force {policy}")
    print(f"  compile/cache load  {r['compile_s']:.2f} s (excluded below)")
    print(f"  substeps per frame (mean)  {r['substeps_per_frame']:.1f}")
    print(f"  ms per 1/60 s frame: mean {r['ms_per_frame']:.1f}, median "
          f"{r['ms_per_frame_median']:.1f}")
    if r["wall_s_per_sim_s"]:
        print(f"  wall s per simulated s (total wall / total simulated over {r['frames']} frames,"
              f" {r['simulated_s']:.2f} s simulated)  {r['wall_s_per_sim_s']:.2f}")
    print(f"  ns per particle per substep (total wall / particle-substeps, a mean) "
          f"{r['ns_per_particle_substep']:.1f}")
    if r["probe_ns_per_particle_substep"]:
        print(f"  limit probe, ns per particle per substep (same N, same run; median of 3) "
              f"{r['probe_ns_per_particle_substep']:.1f}  -> ratio {r['ratio_to_probe']:.2f}")
    print("  per system (mean ms per frame, mean ns per particle per substep):")
    for name, ms in r["systems_ms"].items():
        print(f"    {name:18s} {ms:8.2f} {r['systems_ns_per_particle_substep'][name]:8.1f}")
    if r["solver_passes"]:
        if r["substeps_per_sim_s"]:
            print(f"  substeps per simulated s  {r['substeps_per_sim_s']:.0f}")
        print("  solver passes (ns per particle per pass, ns per pair, passes per substep"
              " [for an iteration pass: the iterations per substep]):")
        ratios = r["ratio_to_cached_probe"] or {}
        for name, p in r["solver_passes"].items():
            ratio = f"  {ratios[name]:.2f}x the probe's" if name in ratios else ""
            print(f"    {name:38s} {p['ns_per_particle']:7.1f} {p['ns_per_pair']:6.2f} "
                  f"{p['passes_per_substep']:6.2f}{ratio}")
    cached = r["cached_pass_probe"]
    if cached:
        print(f"  cached_pass_probe.py (same N, same process, float64, {cached['pairs_per_particle']:.1f}"
              f" pairs per particle): precompute {cached['precompute_ns']:.1f}, pressure pass "
              f"{cached['pressure_pass_ns']:.1f}, divergence pass {cached['divergence_pass_ns']:.1f}"
              " ns per particle (target for ours: <= 1.3x)")


def compare_policies(argv):
    """Run the benchmark once per wait policy, each in a fresh process (the policy is read
    when libgomp starts), and print them side by side: the policy requested, the one the
    OpenMP runtime reports in force."""
    rows = []
    for policy in ("default", "active", "passive"):
        env = dict(os.environ, FLOT_OMP_WAIT_POLICY=policy)
        env.pop("OMP_WAIT_POLICY", None)
        cmd = [sys.executable, "-m", "demo.bench", *argv, "--json"]
        out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
        rows.append(dict(json.loads(out), requested=policy))
    print("wait policy requested / in force   mean ms/frame  median ms/frame  "
          "ns/particle/substep (mean)  ratio to probe")
    for r in rows:
        ratio = f"{r['ratio_to_probe']:.2f}" if r["ratio_to_probe"] else "-"
        label = f"{r['requested']} / {r['wait_policy_in_force'] or 'unreadable'}"
        print(f"{label:33s} {r['ms_per_frame']:14.1f} {r['ms_per_frame_median']:16.1f} "
              f"{r['ns_per_particle_substep']:27.1f} {ratio:>15s}")
    return rows


def _policy_in_environment(policy):
    """Whether this process's environment already asks for ``policy`` (then no re-run)."""
    omp = os.environ.get("OMP_WAIT_POLICY", "").strip().lower()
    return (os.environ.get("FLOT_OMP_WAIT_POLICY", "default") == policy
            and omp == ("" if policy == "default" else policy))


def _print_now(line):
    print(line, flush=True)


def _json(args, result):
    """Print ``result`` as one JSON object with --json (the mode printed its table itself)."""
    if args.json:
        print(json.dumps(result))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    if args.wait_policy == "both":
        rest = [a for a in argv if a not in ("--wait-policy", "both", "--json",
                                             "--wait-policy=both")]
        return _json(args, compare_policies(rest))
    if args.wait_policy and not _policy_in_environment(args.wait_policy):
        env = dict(os.environ, FLOT_OMP_WAIT_POLICY=args.wait_policy)
        env.pop("OMP_WAIT_POLICY", None)         # else it would win over FLOT_OMP_WAIT_POLICY
        sys.exit(subprocess.call([sys.executable, "-m", "demo.bench", *argv], env=env))
    if args.targets:
        from demo.bench_targets import print_targets, run_targets
        result = run_targets(args.quick, args.frames if "--frames" in argv else 600, args.probe)
        return _json(args, result) if args.json else print_targets(result)
    if args.effects:
        from demo.bench_effects import coupling_rows, effects_table, print_coupling, print_table
        particles = args.particles if "--particles" in argv else 5000
        rows = effects_table(particles, args.frames)
        coupling = coupling_rows(frames=2 * args.frames)
        if args.json:
            print(json.dumps(dict(effects=rows, bodies=coupling)))
        else:
            print_table(rows, particles, args.frames)
            print_coupling(coupling)
        return
    if args.snapshot:
        from demo.bench_snapshot import run as snapshot_costs
        return _json(args, snapshot_costs(out=None if args.json else _print_now))
    if args.pair_passes:
        from demo.bench_passes import run as pair_passes
        return _json(args, pair_passes(out=(lambda line: None) if args.json else _print_now))
    if args.dfsph_iterations:
        from demo.bench_passes import dfsph_iterations
        return _json(args, dfsph_iterations(out=(lambda line: None) if args.json else _print_now))
    quiet = (lambda line: None) if args.json else _print_now
    if args.pbf_iterations:
        from demo.bench_passes import pbf_iterations
        count = args.particles if any(a.startswith("--particles") for a in argv) else 5000
        return _json(args, pbf_iterations(count, out=quiet))
    if args.peer:
        from demo.bench_peers import run as peer_rounds
        return _json(args, peer_rounds(out=quiet))
    if args.one_search:
        from demo.bench_passes import one_search
        return _json(args, one_search(args.particles, 5 * args.frames, out=quiet))
    if args.budget is not None:
        from demo.bench_budget import print_rows, run as budget_rows
        return print_rows(budget_rows(args.particles, args.budget, args.preset, 5 * args.frames))
    if args.sleep or args.sleep_rows:           # the island's, or per-particle sleep's
        bench = importlib.import_module("demo.bench_sleep_rows" if args.sleep_rows else
                                        "demo.bench_sleep")
        result = bench.run(args.particles)
        return _json(args, result) if args.json else bench.print_rows(result)
    if args.lists:
        from demo.bench_lists import run as list_rows
        count = args.particles if any(a.startswith("--particles") for a in argv) else 5000
        return _json(args, list_rows(count, out=None if args.json else _print_now))
    if args.warm_up:
        from demo.bench_targets import print_warm_up, warm_up_rows
        return print_warm_up(warm_up_rows())
    if args.bodies:
        from demo.bench_bodies import run as bodies_table, run_3d
        return _json(args, bodies_table(out=quiet) + run_3d(out=quiet))
    if args.drops:
        from demo.bench_drops import drops_table, parse_rows
        try:
            numbers = parse_rows(args.rows)
        except ValueError as error:
            sys.exit(str(error))
        rows, compile_s, total = drops_table(numbers, out=None if args.json else _print_now)
        return _json(args, dict(rows=rows, compile_s=compile_s, total_s=total))
    if args.render:
        result = run_render(args, argv)
        if not args.json:
            print(f"render {result['scene']} ({args.view}) at t = {result['sim_time_s']:.2f} s, "
                  f"{result['particles']} particles, {args.size}: median "
                  f"{result['render_ms_median']:.2f} ms, best {result['render_ms_min']:.2f} ms")
            if "passes_ms_median" in result:
                iw, ih = result["internal_size"]
                print(f"  per pass (median ms; internal {iw}x{ih}): " + ", ".join(
                    f"{k} {v:.2f}" for k, v in result["passes_ms_median"].items()))
            return
    else:
        result = run(args)
    if args.json:
        print(json.dumps(result))
    elif not args.render:
        report(result)


if __name__ == "__main__":
    main()
