"""``python -m demo.bench --drops``: the surface-tension drop periods beside Lamb's.

A weightless drop of water (no gravity, no viscosity, the ``surface_tension`` effect at σ),
a lattice disc (2D) or sphere (3D) of radius R, is relaxed for one Lamb period with its
velocities damped, then given the mode-2 velocity field v = A (x, −y[, 0]) with A = 0.05 ω
(5 % of R in amplitude) and followed for 2.5 periods; its period is twice the mean interval
between the zero crossings of mean(x² − y²). Lamb (1932), Hydrodynamics §275 (2D) and §262
(3D), mode 2: T = 2π√(ρR³/(6σ)) for the cylinder, 2π√(ρR³/(8σ)) for the sphere.

The rows (``ROWS``; ``--rows 1,12`` runs some of them, by their number):

    2D, DFSPH, σ = 10 N/m, R = 0.10 m at 1 cm, 5 mm and 6.7 mm spacing
    2D, R = 0.10 m at 1 cm: WCSPH; PBF with its tensile correction off (``tensile_k=0``)
    2D, DFSPH at 1 cm: σ = 2.5 and 40 N/m; R = 0.15 and 0.20 m
    2D, DFSPH: R = 0.05 m at 5 mm
    3D, DFSPH, σ = 10 N/m, R = 0.10 m at R/8, R/10 and R/12 spacing

Each row's wall time is printed beside it (kernel compilation excluded: a small drop of each
solver and dimension runs first, its time printed as compile). tests/test_surface_tension.py
measures the same way. On the 2-core machine with little else running, the 2D rows took
0.4-40 s each (5 mm and 6.7 mm the longest) and the 3D rows 13, ~250 and ~250 s: the whole
table 10-15 minutes, most of it rows 12 and 13 (``--rows 1-11``: about two minutes). With other
jobs on the cores a row can take 100 times as long (row 1: 0.6 s alone, 47-170 s shared).
"""
import math
import statistics
import time

import numpy as np

from engine import Simulation
from systems.core.components import Velocity

RHO = 1000.0        # water's rest density, kg/m³ (the engine's default material)


def drop_period_2d(sigma, R, rho_in, rho_out=0.0, n=2):
    """Lamb (1932), Hydrodynamics §275, 2D (cylindrical) drop, mode n:
    ω² = (n³ − n) σ / ((ρ_in + ρ_out) R³); returns the period 2π/ω (s). Copied from
    ../shared/reference/validation.py."""
    omega = math.sqrt((n ** 3 - n) * sigma / ((rho_in + rho_out) * R ** 3))
    return 2.0 * math.pi / omega


def drop_period_3d(sigma, R, rho, n=2):
    """Lamb (1932), Hydrodynamics §262, a spherical drop in vacuum, mode n:
    ω² = n (n − 1)(n + 2) σ / (ρ R³); mode 2 gives 2π√(ρR³/(8σ)) (s)."""
    omega = math.sqrt(n * (n - 1) * (n + 2) * sigma / (rho * R ** 3))
    return 2.0 * math.pi / omega


def lamb_period(sigma, R, dim, rho=RHO):
    """The mode-2 period (s) of a drop of radius R: Lamb's cylinder (2D) or sphere (3D)."""
    return drop_period_2d(sigma, R, rho) if dim == 2 else drop_period_3d(sigma, R, rho)


def lattice_ball(R, spacing, dim, centre=0.5):
    """Square-lattice points within R of the centre: a disc (2D) or a sphere (3D)."""
    axis = np.arange(-R, R + 1e-9, spacing)
    grids = np.meshgrid(*([axis] * dim), indexing="ij")
    points = np.stack([g.ravel() for g in grids], axis=1)
    return points[np.sum(points ** 2, axis=1) <= R * R] + centre


def oscillating_drop(R=0.1, spacing=0.01, sigma=10.0, solver="dfsph", periods=2.5, dim=2,
                     solver_options=None):
    """A lattice disc (2D) or sphere (3D) in a 1 m box, no gravity, relaxed for one Lamb period
    (velocities × 0.85 each 1/60 s frame), then given the mode-2 velocity field
    v = A (x, −y[, 0]) (5 % of R in amplitude) and followed for ``periods``; returns
    (times, mean(x² − y²), Lamb's period, the simulation). ``solver_options`` None: PBF's
    tensile correction off (``tensile_k=0``, an attraction of its own), the others' defaults."""
    T0 = lamb_period(sigma, R, dim)
    if solver_options is None and solver == "pbf":
        solver_options = dict(tensile_k=0.0)
    sim = Simulation(dim=dim, domain=(1.0,) * dim, spacing=spacing, solver=solver,
                     gravity=(0.0,) * dim, viscosity=False, solver_options=solver_options)
    sim.add_particles(lattice_ball(R, spacing, dim, 0.5))
    sim.add_effect("surface_tension", sigma=sigma)
    while sim.time < T0:
        sim.step(1 / 60)
        sim.component(Velocity).data[:sim.count] *= 0.85
    q = sim.positions - sim.positions.mean(0)
    mode = np.zeros_like(q)
    mode[:, 0], mode[:, 1] = q[:, 0], -q[:, 1]
    sim.component(Velocity).data[:sim.count] = (0.05 * 2 * math.pi / T0) * mode
    start, times, signal = sim.time, [], []
    while sim.time < start + periods * T0:
        sim.step(1 / 60)
        q = sim.positions - sim.positions.mean(0)
        times.append(sim.time - start)
        signal.append(np.mean(q[:, 0] ** 2 - q[:, 1] ** 2))
    return np.array(times), np.array(signal), T0, sim


def measured_period(times, signal):
    """Twice the mean interval between the zero crossings (linearly interpolated) of the
    signal less its mean (s); ValueError with fewer than three crossings."""
    m = signal - signal.mean()
    crossings = [times[i] - m[i] * (times[i + 1] - times[i]) / (m[i + 1] - m[i])
                 for i in range(len(m) - 1) if m[i] * m[i + 1] < 0]
    if len(crossings) < 3:
        raise ValueError(f"the drop crossed its mean {len(crossings)} times (need 3 or more): "
                         "no period to measure")
    return 2.0 * float(np.mean(np.diff(crossings)))


def _row(dim, R, spacing, sigma, solver, note=""):
    return dict(dim=dim, R=R, spacing=spacing, sigma=sigma, solver=solver, note=note)


ROWS = [
    _row(2, 0.10, 0.01, 10.0, "dfsph"),
    _row(2, 0.10, 0.005, 10.0, "dfsph"),
    _row(2, 0.10, 0.1 / 15, 10.0, "dfsph"),
    _row(2, 0.10, 0.01, 10.0, "wcsph"),
    _row(2, 0.10, 0.01, 10.0, "pbf", "tensile_k=0"),
    _row(2, 0.10, 0.01, 2.5, "dfsph"),
    _row(2, 0.10, 0.01, 40.0, "dfsph"),
    _row(2, 0.05, 0.005, 10.0, "dfsph"),
    _row(2, 0.15, 0.01, 10.0, "dfsph"),
    _row(2, 0.20, 0.01, 10.0, "dfsph"),
    _row(3, 0.10, 0.1 / 8, 10.0, "dfsph", "R = 8 spacings"),
    _row(3, 0.10, 0.1 / 10, 10.0, "dfsph", "R = 10 spacings"),
    _row(3, 0.10, 0.1 / 12, 10.0, "dfsph", "R = 12 spacings"),
]


def parse_rows(text):
    """Row numbers (1-based, as printed) from "1,4,11" or "1-3,12"; None or '' is every row."""
    if not text:
        return list(range(1, len(ROWS) + 1))
    chosen = []
    for part in str(text).split(","):
        lo, _, hi = part.strip().partition("-")
        for k in range(int(lo), int(hi or lo) + 1):
            if not 1 <= k <= len(ROWS):
                raise ValueError(f"--rows: row {k} is not in 1..{len(ROWS)}")
            chosen.append(k)
    return chosen


def _warm_up(dim, solver):
    """Compile (or load from cache) the kernels of a drop of this solver and dimension: a small
    drop, a few frames; returns seconds."""
    t0 = time.perf_counter()
    s = 0.05 if dim == 2 else 0.1
    options = dict(tensile_k=0.0) if solver == "pbf" else None
    sim = Simulation(dim=dim, domain=(1.0,) * dim, spacing=s, solver=solver,
                     gravity=(0.0,) * dim, viscosity=False, solver_options=options)
    sim.add_particles(lattice_ball(4 * s, s, dim, 0.5))
    sim.add_effect("surface_tension", sigma=10.0)
    for _ in range(3):
        sim.step(1 / 60)
    return time.perf_counter() - t0


def run_row(row, periods=2.5):
    """One row measured: the row with particles, substeps per frame, the measured and Lamb's
    periods (s), their ratio, the wall seconds it took."""
    t0 = time.perf_counter()
    times, signal, T0, sim = oscillating_drop(row["R"], row["spacing"], row["sigma"],
                                              row["solver"], periods, row["dim"])
    wall = time.perf_counter() - t0
    try:
        period = measured_period(times, signal)
    except ValueError:
        period = None
    q = sim.positions - sim.positions.mean(0)
    return dict(row, particles=sim.count, lamb_s=T0, period_s=period,
                ratio=period / T0 if period else None, wall_s=wall,
                max_radius_over_R=float(np.linalg.norm(q, axis=1).max() / row["R"]),
                mean_density_over_rest=float(np.mean(sim.densities) / RHO))


HEADER = ("  #  dim  R (m)  spacing (m)  R/spacing  σ (N/m)  solver            particles"
          "  period (s)  Lamb (s)  period/Lamb  wall (s)")


def format_row(k, r):
    solver = r["solver"] + (f" {r['note']}" if r["note"] and r["solver"] == "pbf" else "")
    ratio = f"{r['ratio']:.3f}" if r["ratio"] else "-"
    period = f"{r['period_s']:.4f}" if r["period_s"] else "-"
    return (f"{k:3d}  {r['dim']}D  {r['R']:5.2f}  {r['spacing']:11.5f}  {r['R'] / r['spacing']:9.1f}"
            f"  {r['sigma']:7.1f}  {solver:17s} {r['particles']:9d}  {period:>10s}"
            f"  {r['lamb_s']:8.4f}  {ratio:>11s}  {r['wall_s']:8.1f}")


def _print(line):
    print(line, flush=True)


def drops_table(numbers=None, out=_print):
    """Run the rows numbered ``numbers`` (1-based; None: all), passing each printed line to
    ``out`` as it comes (None: silent); returns (rows, compile seconds, total wall seconds)."""
    numbers = parse_rows(None) if numbers is None else numbers
    say = out or (lambda line: None)
    t_start = time.perf_counter()
    compiled, compile_s = set(), 0.0
    for k in numbers:
        key = ROWS[k - 1]["dim"], ROWS[k - 1]["solver"]
        if key not in compiled:
            compiled.add(key)
            compile_s += _warm_up(*key)
    say("Drop periods (python -m demo.bench --drops): mode 2, weightless, no viscosity, "
        "ρ = 1000 kg/m³;")
    say("Lamb's period 2π√(ρR³/(6σ)) in 2D, 2π√(ρR³/(8σ)) in 3D; period = 2 × mean interval "
        "between zero crossings over 2.5 periods")
    say(f"(kernel compilation / cache load {compile_s:.1f} s, not in the rows' wall time)")
    say(HEADER)
    rows = []
    for k in numbers:
        r = run_row(ROWS[k - 1])
        rows.append(dict(r, row=k))
        say(format_row(k, r))
    total = time.perf_counter() - t_start
    for dim in (2, 3):
        ratios = [r["ratio"] for r in rows if r["ratio"] and r["dim"] == dim]
        if ratios:
            say(f"{dim}D period/Lamb: {min(ratios):.3f} to {max(ratios):.3f} "
                f"(median {statistics.median(ratios):.3f}) over {len(ratios)} rows")
    say(f"total wall time {total:.1f} s (rows {sum(r['wall_s'] for r in rows):.1f} s, "
        f"compile {compile_s:.1f} s)")
    return rows, compile_s, total
