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
                               Density, Domain, Fluid, FluidNeighbours, Gravity, Kernel, Mass,
                               Material, Phase, Position, Pressure, StepControl, Velocity)
from systems.core.grid import gather_rows, scatter_rows, sort_by_cell
from systems.neighbour_grid import fill_lists
from systems.core.kernels import (FASTMATH, add_weighted, density_w, density_w_between,
                            fixed_order_mean, spiky_gradient, squared_norm)
from systems.core.lattice import lattice_sites, lattice_kernel_sum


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
    sorted_mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sorted_phase: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # wall seconds and particle-passes of each kind of pass since the last read (benchmarks)
    pass_seconds: dict = field(default_factory=dict)

    OPTIONS = ("iterations", "relaxation", "tensile_k", "stiffness_memory")

    @classmethod
    def from_options(cls, **options):
        checks.known_options("pbf", options, cls.OPTIONS)
        s = cls()
        if "iterations" in options:
            s.iterations = checks.integer("iterations", options["iterations"], minimum=1)
        for key in ("relaxation", "tensile_k", "stiffness_memory"):
            if key in options:
                setattr(s, key, checks.number(key, options[key], non_negative=True))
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
        if phases and self.sorted_phase.shape[0] < capacity:
            self.sorted_phase = np.zeros(capacity, np.int32)

    def record(self, name, kind, seconds, particle_passes):
        total = self.pass_seconds.get(name, (kind, 0.0, 0))
        self.pass_seconds[name] = (kind, total[1] + seconds, total[2] + particle_passes)

    def stiffness_ratio(self, dt):
        """(dt_ref/dt)², dt_ref decaying as exp(−dt/memory), never below dt (exactly 1 while the
        substep holds or grows)."""
        m = self.stiffness_memory
        self.reference_dt = max(dt, self.reference_dt * math.exp(-dt / m)) if m > 0 else dt
        return (self.reference_dt / dt) ** 2


class PBFConstraints(esper.Processor):
    name = "pbf_constraints"
    settings = PBF
    requires = (Fluid, PBF, Position, Velocity, Mass, Density, Pressure, Acceleration, Gravity,
                Kernel, Material, Domain, CellGrid, FluidNeighbours, BoundaryParticles, StepControl)

    def process(self, dt):
        for ent, (fluid, s, pos, vel, mass, _rho, p, acc, gravity, kernel, material, domain, grid,
                  nbrs, boundary, control) in esper.get_components(*self.requires):
            if dt <= 0.0:
                continue
            t0 = time.perf_counter()
            phase = esper.try_component(ent, Phase)
            s.fit(fluid.capacity, pos.data.shape[1], pos.data.dtype, phase is not None)
            n = fluid.count
            f = pos.data.dtype.type            # scalars in the body's float type
            x_star = s.moved_x                 # x* in particle order, until the sort below
            predict_positions(pos.data, vel.data, acc.data, gravity.vector, n, f(dt), domain.lo,
                              domain.hi, x_star)
            # neighbours of the predicted positions, on a copy sorted by cell, written into the
            # body's own lists: nothing after this solver in the substep reads those, and the
            # next substep's grid rebuilds them (one set of lists: they are most of the memory)
            order = grid.order
            sort_by_cell(x_star, n, grid.origin, grid.inv_cell, grid.dims, grid.start,
                         grid.fill, grid.scratch_cell, order)
            gather_rows(x_star, order, n, s.sorted_x)
            gather_rows(mass.data, order, n, s.sorted_mass)
            if phase is not None:
                gather_rows(phase.data, order, n, s.sorted_phase)
            h2 = kernel.h * kernel.h
            bnbrs = esper.component_for_entity(ent, BoundaryNeighbours)
            fill_lists(s.sorted_x, n, s.sorted_x, grid.start, grid, h2, nbrs)
            fill_lists(s.sorted_x, n, boundary.position, boundary.start, grid, h2, bnbrs)
            h = kernel.h
            if s.stiffness_scale <= 0.0:
                s.stiffness_scale = rest_constraint_scale(kernel)
            eps = s.relaxation * s.stiffness_scale * s.stiffness_ratio(dt)
            # no correction moves a particle too far at once: a tenth of h per iteration, and
            # in all no faster than StepControl.correction_speed
            cap = min(CORRECTION_CAP * h, control.correction_speed * dt / s.iterations)
            w_dq = density_w(kernel.density_code, (0.2 * h) ** 2, h, h * h)
            args = (s.sorted_mass, n, nbrs.index, nbrs.count, boundary.position, boundary.volume,
                    bnbrs.index, bnbrs.count, h, kernel.density_code, kernel.density_constant,
                    kernel.spiky_grad, material.rest_density)
            tables = None
            lambdas, corrections = constraint_lambdas, apply_corrections
            if phase is not None:
                args = args + (s.sorted_phase, phase.rest_density)
                tables = (s.sorted_phase, phase.rest_density)
                lambdas, corrections = constraint_lambdas_phases, apply_corrections_phases
            t1 = time.perf_counter()
            s.record("pbf: predict + grid on x*", "grid", t1 - t0, n)
            x, moved = s.sorted_x, s.moved_x
            for k in range(s.iterations):
                t1 = time.perf_counter()
                lambdas(x, *args, eps, s.lam, s.lam_sum, s.rho_star, k == 0)
                t2 = time.perf_counter()
                # Jacobi: every Δx from the same x, the moved positions into the other buffer
                corrections(x, *args, s.lam, s.tensile_k / s.stiffness_scale, w_dq, domain.lo,
                            domain.hi, cap, moved)
                x, moved = moved, x
                t3 = time.perf_counter()
                s.record("pbf: density + constraint gradients", "force", t2 - t1, n)
                s.record("pbf: position corrections", "force", t3 - t2, n)
            x_star = moved                     # the free buffer: corrected x* in particle order
            scatter_rows(x, order, n, x_star)
            prediction = (pos.data, vel.data, gravity.vector, f(dt), domain.lo, domain.hi)
            s.density_error_pct = finish(x_star, prediction, s.lam_sum, s.rho_star, order,
                                         acc.data, material.rest_density, n, dt, p.data, s.error,
                                         tables)


def rest_constraint_scale(kernel):
    """D0 = Σⱼ |(mⱼ/ρ0) ∇Wᵢⱼ|² over the rest lattice around one particle (its own gradient
    term vanishes there by symmetry)."""
    _, r = lattice_sites(kernel.spacing, kernel.h, kernel.dim)
    inside = (r > 0) & (r < kernel.h)
    r = r[inside]
    volume = 1.0 / lattice_kernel_sum(kernel.spacing, kernel.h, kernel.dim,
                                      kernel.density_code)
    grad = kernel.spiky_grad * (kernel.h - r) ** 2
    return float(np.sum((volume * grad) ** 2))


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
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


# The one- and several-material kernels below share their loops' pieces (inline, so each
# compiles to the operations written out, in the same order).
@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_terms(x, i, b_pos, b_volume, b_index, b_count, h, h2, code, c_grad, gx, gy, gz):
    """The walls' Σ_b V_b W (un-normalised) and (gx, gy, gz) + Σ_b V_b ∇Wᵢ_b."""
    wall = 0.0
    for k in range(b_count[i]):
        b = b_index[i, k]
        wall += b_volume[b] * density_w_between(x, i, b_pos, b, code, h, h2)
        ux, uy, uz = spiky_gradient(x, i, b_pos, b, h, c_grad)
        gx, gy, gz = add_weighted(b_volume[b], ux, uy, uz, gx, gy, gz)
    return wall, gx, gy, gz


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def store_lambda(i, c, grad2, eps, lam, lam_sum, first):
    """λᵢ = −Cᵢ / (Σ|∇C|² + ε), and its running sum over the iterations."""
    lam[i] = -c / (grad2 + eps)
    lam_sum[i] = lam[i] if first else lam_sum[i] + lam[i]


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def tensile_term(x, i, j, code, h, h2, w_dq, tensile_k):
    """s_corr = −k (W(rᵢⱼ)/W(Δq))⁴ (without the 1/D0, folded into ``tensile_k``)."""
    ratio = density_w_between(x, i, x, j, code, h, h2) / w_dq
    return -tensile_k * ratio * ratio * ratio * ratio


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def add_wall_corrections(x, i, b_pos, b_volume, b_index, b_count, h, c_grad, lam_i, ax, ay, az):
    """(ax, ay, az) + Σ_b V_b λᵢ ∇Wᵢ_b."""
    for k in range(b_count[i]):
        b = b_index[i, k]
        ux, uy, uz = spiky_gradient(x, i, b_pos, b, h, c_grad)
        ax, ay, az = add_weighted(b_volume[b] * lam_i, ux, uy, uz, ax, ay, az)
    return ax, ay, az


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


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def constraint_lambdas(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, code,
                       c_density, c_grad, rest_density, eps, lam, lam_sum, rho_star, first):
    h2 = h * h
    dim = x.shape[1]
    inv_rho0 = 1.0 / rest_density
    for i in numba.prange(n):
        # density and constraint gradients in one pass over the lists: using the Density
        # system's summation as a separate pass was measured 10–15 % slower per substep
        rho = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        squares = 0.0
        for k in range(count[i]):
            j = index[i, k]
            rho += mass[j] * density_w_between(x, i, x, j, code, h, h2)
            ux, uy, uz = spiky_gradient(x, i, x, j, h, c_grad)
            w = mass[j] * inv_rho0
            gx += w * ux
            gy += w * uy
            gz += w * uz
            squares += w * w * (ux * ux + uy * uy + uz * uz)
        wall, gx, gy, gz = add_wall_terms(x, i, b_pos, b_volume, b_index, b_count, h, h2,
                                          code, c_grad, gx, gy, gz)
        rho = c_density * (rho + rest_density * wall)
        rho_star[i] = rho
        c = max(rho * inv_rho0 - 1.0, 0.0)
        store_lambda(i, c, squared_norm(gx, gy, gz, dim) + squares, eps, lam, lam_sum, first)


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def apply_corrections(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, code,
                      c_density, c_grad, rest_density, lam, tensile_k, w_dq, lo, hi, cap, out):
    """outᵢ = x*ᵢ + Δxᵢ. Jacobi: every Δx from the same x*, so the moved rows go to another
    array (``out``), one loop, nothing allocated."""
    h2 = h * h
    inv_rho0 = 1.0 / rest_density
    limit2 = cap * cap
    for i in numba.prange(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = index[i, k]
            s_corr = tensile_term(x, i, j, code, h, h2, w_dq, tensile_k)
            ux, uy, uz = spiky_gradient(x, i, x, j, h, c_grad)
            w = mass[j] * inv_rho0 * (lam[i] + lam[j] + s_corr)
            ax, ay, az = add_weighted(w, ux, uy, uz, ax, ay, az)
        ax, ay, az = add_wall_corrections(x, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                          lam[i], ax, ay, az)
        move(x, i, ax, ay, az, limit2, lo, hi, out)


@numba.njit(inline="always", fastmath=FASTMATH, cache=True)
def move(x, i, ax, ay, az, limit2, lo, hi, out):
    """outᵢ = xᵢ + Δx, Δx = (ax, ay, az) capped at length √limit2, clamped into [lo, hi]."""
    d2 = ax * ax + ay * ay
    if x.shape[1] == 3:
        d2 += az * az
    scale = math.sqrt(limit2 / d2) if d2 > limit2 else 1.0
    out[i, 0] = min(max(x[i, 0] + scale * ax, lo[0]), hi[0])
    out[i, 1] = min(max(x[i, 1] + scale * ay, lo[1]), hi[1])
    if x.shape[1] == 3:
        out[i, 2] = min(max(x[i, 2] + scale * az, lo[2]), hi[2])


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _finish(x_star, prediction, lam_sum, rho_star, order, acc, rest_density, n, dt, pressure,
            error):
    """λ and ρ* are in sorted order (row k belongs to particle order[k]): gathered back by
    scatter so every row is written once."""
    land_on(x_star, prediction, acc, n, dt)
    for k in numba.prange(n):
        i = order[k]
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


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def _finish_phases(x_star, prediction, lam_sum, rho_star, order, acc, rest_body, phase,
                   rest_density, n, dt, pressure, error):
    """``_finish`` with each particle's own ρ0ᵢ (``phase`` in sorted order, like λ and ρ*)."""
    land_on(x_star, prediction, acc, n, dt)
    for k in numba.prange(n):
        i = order[k]
        r = rho_star[k]
        r0 = rest_density[phase[k]]
        pressure[i] = -lam_sum[k] * r * r * rest_body / (r0 * r0 * dt * dt)
        error[k] = max(r / r0 - 1.0, 0.0)


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def constraint_lambdas_phases(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h,
                              code, c_density, c_grad, rest_body, phase, rest_density, eps, lam,
                              lam_sum, rho_star, first):
    """λᵢ of a body of several materials (module docstring); ``rest_body`` is ρ0 of the
    body's own material, ``phase`` the sorted rows' materials."""
    h2 = h * h
    dim = x.shape[1]
    for i in numba.prange(n):
        r0 = rest_density[phase[i]]
        volume = mass[i] / r0
        number = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        squares = 0.0
        for k in range(count[i]):
            j = index[i, k]
            number += density_w_between(x, i, x, j, code, h, h2)
            ux, uy, uz = spiky_gradient(x, i, x, j, h, c_grad)
            gx += ux
            gy += uy
            gz += uz
            squares += rest_body / rest_density[phase[j]] * (ux * ux + uy * uy + uz * uz)
        wall, bx, by, bz = add_wall_terms(x, i, b_pos, b_volume, b_index, b_count, h, h2,
                                          code, c_grad, 0.0, 0.0, 0.0)
        rho = c_density * (mass[i] * number + r0 * wall)
        rho_star[i] = rho
        c = max(rho / r0 - 1.0, 0.0)
        gx = volume * gx + bx
        gy = volume * gy + by
        gz = volume * gz + bz
        grad2 = rest_body / r0 * squared_norm(gx, gy, gz, dim) + volume * volume * squares
        store_lambda(i, c, grad2, eps, lam, lam_sum, first)


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def apply_corrections_phases(x, mass, n, index, count, b_pos, b_volume, b_index, b_count, h, code,
                             c_density, c_grad, rest_body, phase, rest_density, lam, tensile_k,
                             w_dq, lo, hi, cap, out):
    """outᵢ = x*ᵢ + Δxᵢ of a body of several materials (module docstring); Jacobi, as
    ``apply_corrections``."""
    h2 = h * h
    limit2 = cap * cap
    for i in numba.prange(n):
        r0 = rest_density[phase[i]]
        v_i = mass[i] / r0
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = index[i, k]
            s_corr = tensile_term(x, i, j, code, h, h2, w_dq, tensile_k)
            ux, uy, uz = spiky_gradient(x, i, x, j, h, c_grad)
            v_j = mass[j] / rest_density[phase[j]]
            w = lam[i] * v_i + lam[j] * v_j + s_corr * 0.5 * (v_i + v_j)
            ax, ay, az = add_weighted(w, ux, uy, uz, ax, ay, az)
        ax, ay, az = add_wall_corrections(x, i, b_pos, b_volume, b_index, b_count, h, c_grad,
                                          lam[i], ax, ay, az)
        weight = rest_body / r0
        move(x, i, weight * ax, weight * ay, weight * az, limit2, lo, hi, out)
