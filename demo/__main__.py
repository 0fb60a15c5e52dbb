"""``python -m demo``: the pygame demo (see demo/app.py for the controls).

    python -m demo --headless --scene dam_break --frames 120 --screenshot out.png
    python -m demo --headless --scene pool_at_rest --frames 240 --stir 0.5,0.5:2.5,0.5 --record frames/
    python -m demo --headless --scene dam_break --dim 3 --frames 60 --screenshot out.png
    python -m demo --headless --frames 120 --stir 0.5,0.5:2.5,0.5 --record-inputs run.npz
    python -m demo --headless --replay run.npz      # the same state, bit for bit
"""
import argparse
import os
import sys


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m demo", description="Flot: stir the water.")
    p.add_argument("--scene", default="dam_break",
                   help="a built-in scene name (engine.scenes.names()) or a .toml scene file")
    p.add_argument("--headless", action="store_true",
                   help="no window (SDL_VIDEODRIVER=dummy); use with --frames")
    p.add_argument("--frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--size", default="1280x720", help="window size WxH in pixels")
    p.add_argument("--screenshot", default=None, help="save the last frame as this PNG")
    p.add_argument("--record", default=None,
                   help="save frames: a folder (numbered PNGs) or FILE.gif (needs Pillow)")
    p.add_argument("--stir", default=None, help="scripted stir path 'x0,y0:x1,y1[:...]' (m)")
    p.add_argument("--stir-speed", type=float, default=2.0, help="scripted stir speed (m/s)")
    p.add_argument("--particles", type=int, default=None, help="about this many particles")
    p.add_argument("--spacing", type=float, default=None, help="particle spacing (m)")
    p.add_argument("--dim", type=int, choices=(2, 3), default=None,
                   help="build the scene in 2D or 3D (a builder's dim=, a scene file X's X_3d)")
    p.add_argument("--view", choices=("2d", "3d"), default=None,
                   help="how a 3D scene is drawn: 3d (the default, demo/render3d.py) or 2d "
                   "(the side view)")
    p.add_argument("--record-inputs", default=None, metavar="FILE",
                   help="save this scene's inputs (frames, stirring) to FILE.npz for --replay")
    p.add_argument("--replay", default=None, metavar="FILE",
                   help="play back a --record-inputs FILE instead of a scene")
    p.add_argument("--budget-ms", type=float, default=None, metavar="MS",
                   help="milliseconds of simulation a frame may take (engine/frame_budget.py)")
    args = p.parse_args(argv)
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
        if w < 64 or h < 64:
            raise ValueError
        args.size = (w, h)
    except ValueError:
        p.error(f"--size wants WxH of at least 64x64, got {args.size!r}")
    if args.headless and args.frames is None:
        args.frames = 120
    if args.frames is not None and args.frames < 1:
        p.error("--frames must be at least 1")
    if args.budget_ms is not None and not args.budget_ms > 0:
        p.error(f"--budget-ms must be a positive number of milliseconds, got {args.budget_ms}")
    return args


def main(argv=None):
    args = parse_args(argv)
    if args.headless:
        os.environ["SDL_VIDEODRIVER"] = "dummy"
        os.environ["SDL_AUDIODRIVER"] = "dummy"
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    from demo.app import DEMO_SCENES, DemoApp, Recorder, StirPath, demo_scene
    from demo.progress import Progress
    from engine import SnapshotError
    from engine.replay import state_digest
    from engine.scene_file import SceneError
    from engine.warm_up import cache_is_cold, warm_up
    try:
        scene = demo_scene(args.scene, args.dim)
        stir = StirPath.parse(args.stir, args.stir_speed) if args.stir else None
    except ValueError as error:
        sys.exit(f"python -m demo: {error}")
    overrides = {}
    if args.particles:
        overrides["particles"] = args.particles
    if args.spacing:
        overrides["spacing"] = args.spacing
    if args.budget_ms:
        overrides["budget_ms"] = args.budget_ms
    warming = None
    if args.replay is None and cache_is_cold():     # a first run: compile in two processes
        _, name, options = DEMO_SCENES[scene]
        print("first run: compiling the kernels (numba caches them for the next run)")
        warming = warm_up(name, also=("demo.render:warm_up_kernels",), **dict(options, **overrides))
    try:
        app = DemoApp(scene, size=args.size, overrides=overrides, stir_path=stir,
                      view=args.view, record_inputs=args.record_inputs, replay=args.replay)
    except (SceneError, SnapshotError, OSError) as error:
        sys.exit(f"python -m demo: {error}")
    if args.view == "3d" and app.sim.dim != 3:
        sys.exit(f"python -m demo: --view 3d needs a 3D scene; {args.scene!r} is 2D here "
                 "(add --dim 3)")
    record = Recorder(args.record) if args.record else None
    progress = Progress(args.frames, args.scene) if args.frames else None
    try:
        frames = app.run(args.frames, screenshot=args.screenshot, record=record, progress=progress)
    finally:
        if warming is not None:          # the demo ends first: leave no process behind
            warming.stop()
    if progress is not None:
        progress.close()
    if args.frames:
        ms = sorted(app.frame_ms)
        print(f"{frames} frames of {app.label} ({app.sim.count} particles): median "
              f"{ms[len(ms) // 2]:.1f} ms per frame" + (f"; saved {args.screenshot}" if args.screenshot else "")
              + (f"; state {state_digest(app.sim)}" if args.record_inputs or args.replay else ""))


if __name__ == "__main__":
    main()
