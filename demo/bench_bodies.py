"""``python -m demo.bench --bodies``: floating bodies, Flot's own integration against the pymunk
bridge's two clocks (docs/bodies.md prints this table).

The Archimedes scene of tests/test_bodies.py: a 1.6 m pool 0.5 m deep at 2.5 cm spacing
(hydrostatic), a 0.8 × 0.4 m box (32 × 16 spacings; one that sinks 0.5 × 0.25 m, as in the
tests: the wide one squeezing the water from under it rebounds, docs/bodies.md) placed at its
expected draught, 4 s to settle, then 1 s measured: the mean submerged fraction, the bobbing (peak to peak of the
height, in spacings), the largest tilt, the bottom's mean height above the floor (in spacings;
for boxes that sink) and the median ms per frame.
Three ways to move the box: Flot integrates it (``sim.add_body``); pymunk does, stepped once a
frame with the frame's push (``split=1``); pymunk does, stepped with each of the water's
substeps (the bridge's default). WCSPH, ten times slower a frame, only the first.

Then 3D (tests/test_bodies_3d.py's Archimedes case): a 1 × 1 m tank 0.4 m deep at 5 cm, a
0.4 m cube (8 spacings) of density 500, each solver, the same 4 s and 1 s.
"""
import math
import statistics
import time

import numpy as np

from engine import Simulation

S = 0.025
def size(density):
    return (0.8, 0.4) if density < 1000.0 else (0.5, 0.25)
WAYS = ("flot", "pymunk, once a frame", "pymunk, each substep")


def _pool(solver):
    sim = Simulation(2, domain=(1.6, 1.0), spacing=S, solver=solver)
    sim.add_block((0.0, 0.0), (1.6, 0.5), hydrostatic=True)
    return sim


def settle(solver, density, way, settle_frames=240, frames=60):
    """One row of the table (module docstring)."""
    sim = _pool(solver)
    width, height = size(density)
    y = 0.5 + height / 2 - height * min(density, 900.0) / 1000.0
    if way == "flot":
        body = sim.add_body("box", size=(width, height), density=density, position=(0.8, y))
        step = lambda: sim.step(1 / 60)      # noqa: E731
    else:
        import pymunk                        # the optional extra: only this row needs it
        from engine.pymunk_bridge import couple
        space = pymunk.Space()
        space.gravity = (0.0, -9.81)
        space.collision_slop = 0.1 * S      # pymunk's default, 0.1 units, is 10 cm in metres
        pm = pymunk.Body()
        pm.position = (0.8, y)
        shape = pymunk.Poly.create_box(pm, (width, height))
        shape.density, shape.friction = density, 0.5
        space.add(pm, shape)
        coupling = couple(sim, space, walls=True)
        body = coupling.flot_bodies(pm)[0]
        split = 1 if way == WAYS[1] else None
        step = lambda: coupling.step(1 / 60, split)     # noqa: E731
    for _ in range(settle_frames):
        step()
    fractions, heights, tilt, ms = [], [], 0.0, []
    for _ in range(frames):
        t0 = time.perf_counter()
        step()
        ms.append(1e3 * (time.perf_counter() - t0))
        fractions.append(sim.submerged_fraction(body))
        heights.append(body.position[1])
        tilt = max(tilt, abs(math.remainder(body.angle, 2 * math.pi)))
    h = np.array(heights)
    return dict(solver=solver, density=density, way=way, fraction=float(np.mean(fractions)),
                bob=float(np.ptp(h) / S), tilt=tilt, bottom=float((h.mean() - height / 2) / S),
                ms=statistics.median(ms))


def run(solvers=("pbf", "dfsph", "wcsph"), densities=(250.0, 500.0, 2000.0), out=print):
    rows = []
    out("| solver | density | moved by | submerged | bobbing (spacings) | tilt (rad) "
        "| bottom above floor (spacings) | ms/frame |")
    out("|---|---|---|---|---|---|---|---|")
    for solver in solvers:
        for density in densities:
            for way in WAYS if solver != "wcsph" else WAYS[:1]:
                r = settle(solver, density, way)
                rows.append(r)
                bottom = f"{r['bottom']:.2f}" if density > 1000 else "–"
                out(f"| {solver} | {density:g} | {way} | {r['fraction']:.3f} | {r['bob']:.2f} "
                    f"| {r['tilt']:.3f} | {bottom} | {r['ms']:.1f} |")
    return rows


def settle_3d(solver, density=500.0, side=0.4, settle_frames=240, frames=60):
    """One row of the 3D table (module docstring)."""
    sim = Simulation(3, domain=(1.0, 0.8, 1.0), spacing=0.05, solver=solver)
    sim.add_block((0.0, 0.0, 0.0), (1.0, 0.4, 1.0), hydrostatic=True)
    cube = sim.add_body("box", size=(side,) * 3, density=density,
                        position=(0.5, 0.4 + side / 2 - side * density / 1000.0, 0.5))
    for _ in range(settle_frames):
        sim.step(1 / 60)
    fractions, heights, tilt, ms = [], [], 0.0, []
    for _ in range(frames):
        t0 = time.perf_counter()
        sim.step(1 / 60)
        ms.append(1e3 * (time.perf_counter() - t0))
        fractions.append(sim.submerged_fraction(cube))
        heights.append(cube.position[1])
        tilt = max(tilt, 2.0 * math.asin(min(1.0, float(np.linalg.norm(cube.angle[1:])))))
    return dict(solver=solver, density=density, dim=3, fraction=float(np.mean(fractions)),
                bob=float(np.ptp(heights) / 0.05), tilt=tilt, ms=statistics.median(ms))


def run_3d(solvers=("pbf", "dfsph", "wcsph"), out=print):
    rows = []
    out("| solver (3D) | density | submerged | bobbing (spacings) | tilt (rad) | ms/frame |")
    out("|---|---|---|---|---|---|")
    for solver in solvers:
        r = settle_3d(solver)
        rows.append(r)
        out(f"| {solver} | {r['density']:g} | {r['fraction']:.3f} | {r['bob']:.2f} "
            f"| {r['tilt']:.3f} | {r['ms']:.1f} |")
    return rows
