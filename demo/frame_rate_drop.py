"""Still water when the frame rate drops: does a calm pond keep its surface?

    python -m demo.frame_rate_drop                      # 60 → 50 → 60 fps, the fast preset
    python -m demo.frame_rate_drop --to-fps 45 --seconds 2
    python -m demo.frame_rate_drop --cost                # and what it costs in a dam break

A 1 × 0.3 m basin at 2 cm, the ``fast`` preset, calmed for 3 s at 60 fps (2 substeps of
1/120 s a frame) by the sleep effect's drag (it never sleeps here), then run for ``--seconds``
at ``--to-fps`` (3 substeps of 1/150 s at 50 fps) and as long again at 60 fps. PBF leaves still
water compressed by an amount that goes as the substep squared, so shorter substeps expand it;
``stiffness_dt`` (systems/pbf.py's ``epsilon``) keeps every substep as stiff as a 1/120 s one.
For each setting it prints the mean density before, the surface's largest move from where it
was and the largest 99th-percentile speed, in each of the two phases. ``--cost`` also prints
what the setting costs where the CFL limit keeps the substeps short: demo.accuracy's
measures of the ``fast`` dam break (1 s) and its 2 × 1 m pool at rest (2 s) at 5,000 particles.
"""
import argparse

import numpy as np

from demo import accuracy
from engine import Simulation

SPACING = 0.02
SETTINGS = {"stiffness_dt=0 (the preset)": 0.0, "stiffness_dt=1/120": 1.0 / 120.0}


def surface(sim):
    """The top row's mean height (m): 50 particles across the 1 m basin."""
    return float(np.sort(sim.positions[:, 1])[-50:].mean())


def phase(sim, fps, frames, start):
    """Step ``frames`` frames at ``fps``: (largest |surface − start| in m, largest p99 speed in
    m/s, substeps of the last frame)."""
    moved, fastest, substeps = 0.0, 0.0, 0
    for _ in range(frames):
        substeps = sim.step(1.0 / fps).substeps
        speed = np.linalg.norm(sim.velocities, axis=1)
        moved = max(moved, abs(surface(sim) - start))
        fastest = max(fastest, float(np.percentile(speed, 99)))
    return moved, fastest, substeps


def run(stiffness_dt, to_fps, seconds, calm=3.0):
    """(mean density after ``calm`` s at 60 fps, ``phase`` at ``to_fps``, ``phase`` back at 60)."""
    sim = Simulation(dim=2, domain=(1.0, 0.6), spacing=SPACING, preset="fast",
                     solver_options=dict(stiffness_dt=stiffness_dt))
    sim.add_block((0.0, 0.0), (1.0, 0.3))
    sim.add_effect("sleep", speed=1e-6, after=1e9, settle=0.5)     # the calm drag only
    for _ in range(round(calm * 60.0)):
        sim.step(1.0 / 60.0)
    rho, start = float(sim.densities.mean()), surface(sim)
    drop = phase(sim, to_fps, round(seconds * to_fps), start)
    back = phase(sim, 60.0, round(seconds * 60.0), start)
    return rho, drop, back


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m demo.frame_rate_drop",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--to-fps", type=float, default=50.0, help="the dropped frame rate")
    parser.add_argument("--seconds", type=float, default=1.0, help="how long each phase lasts")
    parser.add_argument("--cost", action="store_true",
                        help="also the dam break's and the deep pool's density error")
    args = parser.parse_args(argv)
    print(f"{'setting':28s} {'ρ at 60 fps':>12s} | at {args.to_fps:g} fps: surface moved, p99 "
          f"speed, substeps | back at 60 fps: the same")
    for name, stiffness_dt in SETTINGS.items():
        rho, drop, back = run(stiffness_dt, args.to_fps, args.seconds)
        print(f"{name:28s} {rho:8.2f} kg/m³ | {1e3 * drop[0]:6.2f} mm {1e3 * drop[1]:7.1f} mm/s"
              f" {drop[2]:2d} | {1e3 * back[0]:6.2f} mm {1e3 * back[1]:7.1f} mm/s {back[2]:2d}",
              flush=True)
    if not args.cost:
        return
    print(f"{'setting':28s} mean density error: dam break (1 s) | pool at rest (2 s), substeps")
    for name, stiffness_dt in SETTINGS.items():
        options = dict(stiffness_dt=stiffness_dt)
        dam, pool = (accuracy.measure(scene, "pbf", "fast", None, options, 5000, seconds)
                     for scene, seconds in (("dam_break", 1.0), ("pool_at_rest", 2.0)))
        print(f"{name:28s} {dam['mean_density_error_pct']:6.2f} % "
              f"({dam['substeps_per_frame']:.2f} a frame) | {pool['mean_density_error_pct']:6.2f} % "
              f"({pool['substeps_per_frame']:.2f})", flush=True)


if __name__ == "__main__":
    main()
