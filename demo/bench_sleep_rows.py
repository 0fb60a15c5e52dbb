"""``python -m demo.bench --sleep-rows``: per-particle sleep (systems/sleep.py) on the game pool.

The 20k game pool (``scenes.build("pool")``, fast preset, float32) split by a wall of boundary
particles at a third of its width: the sweep stirs the left basin for good, the right one is
left alone. Two copies of it in one process: one with ``sleep(particles=True)``, one with the
island sleep (which cannot sleep here: the left basin never stops). The first is stepped until
95 % of the right basin sleeps; then the two are timed alternately, ``rounds`` times
``frames`` frames each (median ms a frame, simulation only). Printed too: the share asleep, and
the right basin's surface height and mean density from the frame before its first particle
slept to the end, and its fastest particle then. Then the same with three crates (density
500) floating on the right basin, whose water per-particle sleep keeps awake around them (only
awake particles push on bodies): stepped until 85 % of the basin sleeps, with the crates'
heights over the timed frames.
"""
import statistics

import numpy as np

from demo.bench_sleep import FRAME, timed
from engine import scenes
from systems.core.components import Fluid, SleepRows


def basins(particles, per_particle, crates=0):
    sim = scenes.build("pool", particles=particles, stir=False)
    width, depth = float(sim.domain[1][0]), 30 * sim.spacing
    wall = width / 3.0
    sim.remove_particles(lambda x: np.abs(x[:, 0] - wall) < 1.5 * sim.spacing)
    xs = wall + sim.spacing * np.arange(-1, 2)
    ys = sim.spacing * np.arange(0, round(1.6 * depth / sim.spacing))
    sim.add_boundary(np.array([(x, y) for x in xs for y in ys]))
    sim.add_effect("sweep", points=[(0.1 * width, 0.5 * depth), (wall - 0.1 * width, 0.5 * depth)],
                   speed=2.0, radius=6 * sim.spacing)
    sim.add_effect("sleep", particles=per_particle)
    s = sim.spacing
    for k in range(crates):              # dropped onto the right basin's surface
        x = wall + (k + 1) / (crates + 1) * (width - wall)
        sim.add_body("box", size=(6 * s, 3 * s), density=500.0, position=(x, depth + 1.5 * s))
    return sim, wall


def right_basin(sim, wall):
    right = sim.positions[:, 0] > wall + 2 * sim.spacing
    return right, float(sim.positions[right, 1].max()), float(sim.densities[right].mean())


def run(particles=20000, frames=60, rounds=3, limit_s=60.0):
    """The two basins alone, then with three floating crates."""
    return dict(basins=run_scene(particles, frames, rounds, limit_s),
                crates=run_scene(particles, frames, rounds, limit_s, crates=3, share=0.85))


def run_scene(particles, frames, rounds, limit_s, crates=0, share=0.95):
    rows, wall = basins(particles, True, crates)
    island, _ = basins(particles, False, crates)
    timed(island, 30)                                   # compile both (ms, step infos)
    fluid = rows.component(Fluid)
    before, k = None, 0
    while k < limit_s / FRAME:
        state = right_basin(rows, wall)
        rows.step(FRAME)
        k += 1
        if before is None and fluid.asleep:
            before = state
        right = rows.positions[:, 0] > wall + 2 * rows.spacing
        asleep = rows.component(SleepRows).data[:rows.count, 1] != 0.0
        if np.count_nonzero(asleep & right) >= share * np.count_nonzero(right):
            break
    slept = dict(right_asleep=k < limit_s / FRAME, share=share)
    per, whole, heights = [], [], []
    for _ in range(rounds):
        per += timed(rows, frames)[0]
        whole += timed(island, frames)[0]
        heights.append([b.position[1] for b in rows.bodies])
    right, top, rho = right_basin(rows, wall)
    return dict(particles=rows.count, frames_to_sleep=k, **slept,
                asleep_share=fluid.asleep / fluid.count,
                per_particle_ms=statistics.median(per), island_ms=statistics.median(whole),
                ratio=statistics.median(per) / statistics.median(whole),
                surface_before=before[1] if before else None, surface_after=top,
                density_before=before[2] if before else None, density_after=rho,
                right_fastest=float(np.linalg.norm(rows.velocities[right], axis=1).max()),
                crate_heights=heights)


def print_rows(result):
    for r, crates in ((result["basins"], ""), (result["crates"], ", three crates afloat on the right")):
        print_scene(r, crates)


def print_scene(r, crates):
    print(f"game pool of {r['particles']} particles in two basins (the left third stirred"
          f"{crates}), fast preset, float32")
    slept = "asleep after" if r["right_asleep"] else "NOT asleep within"
    print(f"  right basin {100 * r['share']:.0f} % {slept} {r['frames_to_sleep']} frames; "
          f"{100 * r['asleep_share']:.1f} % of all particles asleep")
    print(f"  per-particle sleep {r['per_particle_ms']:.2f} ms a frame against island sleep "
          f"{r['island_ms']:.2f} (median, alternated): {r['ratio']:.2f}")
    if r["surface_before"] is not None:
        print(f"  right basin: surface {r['surface_before']:.4f} -> {r['surface_after']:.4f} m, "
              f"mean density {r['density_before']:.2f} -> {r['density_after']:.2f} kg/m3, "
              f"fastest {r['right_fastest']:.4f} m/s")
    if r["crate_heights"] and r["crate_heights"][0]:
        heights = np.array(r["crate_heights"])       # (rounds, crates), after each round
        print("  crates' heights after each timed round: "
              + "; ".join(" ".join(f"{y:.4f}" for y in row) for row in heights)
              + f" m (spread {1e3 * float(np.ptp(heights, axis=0).max()):.1f} mm)")
