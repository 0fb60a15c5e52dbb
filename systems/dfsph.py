"""DFSPH: Divergence-Free SPH (Bender & Koschier 2015, "Divergence-free smoothed particle
hydrodynamics", SCA; 2017, IEEE TVCG 23(3)) — the ``dfsph`` solver.

Two Jacobi-style solves per substep, each iterated until its mean error is under tolerance:

* ``dfsph_divergence`` (after Density): makes the velocity field divergence-free,
  Dρᵢ/Dt = Σⱼ mⱼ (vᵢ − vⱼ)·∇Wᵢⱼ (+ walls) → 0, by velocity changes
  Δvᵢ = −dt Σⱼ mⱼ (κᵢ/ρᵢ + κⱼ/ρⱼ) ∇Wᵢⱼ with κᵢ = (Dρᵢ/Dt / dt) αᵢ;
* ``dfsph_pressure`` (after the non-pressure forces): makes the density predicted for the end
  of the step, ρ*ᵢ = ρᵢ + dt Σⱼ mⱼ (v*ᵢ − v*ⱼ)·∇Wᵢⱼ, equal to ρ0, with κᵢ = (ρ*ᵢ − ρ0)/dt² αᵢ,
  and hands Integrate the pressure acceleration it found.

αᵢ = ρᵢ / (|Σⱼ mⱼ∇Wᵢⱼ + Σ_b ρ0 V_b ∇Wᵢ_b|² + Σⱼ |mⱼ∇Wᵢⱼ|²) (B&K 2017, eq. 8). Walls act with
the particle's own κ (Akinci et al. 2012, as in WCSPH). Only compression is corrected
(ρ* ≥ ρ0, Dρ/Dt ≥ 0): a free surface is not pulled together. The errors that end the
iterations are summed in a fixed order, so the result does not depend on the thread count.
``sim.pressures`` holds pᵢ = κᵢ ρᵢ summed over the iterations: the pressure whose symmetric
SPH force is the correction applied. Time step: CFL on velocity alone (no sound speed).

A body of several materials (it has a ``Phase``; systems/density.py) solves the same
constraints with each particle's own ρ0ᵢ, ρᵢ = mᵢ δᵢ + walls and Solenthaler & Pajarola's
(2008) pressure force (systems/pressure_force.py), so pᵢ/δᵢ² = κᵢ mᵢ²/ρᵢ =: tᵢ:

    Dρᵢ/Dt = mᵢ Σⱼ (vᵢ − vⱼ)·∇Wᵢⱼ + ρ0ᵢ Σ_b V_b vᵢ·∇Wᵢ_b,   error (ρ*ᵢ − ρ0ᵢ)/ρ0ᵢ
    Δvᵢ = −dt [(1/mᵢ) Σⱼ (tᵢ + tⱼ) ∇Wᵢⱼ + ρ0ᵢ κᵢ/ρᵢ Σ_b V_b ∇Wᵢ_b]
    αᵢ = ρᵢ / (|mᵢ Σⱼ ∇Wᵢⱼ + ρ0ᵢ Σ_b V_b ∇Wᵢ_b|² + Σⱼ (mᵢ³/mⱼ) |∇Wᵢⱼ|²)

— the factor follows from B&K's derivation with these forces (particle i's own κ moves i by
−dt κᵢ/ρᵢ ∇ᵢρᵢ and each neighbour j by dt κᵢ mᵢ²/(ρᵢ mⱼ) ∇Wᵢⱼ), and all three reduce to the
single-material ones above when the masses are equal. Pair corrections stay equal and
opposite (momentum is conserved); a uniform κ pushes nowhere at an interface.
"""
import time
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, Density,
                               Fluid, FluidNeighbours, Gravity, Kernel, Mass, Material,
                               ParticleArray, Phase, Position, Pressure, StepControl, Velocity)
from systems.core.kernels import FASTMATH, fixed_order_mean
from systems.core.pairs import PairData
from systems.core.runtime import record_pass
from systems.core.wall_pressure import push_from_walls, wall_pressures
from systems.core.parallel import parallel_kernel
from systems.dfsph_kernels import DENSITY, DENSITY_HOLDING_SURFACE, DIVERGENCE, PAIR_PASSES
from systems.integrate import predict_velocity


class DFSPHDensityKappa(ParticleArray):
    """(capacity,) κ of the last constant-density solve, for the next one's warm start."""


@dataclass(eq=False)
class DFSPH:
    """Settings and per-step results of the DFSPH solver. Tolerances are mean errors in
    percent: density (ρ*/ρ0 − 1) and divergence (dt·Dρ/Dt / ρ0)."""
    tolerance: float = 0.1
    max_iterations: int = 100
    divergence_tolerance: float = 0.1
    divergence_iterations: int = 50
    min_iterations: int = 2
    warm_start: float = 0.5     # the share of the last substep's κ the density solve starts from
    factor: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kappa: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kappa_sum: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coefficient: np.ndarray = field(default_factory=lambda: np.zeros(0))   # κ/ρ (or κm²/ρ)
    v_star: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iterations: int = 0                 # of the last pressure solve
    divergence_iterations_used: int = 0
    density_error_pct: float = 0.0      # mean predicted density error after the last solve
    # the factor pass keeps each pair's ∇W for every iteration of both solves
    # (systems/dfsph_kernels.py): time for memory, dim values a pair in the body's float type
    pair_data: bool = True
    # "fluid" and "walls" → PairData, and "rows": how many the factor pass filled; scratch a
    # snapshot leaves out
    pair_data_scratch: dict = field(default_factory=dict)
    # wall seconds and particle-passes of each kind of pass since the last read (benchmarks)
    pass_seconds: dict = field(default_factory=dict)
    # the walls push with a pressure extrapolated from the fluid (systems/core/wall_pressure.py)
    # instead of Akinci's (the particle's own): exact on the rest lattice, but a square lattice
    # is unstable to shear under it (docs/stability.md); meant for lattice="hex"
    wall_pressure: bool = False
    wall_scratch: dict = field(default_factory=dict)
    # the constant-density solve holds a free surface's top rows at their density instead of
    # letting them settle into the rows below (dfsph_kernels.store_source): a still pool then
    # keeps its rows, but water that is mostly surface stays as loose as it landed
    hold_surface: bool = False
    # with wall_pressure: a wall above the water (its pressure not positive) does not push with
    # the particle's own pressure either (systems/core/wall_pressure.py)
    dry_walls: bool = False

    def quality_ladder(self):
        """The frame budget's levels (engine/frame_budget.py): both tolerances doubled a level,
        three times, never above 3 % (unless configured so), and at most one iteration a solve
        at least (none made the pool boil). The relative costs are a guess, which the budget's
        measurements replace once it visits a level. Measured on the stirred 5k pool, 120
        frames: accurate (0.1 %) 22.2 ms a frame, at 0.2 % 18.0; balanced (1 %, at least 2
        iterations) 10.5 ms, at 2 % and at least 1 iteration 10.0."""
        levels = []
        for k, factor in enumerate((1.0, 2.0, 4.0, 8.0)):
            values = {"tolerance": max(self.tolerance, min(3.0, self.tolerance * factor)),
                      "divergence_tolerance": max(self.divergence_tolerance,
                                                  min(3.0, self.divergence_tolerance * factor)),
                      "min_iterations": self.min_iterations if k == 0 else min(self.min_iterations, 1)}
            if k and levels[-1][0] == values:
                break
            levels.append((values, 1.0 - 0.15 * k))
        return levels

    OPTIONS = ("tolerance", "max_iterations", "divergence_tolerance", "divergence_iterations",
               "pair_data", "warm_start", "min_iterations", "wall_pressure", "hold_surface",
               "dry_walls")
    # CFL on √(2 g H) + |v|max, not |v|max alone: measured here, a 1 m pool at 2 cm spacing
    # taking 1/120 s steps at rest went unstable within a second
    signal_speed_limited = True

    @staticmethod
    def particle_arrays(dim):
        """Per-particle components a DFSPH body carries (empty; the body sizes them)."""
        return [DFSPHDensityKappa(np.zeros(0))]

    @classmethod
    def from_options(cls, **options):
        checks.known_options("dfsph", options, cls.OPTIONS)
        s = cls()
        for key in ("tolerance", "divergence_tolerance"):
            if key in options:
                setattr(s, key, checks.number(key, options[key], positive=True))
        for key in ("max_iterations", "divergence_iterations"):
            if key in options:
                setattr(s, key, checks.integer(key, options[key], minimum=1))
        if "pair_data" in options:
            s.pair_data = checks.boolean("pair_data", options["pair_data"])
        for key in ("wall_pressure", "hold_surface", "dry_walls"):
            if key in options:
                setattr(s, key, checks.boolean(key, options[key]))
        if "warm_start" in options:
            s.warm_start = checks.number("warm_start", options["warm_start"], non_negative=True,
                                         maximum=1.0)
        if "min_iterations" in options:
            s.min_iterations = checks.integer("min_iterations", options["min_iterations"],
                                              minimum=0)
        return s

    def record(self, name, kind, seconds, particle_passes):
        record_pass(self.pass_seconds, name, kind, seconds, particle_passes)

    def recorder(self, solve, n):
        """``record`` for ``solve``: each pass under "dfsph: <solve> <pass>"."""
        kind = "cached" if self.pair_arrays(n=n)[0] else "force"     # over pair data, or not
        return lambda name, seconds: self.record(f"dfsph: {solve} {name}", kind, seconds, n)

    def pair_arrays(self, nbrs=None, bnbrs=None, n=0, dtype=None):
        """(stored, fluid pairs, wall pairs) as the kernels take them; with the lists, sized
        for them first (the factor pass fills them), else as last filled."""
        fluid = self.pair_data_scratch.setdefault("fluid", PairData())
        walls = self.pair_data_scratch.setdefault("walls", PairData())
        stored = self.pair_data
        if stored and nbrs is not None:
            dim = self.v_star.shape[1]
            fluid.fit(nbrs.count, n, dim, dtype)
            walls.fit(bnbrs.count, n, dim, dtype)
            self.pair_data_scratch["rows"] = n
        # pair data of other rows (none filled yet: a restored snapshot) is not read
        stored = stored and self.pair_data_scratch.get("rows") == n
        return stored, (fluid.start, fluid.values), (walls.start, walls.values)

    def walls(self, boundary, kernel, accel, n, phases):
        """What ``solve`` needs to give the walls their extrapolated pressure (None without
        ``wall_pressure``): scratch sized for ``boundary``, the fluid's n rows, ``accel`` and
        ``dry_walls``."""
        if not self.wall_pressure:
            return None
        if phases is not None:
            raise ValueError("DFSPH's wall_pressure takes a body of one material")
        m = len(boundary.position)
        scratch = self.wall_scratch
        if scratch.get("rows", (-1, -1)) != (m, n):
            scratch.update(rows=(m, n), applied=np.zeros(m), now=np.zeros(m), change=np.zeros(m),
                           weighted=np.zeros(m), weights=np.zeros(m), dry=np.zeros(m, np.bool_))
        if scratch.get("zeros") is None or len(scratch["zeros"]) < n or scratch["zeros"].dtype != self.kappa.dtype:
            scratch["zeros"] = np.zeros(max(n, 1), self.kappa.dtype)
        return (boundary.owner, np.asarray(accel, np.float64), kernel.density_code, scratch,
                self.dry_walls)

    def fit(self, capacity, dim, dtype):
        """Scratch arrays of at least ``capacity`` rows (grown, never shrunk) in the body's float
        type, which the passes compute in."""
        if (self.factor.shape[0] < capacity or self.v_star.shape[1] != dim
                or self.factor.dtype != dtype):
            self.factor = np.zeros(capacity, dtype)
            self.kappa = np.zeros(capacity, dtype)
            self.kappa_sum = np.zeros(capacity, dtype)
            self.coefficient = np.zeros(capacity, dtype)
            self.error = np.zeros(capacity, dtype)
            self.v_star = np.zeros((capacity, dim), dtype)


_SOLVER_COMPONENTS = (Fluid, DFSPH, Position, Velocity, Mass, Density, Pressure, Kernel, Material,
                      FluidNeighbours, BoundaryParticles, BoundaryNeighbours, StepControl)


class DFSPHDivergence(esper.Processor):
    """The divergence-free solve; also computes the factors αᵢ both solves use."""
    name = "dfsph_divergence"
    settings = DFSPH
    requires = _SOLVER_COMPONENTS

    def process(self, dt):
        for ent, (fluid, s, pos, vel, mass, rho, _p, kernel, material, nbrs, boundary, bnbrs,
                  control) in esper.get_components(*self.requires):
            s.fit(fluid.capacity, pos.data.shape[1], pos.data.dtype)
            f = pos.data.dtype.type     # scalars in the body's float type: its passes compute in it
            phases = _phases(ent)
            pairs = s.pair_arrays(nbrs, bnbrs, fluid.count, pos.data.dtype)
            args = (pos.data, mass.data, fluid.count, nbrs.index, nbrs.count, boundary.position,
                    boundary.volume, bnbrs.index, bnbrs.count, f(kernel.h), f(kernel.spiky_grad),
                    *pairs, f(material.rest_density))
            t0 = time.perf_counter()
            passes = PAIR_PASSES[pos.data.shape[1], pairs[0]]
            if phases is None:
                passes.factors(*args, rho.data, s.factor)
            else:
                passes.factors_phases(*args[:-1], *phases, rho.data, s.factor)
            s.record("dfsph: factors" + (" + pair data" if pairs[0] else ""), "force",
                     time.perf_counter() - t0, fluid.count)
            max_rate = (material.rest_density * control.correction_speed / kernel.h
                        / s.divergence_iterations)
            if dt <= 0.0:
                continue
            s.divergence_iterations_used = solve(
                *args, rho.data, s.factor, vel.data, f(dt), DIVERGENCE, s.divergence_tolerance, 1,
                s.divergence_iterations, s.kappa, s.kappa_sum, s.coefficient, s.error, None,
                f(max_rate), phases,
                boundary.velocity if boundary.moving else None,
                s.recorder("divergence", fluid.count),
                walls=s.walls(boundary, kernel, np.zeros(pos.data.shape[1]), fluid.count, phases))


class DFSPHPressure(esper.Processor):
    """The constant-density solve on v* = v + dt (a + g); adds its acceleration to a."""
    name = "dfsph_pressure"
    requires = _SOLVER_COMPONENTS + (Acceleration, Gravity, DFSPHDensityKappa)

    def process(self, dt):
        for ent, (fluid, s, pos, vel, mass, rho, p, kernel, material, nbrs, boundary, bnbrs,
                  control, acc, gravity, warm) in esper.get_components(*self.requires):
            s.fit(fluid.capacity, pos.data.shape[1], pos.data.dtype)
            f = pos.data.dtype.type
            n = fluid.count
            if dt <= 0.0:
                continue
            predict_velocity(vel.data, acc.data, gravity.vector, n, dt, s.v_star)
            # positions have not moved since the factor pass: its pair data holds
            s.iterations = solve(pos.data, mass.data, n, nbrs.index, nbrs.count, boundary.position,
                                 boundary.volume, bnbrs.index, bnbrs.count, f(kernel.h),
                                 f(kernel.spiky_grad), *s.pair_arrays(n=n),
                                 f(material.rest_density), rho.data, s.factor,
                                 s.v_star, f(dt),
                                 DENSITY_HOLDING_SURFACE if s.hold_surface else DENSITY,
                                 s.tolerance, s.min_iterations,
                                 s.max_iterations, s.kappa, s.kappa_sum, s.coefficient, s.error,
                                 warm.data,
                                 f(material.rest_density * control.correction_speed / kernel.h
                                   / s.max_iterations), _phases(ent),
                                 boundary.velocity if boundary.moving else None,
                                 s.recorder("density", n), s.warm_start,
                                 s.walls(boundary, kernel, gravity.vector, n, _phases(ent)))
            s.density_error_pct = finish(vel.data, acc.data, gravity.vector, rho.data,
                                         s.kappa_sum, s.error, n, dt, s.v_star, p.data)


def _phases(ent):
    """(phase index per particle, rest density per material) of a body of several
    materials, None for a body of one."""
    phase = esper.try_component(ent, Phase)
    return None if phase is None else (phase.data, phase.rest_density)


@parallel_kernel()
def _accumulate(kappa_sum, kappa, n):
    for i in numba.prange(n):
        kappa_sum[i] += kappa[i]


def solve(pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad, stored,
          pairs, b_pairs, rest_density, rho, factor, vel, dt, density_mode, tolerance_pct,
          min_iterations, max_iterations, kappa, kappa_sum, coef, error, warm, max_rate,
          phases=None, boundary_velocity=None, record=None, warm_share=0.5, walls=None):
    """Jacobi iterations on ``vel`` until the mean error ≤ tolerance (percent); returns the
    number of iterations. ``kappa_sum`` collects κ over the iterations.

    Warm start (B&K 2017, sec. 4.3), for the constant-density solve: first apply
    ``warm_share`` (half) of the κ of the previous step (``warm``, carried by each particle;
    None: cold start). Warm-starting
    the divergence solve too was measured to diverge here, so it passes None. Jacobi moves
    pressure information about one particle per
    iteration, so a pool tens of particles deep would otherwise rebuild its hydrostatic
    pressure from zero every step — measured here, that left a 1 m pool at 2 cm spacing
    sloshing at 2 m/s.

    ``phases`` (phase per particle, rest density per material) switches to the kernels of a
    body of several materials; ``max_rate`` is then read per unit of ``rest_density`` and
    applied to each particle's own ρ0. ``boundary_velocity`` (M, dim): the boundary particles'
    velocities where they move (None: at rest). ``record(name, seconds)`` is given each
    iteration pass's wall time (benchmarks). ``walls`` (DFSPH.walls): the walls take the
    pressure extrapolated from each iteration's total κ, with the hydrostatic term of
    ``accel`` (systems/core/wall_pressure.py), its change applied after each correction."""
    moving = boundary_velocity is not None
    b_vel = boundary_velocity if moving else b_pos[:0]
    passes = PAIR_PASSES[pos.shape[1], stored]
    source, correct = passes.source, passes.correct
    args = (pos, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, c_grad, stored,
            pairs, b_pairs, rest_density, rho)
    if phases is not None:
        source, correct = passes.source_phases, passes.correct_phases
        args = args[:-2] + tuple(phases) + (rho,)
        max_rate = max_rate / rest_density
    tolerance = 0.01 * tolerance_pct
    if walls is not None:
        walls[3]["applied"][:] = 0.0
    if warm is None:
        kappa_sum[:n] = 0.0
    else:
        _warm_start(kappa, kappa_sum, warm, n, warm_share, rho, mass, phases is not None, coef)
        correct(*args, kappa, coef, vel, dt)
    if walls is not None:          # the warm start's wall pressure, and the hydrostatic step
        _push_walls(walls, pos, vel, n, b_pos, b_volume, b_index, b_count, kappa_sum,
                    walls[3]["zeros"], rho, h, c_grad, rest_density, dt, stored, b_pairs, coef)
    iterations = 0
    while iterations < max_iterations:
        t0 = time.perf_counter()
        source(*args, factor, vel, dt, density_mode, max_rate, kappa, coef, error, b_vel, moving)
        t1 = time.perf_counter()
        if record is not None:
            record("error pass", t1 - t0)
        if iterations >= min_iterations and fixed_order_mean(error, n) <= tolerance:
            break
        correct(*args, kappa, coef, vel, dt)
        if walls is not None:
            _push_walls(walls, pos, vel, n, b_pos, b_volume, b_index, b_count, kappa_sum, kappa,
                        rho, h, c_grad, rest_density, dt, stored, b_pairs, coef)
        _accumulate(kappa_sum, kappa, n)
        iterations += 1
        if record is not None:
            record("correction pass", time.perf_counter() - t1)
    if warm is not None:
        warm[:n] = kappa_sum[:n]
    return iterations


def _push_walls(walls, pos, vel, n, b_pos, b_volume, b_index, b_count, kappa_sum, kappa, rho, h,
                c_grad, rest, dt, stored, b_pairs, coef):
    """The walls' pressure from the total κ (κ_sum + κ), and its change since the last applied;
    the dry walls' share of the correction just applied with ``coef`` taken back."""
    owner, accel, code, w, dry_walls = walls
    wall_pressures(pos, n, b_pos, owner, b_index, b_count, kappa_sum, kappa, rho, code, h, accel,
                   rest, w["weighted"], w["weights"], w["now"], dry_walls, w["dry"])
    np.subtract(w["now"], w["applied"], out=w["change"])
    w["applied"][:] = w["now"]
    push_from_walls(pos, vel, n, b_pos, b_volume, b_index, b_count, h, c_grad, rest, w["change"],
                    dt, stored, b_pairs, coef, w["dry"])


@parallel_kernel(fastmath=FASTMATH)
def _warm_start(kappa, kappa_sum, warm, n, share, rho, mass, phased, coef):
    """κ from the share of the last solve's, and coef as the source pass would work it out."""
    for i in numba.prange(n):
        kappa[i] = share * warm[i]
        coef[i] = kappa[i] * mass[i] * mass[i] / rho[i] if phased else kappa[i] / rho[i]
        kappa_sum[i] = kappa[i]


@parallel_kernel(fastmath=FASTMATH)
def _finish(vel, acc, gravity, rho, kappa_sum, n, dt, v_star, pressure):
    dim = vel.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            # Integrate will do v += dt (a + g): make that land on v*
            acc[i, d] = (v_star[i, d] - vel[i, d]) / dt - gravity[d]
        pressure[i] = kappa_sum[i] * rho[i]


def finish(vel, acc, gravity, rho, kappa_sum, error, n, dt, v_star, pressure):
    """Hand the solved velocity to Integrate as an acceleration; return the final mean
    density error in percent."""
    _finish(vel, acc, gravity, rho, kappa_sum, n, dt, v_star, pressure)
    return 100.0 * fixed_order_mean(error, n)
