"""Still water: how close a pool left at rest comes to hydrostatic pressure, rest and its volume.

    python -m demo.still_water                      # every solver, 2D, 3 s
    python -m demo.still_water --solver dfsph --profile
    python -m demo.still_water --dim 3 --seconds 3
    python -m demo.still_water --average 0.5 --profile   # also the mean over the last 0.5 s
    python -m demo.still_water --lattice hex --wall-pressure   # hexagonal, DFSPH's wall pressure
    python -m demo.still_water --lattice hex --solver dfsph --wall-pressure \
        --option hold_surface=true --option tolerance=0.001 --option max_iterations=1000  # at rest
    python -m demo.still_water --dim 3 --lattice fcc --xsph 0.06 --solver dfsph --wall-pressure \
        --option hold_surface=true --option tolerance=0.001 --option max_iterations=1000  # 3D too

The pool: 1 m wide, 0.5 m deep, 2 cm spacing (5 cm in 3D, 0.5 m deep along z), a plain
``add_block`` at rest (``--hydrostatic`` starts it hydrostatic instead; ``--lattice hex`` lays
it and the walls on the hexagonal lattice), 1/60 s frames, each solver at its own defaults.
The surface is the top particle centres' height plus half a row (a spacing on the square
lattice); the depth d is measured from there, the surface's drop from where it was laid.
The pool hydrostatic error is the median of |p − ρ0 g d| over the particles in the middle
40 % of the width, relative to the bottom pressure ρ0 g H, once without the bottom 5 cm and
once with it. The profile bins the same particles in bands one row high, from the surface
down, and gives each band's mean pressure over ρ0 g d.

``--average S`` adds the same figures averaged over the frames of the last S seconds: a pool
that rings (WCSPH's vertical acoustic mode has a period of 4H/c, four frames here) reads at 3 s
whatever phase it was caught in, and the mean tells that phase from a lasting error.
"""
import argparse
import json
import time

import numpy as np

from engine import Simulation
from systems.core import lattice
from systems.core.components import Kernel

SOLVERS = ("wcsph", "dfsph", "pbf")
FRAME_DT = 1.0 / 60.0


def row_distance(sim):
    """The distance between the rest lattice's rows (the spacing unless it is hexagonal)."""
    return lattice.row_distance(sim.spacing, sim.h, sim.lattice,
                                sim.component(Kernel).density_code)


def surface(sim):
    """The top particle centres' height plus half a row."""
    return float(sim.positions[:, 1].max()) + 0.5 * row_distance(sim)


def pool(solver, dim=2, spacing=None, hydrostatic=False, **options):
    """The still pool of the module docstring."""
    spacing = spacing or (0.02 if dim == 2 else 0.05)
    width, depth = 1.0, 0.5
    domain = (width, 0.8) + ((0.5,) if dim == 3 else ())
    sim = Simulation(dim=dim, domain=domain, spacing=spacing, solver=solver, **options)
    sim.add_block((0.0,) * dim, (width, depth) + ((0.5,) if dim == 3 else ()),
                  hydrostatic=hydrostatic)
    return sim


def measure(sim, block_height=0.5, floor_band=0.05):
    """The pool's figures now: a dict of the errors (percent of ρ0 g H), speeds (m/s), the
    surface's drop below the block's height (m) and the band profile (bands a row high)."""
    pos, p = sim.positions, sim.pressures
    s = row_distance(sim)
    g = float(np.linalg.norm(sim.gravity))
    rho0 = sim.rest_density
    top = surface(sim)
    depth = top - pos[:, 1]
    lo, hi = sim.domain
    width = hi[0] - lo[0]
    middle = np.abs(pos[:, 0] - (lo[0] + 0.5 * width)) <= 0.2 * width
    bottom = rho0 * g * top
    error = np.abs(p - rho0 * g * depth) / bottom
    above_floor = middle & (pos[:, 1] - lo[1] > floor_band)
    bands = []
    band = np.floor(depth / s).astype(int)
    for k in range(int(band[middle].max()) + 1 if np.any(middle) else 0):
        sel = middle & (band == k)
        if np.any(sel):
            exact = rho0 * g * float(depth[sel].mean())
            bands.append((k, float(depth[sel].mean()), float(p[sel].mean() / exact)))
    speed = np.linalg.norm(sim.velocities, axis=1)
    return dict(error_pct=100.0 * float(np.median(error[above_floor])),
                error_with_floor_pct=100.0 * float(np.median(error[middle])),
                speed_p99=float(np.percentile(speed, 99)), speed_max=float(speed.max()),
                sunk=block_height - top, bands=bands)


def average(readings):
    """The mean of several ``measure`` readings: errors and speeds averaged, and each band's
    ratio averaged over the readings that have that band (by its index from the surface)."""
    keys = ("error_pct", "error_with_floor_pct", "speed_p99", "speed_max", "sunk")
    mean = {key: float(np.mean([r[key] for r in readings])) for key in keys}
    bands = {}
    for r in readings:
        for k, d, ratio in r["bands"]:
            bands.setdefault(k, []).append((d, ratio))
    mean["bands"] = [(k, float(np.mean([d for d, _ in v])), float(np.mean([q for _, q in v])))
                     for k, v in sorted(bands.items())]
    return mean


def run(solver, dim=2, seconds=3.0, hydrostatic=False, average_seconds=0.0, **options):
    """(sim, first frame's reading, last frame's, wall seconds, mean over the last
    ``average_seconds`` or None)."""
    sim = pool(solver, dim, hydrostatic=hydrostatic, **options)
    laid = surface(sim)                     # the block's height as laid
    first = None
    frames = int(round(seconds / FRAME_DT))
    averaged = frames - int(round(average_seconds / FRAME_DT))
    readings = []
    t0 = time.perf_counter()
    for frame in range(frames):
        sim.step(FRAME_DT)
        if frame == 0:
            first = measure(sim, laid)
        if average_seconds > 0.0 and frame >= averaged:
            readings.append(measure(sim, laid))
    wall = time.perf_counter() - t0
    return sim, first, measure(sim, laid), wall, average(readings) if readings else None


def solver_option(text):
    """("key", value) of a ``--option key=value`` (the value read as JSON: 0.01, true)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise SystemExit(f"--option {text!r}: expected KEY=VALUE")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        raise SystemExit(f"--option {text!r}: {value!r} is not a JSON value") from None


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--solver", choices=SOLVERS, action="append",
                        help="a solver (repeatable; default: all three)")
    parser.add_argument("--dim", type=int, choices=(2, 3), default=2)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--hydrostatic", action="store_true", help="start hydrostatic")
    parser.add_argument("--lattice", choices=lattice.LATTICES, default="cubic",
                        help="the rest lattice the block and walls are laid on (2D: hex too)")
    parser.add_argument("--wall-pressure", action="store_true",
                        help="DFSPH's walls push with the pressure extrapolated from the fluid")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help="a solver option for the solvers but WCSPH, VALUE in JSON "
                             "(--solver dfsph --option hold_surface=true --option tolerance=0.001)")
    parser.add_argument("--xsph", type=float, default=None, metavar="C",
                        help="XSPH's strength (default: each solver's own, systems/xsph.py)")
    parser.add_argument("--profile", action="store_true", help="print the band profile")
    parser.add_argument("--average", type=float, default=0.0, metavar="S",
                        help="also print the figures averaged over the last S seconds")
    args = parser.parse_args(argv)
    print(f"still pool, {args.dim}D, {args.lattice} lattice"
          f"{', DFSPH with wall pressure' if args.wall_pressure else ''}"
          f"{f', XSPH {args.xsph:g}' if args.xsph is not None else ''}, "
          f"{'hydrostatic start' if args.hydrostatic else 'plain block'}, "
          f"{args.seconds:g} s of 1/60 s frames; errors in % of rho0 g H (median, middle 40 %)")
    print(f"{'solver':7s} {'particles':>9s} {'error':>7s} {'+floor':>7s} {'v p99':>9s} "
          f"{'v max':>9s} {'sunk':>8s} {'f1 v max':>9s} {'wall s':>7s}")
    for solver in args.solver or SOLVERS:
        chosen = dict(solver_option(text) for text in args.option) if solver != "wcsph" else {}
        if args.wall_pressure and solver == "dfsph":
            chosen["wall_pressure"] = True
        options = {"solver_options": chosen} if chosen else {}
        if args.xsph is not None:
            options["xsph"] = args.xsph
        sim, first, last, wall, mean = run(solver, args.dim, args.seconds, args.hydrostatic,
                                           args.average, lattice=args.lattice, **options)
        print(f"{solver:7s} {sim.count:9d} {last['error_pct']:6.2f}% {last['error_with_floor_pct']:6.2f}% "
              f"{1e3 * last['speed_p99']:6.2f}mm/s {1e3 * last['speed_max']:6.2f}mm/s "
              f"{1e3 * last['sunk']:6.2f}mm {1e3 * first['speed_max']:6.2f}mm/s {wall:7.1f}")
        if mean is not None:
            print(f"{'  mean':7s} {'':9s} {mean['error_pct']:6.2f}% {mean['error_with_floor_pct']:6.2f}% "
                  f"{1e3 * mean['speed_p99']:6.2f}mm/s {1e3 * mean['speed_max']:6.2f}mm/s "
                  f"{1e3 * mean['sunk']:6.2f}mm   (over the last {args.average:g} s)")
        if args.profile:
            print("   band  depth (m)  p / (rho0 g d)" + ("   mean" if mean else ""))
            means = {k: ratio for k, _, ratio in (mean["bands"] if mean else [])}
            for k, d, ratio in last["bands"]:
                extra = f"  {means[k]:8.3f}" if k in means else ""
                print(f"   {k:4d}  {d:9.3f}  {ratio:8.3f}{extra}")


if __name__ == "__main__":
    main()
