"""Where a cold start's seconds go: each numba kernel's compile time, and numba's passes.

    python -m demo.bench_compile                        # the 20k pool's first rendered frame
    python -m demo.bench_compile --scene dam_break --particles 5000 --no-render --top 10
    python -m demo.bench_compile --serial               # the same with the serial twins

A fresh process with an empty numba cache (a private ``NUMBA_CACHE_DIR``) builds the scene,
steps one 1/60 s frame and draws it at 1280×720, as ``python -m demo.bench --targets`` item 5
does; numba's event API (``numba.core.event``, event ``numba:compile``) times every
compilation in it. A kernel's own seconds exclude the functions compiled inside it (the helpers
it calls, numba's overloads of builtins); its total includes them. The passes are numba's
compiler passes summed over the top-level compilations, so nothing is counted twice; a
parallel kernel's gufunc compiles inside ``native_parfor_lowering``. ``--serial`` runs every
kernel's serial twin instead (systems/core/parallel.py), as a game's first frames do while
``engine.warm_up`` runs on a cold cache.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from numba.core import event


class CompileTimes(event.Listener):
    """Seconds per compiled function (its own, and with what compiled inside it), and the
    dispatchers compiled at the top level (for their pass times)."""

    def __init__(self):
        self.own, self.total, self.top = {}, {}, []
        self._open = []        # [name, start, seconds of nested compilations]

    def on_start(self, ev):
        func = ev.data["dispatcher"].py_func
        self._open.append([f"{func.__module__}.{func.__qualname__}", time.perf_counter(), 0.0])

    def on_end(self, ev):
        name, start, nested = self._open.pop()
        seconds = time.perf_counter() - start
        self.own[name] = self.own.get(name, 0.0) + seconds - nested
        self.total[name] = self.total.get(name, 0.0) + seconds
        if self._open:
            self._open[-1][2] += seconds
        elif ev.data["dispatcher"] not in self.top:
            self.top.append(ev.data["dispatcher"])

    def passes(self):
        """{pass name: seconds} over the top-level compilations' pipelines."""
        out = {}
        for dispatcher in self.top:
            for overload in dispatcher.overloads.values():
                for pipeline in (overload.metadata or {}).get("pipeline_times", {}).values():
                    for name, t in pipeline.items():
                        name = name.split("_", 1)[1] if name[:1].isdigit() else name
                        out[name] = out.get(name, 0.0) + t.init + t.run + t.finalize
        return out


def first_frame(scene, particles, render, serial=False):
    """In this process (its numba cache empty): the phases' seconds and the compile times."""
    times = CompileTimes()
    event.register("numba:compile", times)
    t0 = time.perf_counter()
    from engine import scenes      # here, timed: the parent and --help never load the engine
    from systems.core import parallel
    parallel.use_serial(serial)
    t1 = time.perf_counter()
    sim = scenes.build(scene, particles=particles)
    if render:
        from demo.bench_targets import _render_setup
        screen, camera, tank, renderer = _render_setup(sim)
    t2 = time.perf_counter()
    sim.step(1 / 60)
    t3 = time.perf_counter()
    if render:
        renderer.draw(screen, sim.positions, sim.velocities, camera, sim.spacing, tank)
    t4 = time.perf_counter()
    return dict(phases=dict(imports=t1 - t0, scene=t2 - t1, step=t3 - t2, draw=t4 - t3),
                own=times.own, total=times.total, passes=times.passes())


def measure(scene="pool", particles=20000, render=True, serial=False):
    """``first_frame`` in a fresh process with an empty cache of its own."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, SDL_VIDEODRIVER="dummy",
                   PYGAME_HIDE_SUPPORT_PROMPT="1")
        args = [sys.executable, "-m", "demo.bench_compile", "--scene", scene,
                "--particles", str(particles), "--child"] + ([] if render else ["--no-render"]) + (
                ["--serial"] if serial else [])
        out = subprocess.run(args, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def report(r, top):
    p = r["phases"]
    print(f"first frame, cold cache: {sum(p.values()):.1f} s (imports {p['imports']:.1f}, scene "
          f"{p['scene']:.1f}, first step {p['step']:.1f}, draw {p['draw']:.1f}); compiling "
          f"{sum(r['own'].values()):.1f} s in {len(r['own'])} functions")
    print(f"  {'own s':>6} {'total s':>7}  function (the {top} slowest)")
    for name, own in sorted(r["own"].items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {own:6.2f} {r['total'][name]:7.2f}  {name}")
    print(f"  {'s':>6}  numba pass (the {top} slowest)")
    for name, seconds in sorted(r["passes"].items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {seconds:6.2f}  {name}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="pool", help="a key of engine.scenes.SCENES")
    parser.add_argument("--particles", type=int, default=20000)
    parser.add_argument("--no-render", action="store_true", help="step only, draw nothing")
    parser.add_argument("--top", type=int, default=15, help="how many rows to print")
    parser.add_argument("--serial", action="store_true",
                        help="run the kernels' serial twins (a first frame under engine.warm_up)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(first_frame(args.scene, args.particles, not args.no_render,
                                     args.serial)))
        return
    report(measure(args.scene, args.particles, not args.no_render, args.serial), args.top)


if __name__ == "__main__":
    main()
