"""PBF: Position Based Fluids (Macklin & Müller 2013, ACM TOG 32(4)) — the ``pbf`` solver.

Per substep, on the positions Integrate is about to produce, x*ᵢ = xᵢ + dt (vᵢ + dt (aᵢ + g)):
iterate (Jacobi, ``iterations`` times) the density constraints Cᵢ = max(ρᵢ/ρ0 − 1, 0):

    λᵢ  = −Cᵢ / (Σₖ |∇ₖCᵢ|² + ε)                                  (eq. 11, ε the relaxation)
    Δxᵢ = (1/ρ0) [Σⱼ mⱼ (λᵢ + λⱼ + s_corr) ∇Wᵢⱼ + Σ_b ρ0 V_b λᵢ ∇Wᵢ_b]  (eq. 12, walls with λᵢ)
    s_corr = −k (W(r)/W(Δq))ⁿ / D0, k = 0.1, n = 4, Δq = 0.2 h      (tensile instability, eq. 13)

Macklin & Müller work in units where the constraint gradients are O(1); here ε and s_corr are
scaled by D0 = Σₖ |∇ₖC|² of a particle on the rest lattice (systems.core.lattice), so the settings
mean the same at any resolution: ε = relaxation·D0 (1 halves each Jacobi step, which the
symmetric λᵢ + λⱼ otherwise applies twice) and s_corr acts like a constraint error of
k (W/W(Δq))ⁿ.

(each Δx capped at h/10 per iteration, so a squeezed corner cannot fire a particle off),
then hand Integrate the acceleration that lands it on the corrected x* (so v = Δx/dt, as PBF
sets it). PBF's XSPH viscosity (eq. 17) is the xsph system, which PBF bodies get by default.
As in the paper, the neighbours are searched again on x* (the grid's counting sort and list
builder, on a sorted copy, into the body's own list arrays, which nothing later in the substep
reads): at game time steps a particle moves a good part of h per substep, and lists from xᵢ
then miss pairs — measured here, that let a dam break explode. The Jacobi iterations move the
positions between two buffers, so a substep allocates nothing.

With ``one_search`` (the ``fast`` preset) that search is the substep's only one, as in the
paper's algorithm: the rows take the order of the sort on x*, and the next substep's density
and XSPH (and any force before the solve) read these lists, with the last iteration's
densities ρ*, instead of a sort, a list build and a density pass of their own
(``CellGrid.solver_sorted``). What the corrections moved within h since the search is missed
there, as in the paper; the solve itself always searches afresh. Rows added or removed, and a
boundary that moves (obstacles, floating bodies), bring the grid's own sort back for that
substep; with a ``ListSkin`` it is off. On the stirred 20k pool that is 0.83 of the frame at
the same compression (docs/performance.md).
``sim.pressures`` holds the pressure the corrections imply: with Δxᵢ ≈ −dt² Σⱼ mⱼ (pᵢ/ρᵢ² +
pⱼ/ρⱼ²) ∇Wᵢⱼ for the λ part, pᵢ = −λᵢ ρᵢ² / (ρ0 dt²) (λ summed over the iterations).

A body of several materials (it has a ``Phase``) keeps Cᵢ = ρᵢ/ρ0ᵢ − 1 with each particle's
own ρ0ᵢ and the number density ρᵢ = mᵢ Σⱼ W + ρ0ᵢ Σ_b V_b W (systems/density.py), whose
gradients ∇ₖCᵢ = Vᵢ ∇W (Vᵢ = mᵢ/ρ0ᵢ, the rest-lattice volume of every material) are the same
for both fluids; and it weighs each particle's share of a correction by its inverse mass, as
position-based dynamics does for unequal masses (Müller et al. 2007, "Position based
dynamics", eq. 6–9), so the corrections conserve momentum — with equal weights a honey
particle and a water particle would be moved alike, and a resting interface would drift:

    wᵢ  = ρ0/ρ0ᵢ  (inverse mass relative to the body's own material's, 1 for it)
    λᵢ  = −Cᵢ / (wᵢ |∇ᵢCᵢ|² + Σⱼ wⱼ Vᵢ² |∇Wᵢⱼ|² + ε)
    Δxᵢ = wᵢ [Σⱼ (λᵢ Vᵢ + λⱼ Vⱼ + s_corr Vᵢⱼ) ∇Wᵢⱼ + λᵢ Σ_b V_b ∇Wᵢ_b],  Vᵢⱼ = (Vᵢ + Vⱼ)/2

(mᵢ wᵢ is the same for every particle, so Σ mᵢ Δxᵢ = 0), and reports pᵢ = −λᵢ ρᵢ² ρ0/(ρ0ᵢ² dt²).
All of it is the single-material form when there is one material.
"""
import math
import time
from dataclasses import dataclass, field

import esper
import numba
import numpy as np

from systems.core import checks
from systems.core.components import (Acceleration, BoundaryNeighbours, BoundaryParticles, CellGrid,
                               Density, Domain, Fluid, FluidNeighbours, Gravity, Kernel, ListSkin, Mass,
                               Material, ParticleArray, Phase, Position, Pressure, StepControl,
                               Velocity)
from systems.core.grid import gather_rows, scatter_rows, sort_awake_by_cell, sort_by_cell
from systems.neighbour_grid import fill_lists, filter_lists, largest_move2, reorder
from systems.core.kernels import FASTMATH, density_w, fixed_order_mean
from systems.core.lattice import rest_constraint_scale
from systems.core.pairs import PairData
from systems.core.runtime import record_pass
from systems.core.parallel import parallel_kernel
from systems.pbf_kernels import PAIR_PASSES, hold_sleeping


CORRECTION_CAP = 0.1     # largest Δx per iteration, in kernel radii


@dataclass(eq=False)
class PBF:
    """Settings and scratch of the PBF solver."""
    iterations: int = 4
    relaxation: float = 1.0         # ε of eq. 11 in units of the rest lattice's D0
    tensile_k: float = 0.1
    # stiffness ∝ 1/dt²: as the substep shrinks, water left compressed gains energy (a heavy box
    # sinking onto the floor went back up at 6 m/s). ε × (dt_ref/dt)², dt_ref the longest substep
    # of about the last stiffness_memory s, keeps it from jumping (XPBD's α/dt², Macklin 2016)
    stiffness_memory: float = 0.2      # s; 0 turns it off
    # the substep (s) at which ε is relaxation·D0: a shorter one softens the whole λ, so water
    # at rest stays as compressed at any substep (``epsilon``); 0: the memory acts instead
    stiffness_dt: float = 0.0
    # the λ pass keeps each pair's ∇W and s_corr for the correction pass (systems/pbf_kernels.py):
    # time for memory, (dim + 1) values a fluid pair and dim a wall pair in the body's float type
    pair_data: bool = True
    # Chebyshev semi-iteration (Wang 2015): the Jacobi error's spectral radius ρ it assumes;
    # 0 is plain Jacobi. The fast preset's 3 iterations at ρ = 0.8 beat 4 plain ones (presets)
    chebyshev: float = 0.0
    omega: float = 1.0              # the last iteration's ω
    # one neighbour search a substep (Macklin & Müller's algorithm): the rows take the order of
    # the sort on x*, and the next substep reads these lists and the last iteration's densities
    # instead of sorting and summing again (a fifth of the fast substep); see the docstring
    one_search: bool = False
    # "fluid" and "walls" → PairData: scratch a snapshot leaves out (refilled every iteration)
    pair_data_scratch: dict = field(default_factory=dict)
    reference_dt: float = 0.0
    lam: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lam_sum: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rho_star: np.ndarray = field(default_factory=lambda: np.zeros(0))
    density_error_pct: float = 0.0
    stiffness_scale: float = 0.0    # D0, set on first use
    # x* sorted by cell and the Jacobi iteration's other buffer; before the sort and after the
    # solve the free one holds x* in particle order (no third position array: memory)
    sorted_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    moved_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    # the masses in the order of the last solve's lists and λ (read by the body reaction)
    sorted_mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sorted_phase: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    identity: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    # wall seconds and particle-passes of each kind of pass since the last read (benchmarks)
    pass_seconds: dict = field(default_factory=dict)

    OPTIONS = ("iterations", "relaxation", "tensile_k", "stiffness_memory", "pair_data",
               "chebyshev", "one_search", "stiffness_dt")

    @classmethod
    def from_options(cls, **options):
        checks.known_options("pbf", options, cls.OPTIONS)
        s = cls()
        if "iterations" in options:
            s.iterations = checks.integer("iterations", options["iterations"], minimum=1)
        for key in ("relaxation", "tensile_k", "stiffness_memory", "stiffness_dt"):
            if key in options:
                setattr(s, key, checks.number(key, options[key], non_negative=True))
        if "chebyshev" in options:   # ρ < 1, or ω grows past 2 and the iteration diverges
            s.chebyshev = checks.number("chebyshev", options["chebyshev"], non_negative=True,
                                        maximum=0.99)
        for key in ("pair_data", "one_search"):
            if key in options:
                setattr(s, key, checks.boolean(key, options[key]))
        return s

    def fit(self, capacity, dim, dtype, phases):
        """Scratch for ``capacity`` rows in the body's float type (no per-substep allocation); the
        counting sort's is the CellGrid's (rebuilt next substep, read by nothing after this)."""
        if (self.lam.shape[0] < capacity or self.sorted_x.shape[1] != dim
                or self.sorted_x.dtype != dtype):
            self.sorted_x = np.zeros((capacity, dim), dtype)
            self.moved_x = np.zeros((capacity, dim), dtype)
            self.lam = np.zeros(capacity, dtype)
            self.lam_sum = np.zeros(capacity, dtype)
            self.rho_star = np.zeros(capacity, dtype)
            self.sorted_mass = np.zeros(capacity, dtype)
            self.error = np.zeros(capacity, dtype)
            self.identity = np.arange(capacity, dtype=np.int32)
        if phases and self.sorted_phase.shape[0] < capacity:
            self.sorted_phase = np.zeros(capacity, np.int32)

    def record(self, name, kind, seconds, particle_passes):
        record_pass(self.pass_seconds, name, kind, seconds, particle_passes)

    def quality_ladder(self):
        """The frame budget's levels (engine/frame_budget.py), each with its cost per substep
        relative to level 0 (a substep costs about one iteration besides its iterations): one
        Jacobi iteration fewer a level, down to two, plain Jacobi. Measured on the stirred 8k
        pool (fast preset, 300 frames): 3 iterations with Chebyshev 10.7 ms a frame at 2.5 %
        compression; 2 plain 9.3 ms at 5.8 %; 2 with Chebyshev ρ 0.8 (its last ω 1.47
        overshoots) and 1 plain both stirred the water up until it needed 3.5 substeps a frame,
        15.9 and 13.2 ms."""
        k = self.iterations
        levels = [({"iterations": k, "chebyshev": self.chebyshev}, 1.0)]
        levels += [({"iterations": i, "chebyshev": 0.0}, (1 + i) / (1 + k)) for i in range(k - 1, 1, -1)]
        return levels

    def epsilon(self, dt):
        """ε of eq. 11 for a substep of dt. Jacobi leaves water at rest compressed by about
        g dt² (D0 + ε) / (iterations × the D of its slowest mode), so with ``stiffness_dt`` the
        whole denominator grows by r = (stiffness_dt / dt)² (never below 1), as XPBD's
        compliance α/dt² does: a frame rate that changes, or a splash that shortens every
        substep, leaves still water where it was, and water kept at short substeps by the CFL
        limit is softer (docs/physics.md). Otherwise ε alone grows by the memory's ratio."""
        d0 = self.stiffness_scale
        if self.stiffness_dt > 0.0:
            r = max(1.0, (self.stiffness_dt / dt) ** 2)
            return d0 * ((1.0 + self.relaxation) * r - 1.0)
        return self.relaxation * d0 * self.stiffness_ratio(dt)

    def chebyshev_omega(self, k):
        """Wang 2015's ω for iteration k (eq. 12, delay S = 1: a delay of 2 measured worse):
        1, then 2/(2 − ρ²), then 4/(4 − ρ² ω) each iteration. Iteration k moves each particle
        to x⁽ᵏ⁻¹⁾ + ω (x̂⁽ᵏ⁺¹⁾ − x⁽ᵏ⁻¹⁾), x̂ the Jacobi step's result."""
        rho = self.chebyshev
        if rho <= 0.0 or k < 1:
            self.omega = 1.0
        elif k == 1:
            self.omega = 2.0 / (2.0 - rho * rho)
        else:
            self.omega = 4.0 / (4.0 - rho * rho * self.omega)
        return self.omega

    def stiffness_ratio(self, dt):
        """(dt_ref/dt)², dt_ref decaying as exp(−dt/memory), never below dt (exactly 1 while the
        substep holds or grows)."""
        m = self.stiffness_memory
        self.reference_dt = max(dt, self.reference_dt * math.exp(-dt / m)) if m > 0 else dt
        return (self.reference_dt / dt) ** 2


class PBFConstraints(esper.Processor):
    name = "pbf_constraints"
    sleeping_rows = True     # computes the awake rows only (systems/sleep.py)
    settings = PBF
    requires = (Fluid, PBF, Position, Velocity, Mass, Density, Pressure, Acceleration, Gravity,
                Kernel, Material, Domain, CellGrid, FluidNeighbours, BoundaryParticles, StepControl)
    compile_backwards = False    # engine/warm_up.py's child: compile what a game compiles last first

    def process(self, dt):
        for ent, (fluid, s, pos, vel, mass, rho, p, acc, gravity, kernel, material, domain, grid,
                  nbrs, boundary, control) in esper.get_components(*self.requires):
            if dt <= 0.0:
                continue
            t0 = time.perf_counter()
            phase = esper.try_component(ent, Phase)
            s.fit(fluid.capacity, pos.data.shape[1], pos.data.dtype, phase is not None)
            n = fluid.count
            awake = fluid.awake                # the rows solved; sleeping ones stand still
            f = pos.data.dtype.type            # scalars in the body's float type
            x_star = s.moved_x                 # x* in particle order, until the sort below
            predict_positions(pos.data, vel.data, acc.data, gravity.vector, awake, f(dt),
                              domain.lo, domain.hi, x_star)
            x_star[awake:n] = pos.data[awake:n]
            # neighbours of x*, on a copy sorted by cell, into the body's own lists (nothing after
            # this solver reads those; one set of lists: they are most of the memory)
            h2 = kernel.h * kernel.h
            bnbrs = esper.component_for_entity(ent, BoundaryNeighbours)
            skin = esper.try_component(ent, ListSkin)
            x, moved = s.sorted_x, s.moved_x
            masses = s.sorted_mass
            phases = s.sorted_phase
            if (skin is not None and skin.built_rows == n
                    and largest_move2(x_star, skin.reference, n) <= 0.25 * skin.skin ** 2):
                # the lasting lists hold every pair of x*: filter them, in particle order
                order = s.identity
                filter_lists(x_star, awake, x_star, h2, skin.fluid, nbrs)
                filter_lists(x_star, awake, boundary.position, h2, skin.walls, bnbrs)
                x, moved = s.moved_x, s.sorted_x
                # the masses in the lists' order, which the body reaction reads after the solve
                s.sorted_mass[:n] = mass.data[:n]
                masses = s.sorted_mass
                if phase is not None:
                    phases = phase.data
            else:
                if skin is not None:     # the sort below re-sorts the grid: build anew next
                    skin.built_rows = -1
                order = grid.order
                if fluid.asleep:        # sleeping rows keep their places: x* is x there
                    sort_awake_by_cell(x_star, awake, n, grid.origin, grid.inv_cell, grid.dims,
                                       grid.start, grid.fill, grid.scratch_cell, order)
                else:
                    sort_by_cell(x_star, n, grid.origin, grid.inv_cell, grid.dims, grid.start,
                                 grid.fill, grid.scratch_cell, order)
                grid.indirect = True
                grid.solver_sorted = False
                gather_rows(x_star, order, n, s.sorted_x)
                gather_rows(mass.data, order, n, s.sorted_mass)
                if phase is not None:
                    gather_rows(phase.data, order, n, s.sorted_phase)
                fill_lists(s.sorted_x, awake, s.sorted_x, grid.start, grid, h2, nbrs)
                fill_lists(s.sorted_x, awake, boundary.position, boundary.start, grid, h2, bnbrs)
            h = kernel.h
            if s.stiffness_scale <= 0.0:
                s.stiffness_scale = rest_constraint_scale(kernel)
            eps = s.epsilon(dt)
            # no correction moves a particle too far at once: a tenth of h per iteration, and
            # in all no faster than StepControl.correction_speed
            cap = min(CORRECTION_CAP * h, control.correction_speed * dt / s.iterations)
            w_dq = density_w(kernel.density_code, (0.2 * h) ** 2, h, h * h)
            stored = s.pair_data
            pairs = s.pair_data_scratch.setdefault("fluid", PairData())
            wall_pairs = s.pair_data_scratch.setdefault("walls", PairData())
            if stored:
                dim = pos.data.shape[1]
                pairs.fit(nbrs.count, awake, dim + 1, pos.data.dtype)
                wall_pairs.fit(bnbrs.count, awake, dim, pos.data.dtype)
            walls = (boundary.position, boundary.volume, bnbrs.index, bnbrs.count)
            # every scalar in the body's float type, so that a float32 body's passes compute
            # in float32 (float64's are the values they were)
            args = (masses, awake, nbrs.index, nbrs.count, walls, f(h), kernel.density_code,
                    f(kernel.density_constant), f(kernel.spiky_grad), f(material.rest_density))
            tables = None
            passes = PAIR_PASSES[pos.data.shape[1], stored]
            lambdas, corrections = passes.lambdas, passes.corrections
            if phase is not None:
                args = args + (phases, phase.rest_density)
                tables = (phases, phase.rest_density)
                lambdas, corrections = passes.lambdas_phases, passes.corrections_phases
            args = args + (f(w_dq), f(s.tensile_k / s.stiffness_scale),
                           (pairs.start, pairs.values), (wall_pairs.start, wall_pairs.values))
            t1 = time.perf_counter()
            s.record("pbf: predict + grid on x*", "grid", t1 - t0, awake)
            if awake < n:
                hold_sleeping(s, x, moved, p.data, rho.data, awake, n,
                              f(material.rest_density * dt * dt / s.iterations))
            if self.compile_backwards:      # a warm-up, whose state is thrown away
                corrections(x, *args, s.lam, domain.lo, domain.hi, f(cap), f(1.0), moved)
                finish(x_star, (pos.data, vel.data, gravity.vector, f(dt), domain.lo, domain.hi),
                       s.lam_sum, s.rho_star, order, acc.data, material.rest_density, n, dt,
                       p.data, s.error, tables)
            for k in range(s.iterations):
                t1 = time.perf_counter()
                lambdas(x, *args, f(eps), s.lam, s.lam_sum, s.rho_star, k == 0)
                t2 = time.perf_counter()
                # Jacobi: every Δx from the same x, the moved positions into the other buffer
                omega = s.chebyshev_omega(k)
                corrections(x, *args, s.lam, domain.lo, domain.hi, f(cap), f(omega), moved)
                x, moved = moved, x
                t3 = time.perf_counter()
                s.record("pbf: density + constraint gradients", "force", t2 - t1, awake)
                # a pass over pair data: its ceiling is the cached-pass probe's
                s.record("pbf: position corrections", "cached" if stored else "force", t3 - t2,
                         awake)
            # not with lasting lists: their filter path keeps the rows' order (ListSkin)
            hand_over = s.one_search and skin is None and order is grid.order
            if hand_over:                      # the rows take x*'s order: x is theirs now
                take_sorted_order(ent, grid, n, awake)
                order, x_star = s.identity, x
            else:
                x_star = moved                 # the free buffer: corrected x* in particle order
                scatter_rows(x, order, n, x_star)
            prediction = (pos.data, vel.data, gravity.vector, f(dt), domain.lo, domain.hi)
            s.density_error_pct = finish(x_star, prediction, s.lam_sum, s.rho_star, order,
                                         acc.data, material.rest_density, awake, dt, p.data,
                                         s.error, tables)
            if hand_over:
                rho.data[:awake] = s.rho_star[:awake]
                grid.sorted_rows, grid.indirect, grid.solver_sorted = n, False, True
                grid.solver_drift = s.iterations * CORRECTION_CAP * h


def take_sorted_order(ent, grid, n, awake):
    """Reorder every per-particle array of the body by the sort on x* (``grid.order``), as the
    grid does by its own sort, but for the density and the pressure, which the solve writes;
    sleeping rows (``awake``..n−1) stay where they are."""
    for comp in esper.components_for_entity(ent):
        if isinstance(comp, ParticleArray) and not isinstance(comp, (Density, Pressure)):
            reorder(comp, grid, n, awake)


@parallel_kernel(fastmath=FASTMATH)
def predict_positions(pos, vel, acc, gravity, n, dt, lo, hi, x_star):
    dim = pos.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            x_star[i, d] = predicted(pos, vel, acc[i, d], gravity, i, d, dt, lo, hi)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def predicted(pos, vel, a, gravity, i, d, dt, lo, hi):
    """xᵢ + dt (vᵢ + dt (aᵢ + g)) along axis d, kept in the box: the x* a substep starts
    from. Computed again when landing (not stored: memory), the same operations, so the
    same bits."""
    x = pos[i, d] + dt * (vel[i, d] + dt * (a + gravity[d]))
    return min(max(x, lo[d]), hi[d])


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def land_on(x_star, prediction, acc, n, dt):
    """aᵢ += (x*ᵢ − x_startᵢ)/dt²: Integrate then lands on the corrected x*. x_start, the
    prediction the solve started from, is recomputed from (pos, vel, g, dt, lo, hi)."""
    pos, vel, gravity, dt_predict, lo, hi = prediction
    dim = x_star.shape[1]
    for i in numba.prange(n):
        for d in range(dim):
            a = acc[i, d]
            # rounded to the body's float type, as predict_positions stored it
            x_start = x_star.dtype.type(predicted(pos, vel, a, gravity, i, d, dt_predict, lo, hi))
            acc[i, d] = a + (x_star[i, d] - x_start) / (dt * dt)


@parallel_kernel(fastmath=FASTMATH)
def _finish(x_star, prediction, lam_sum, rho_star, order, acc, rest_density, n, dt, pressure,
            error):
    """λ and ρ* are in sorted order (row k belongs to particle order[k]): gathered back by
    scatter so every row is written once."""
    land_on(x_star, prediction, acc, n, dt)
    for k in numba.prange(n):
        i = numba.uint32(order[k])
        r = rho_star[k]
        pressure[i] = -lam_sum[k] * r * r / (rest_density * dt * dt)
        error[k] = max(r / rest_density - 1.0, 0.0)


def finish(x_star, prediction, lam_sum, rho_star, order, acc, rest_density, n, dt, pressure, error,
           tables=None):
    """Acceleration that lands Integrate on the corrected x*; returns the mean density error
    (%) of the last iteration's densities. ``tables``: (phase of each sorted row, rest
    density per material) of a body of several materials; ``error`` is scratch."""
    if tables is None:
        _finish(x_star, prediction, lam_sum, rho_star, order, acc, rest_density, n, dt, pressure,
                error)
    else:
        _finish_phases(x_star, prediction, lam_sum, rho_star, order, acc, rest_density, *tables, n,
                       dt, pressure, error)
    return 100.0 * fixed_order_mean(error, n)


@parallel_kernel(fastmath=FASTMATH)
def _finish_phases(x_star, prediction, lam_sum, rho_star, order, acc, rest_body, phase,
                   rest_density, n, dt, pressure, error):
    """``_finish`` with each particle's own ρ0ᵢ (``phase`` in sorted order, like λ and ρ*)."""
    land_on(x_star, prediction, acc, n, dt)
    for k in numba.prange(n):
        i = numba.uint32(order[k])
        r = rho_star[k]
        r0 = rest_density[phase[k]]
        pressure[i] = -lam_sum[k] * r * r * rest_body / (r0 * r0 * dt * dt)
        error[k] = max(r / r0 - 1.0, 0.0)
