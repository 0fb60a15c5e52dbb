"""SurfaceTension: the continuum surface force (the ``surface_tension`` effect) of Brackbill,
Kothe & Zemach 1992 ("A continuum method for modeling surface tension", J. Comput. Phys. 100,
335-354) in SPH, the force per unit volume at a free surface

    f = −σ κ n̂ δ,     δ = C |∇c|,  n̂ = −∇c/|∇c|,  κ = ∇ₛ·n̂

with c = Σⱼ Vⱼ W(x − xⱼ) the fluid's colour (1 inside, falling to 0 across the surface), n̂ the
outward normal and κ the curvature (1/R on a disc, 2/R on a sphere): a pressure jump σκ across
the surface, nothing inside. Two passes over neighbour lists of their own, out to H = 2h (the
spiky kernel at that support; lists within h gave normals and curvatures too noisy to use):

1. ∇cᵢ = V Σⱼ ∇ᵢW(xᵢ − xⱼ); a particle has a surface normal where |∇cᵢ| is over 0.3 of its
   value at a flat surface: the first two layers (deeper inside, ∇c is lattice noise pointing
   anywhere, ≤ 3 % of the surface's; letting the third layer in with its noisy normals made
   the drop ring 15 % faster).
2. κᵢ = (d − 1) Σⱼ wⱼ (n̂ⱼ − n̂ᵢ)·∇ᵢW / Σⱼ wⱼ (xⱼ − xᵢ)·(I − n̂ᵢn̂ᵢᵀ)∇ᵢW over the neighbours
   that have a normal: the divergence along the surface, renormalised by the kernel's moment along
   the surface only (renormalising by its full trace, as for a bulk divergence, doubles κ in
   the thin band that has normals), clamped to |κ| ≤ (d − 1)/Δx: a particle whose neighbours
   with normals all lie along its own normal has almost no moment along the surface, and its κ
   was seen at 10⁵/m (a 49-particle blob landing, PBF: 68 m/s within a frame); a curvature radius
   under one spacing is not resolved anyway. Then aᵢ += −σ C κᵢ wᵢ|∇cᵢ| n̂ᵢ V / mᵢ, with wᵢ the
   particle's surface weight, ramping from 0 to 1 as |∇cᵢ| goes from 0.3 to 0.4 of a flat
   surface's (``surface_weight``: nobody's force switches on at once).

Calibration, derived, not fitted: across a surface the force must integrate to σκ per unit
area, ∫ δ dn = 1. The colour is summed over fluid particles only, so it falls from 1 to about ½
at the last particle: the fluid side holds half of the jump, C = 2 (``DELTA_SCALE``; a flat
square lattice's layers give Δx Σ|∇c| = 0.4925 in 2D, 0.4986 in 3D, tested). The curvature of
band particles inside the surface, 1/(R − d), overshoots 1/R, but their circumference 2π(R − d)
undershoots 2πR by as much, so the sum is σ/R·2πR: measured on lattice discs, Σ m a·r̂ = 0.976
and 1.013 × 2πσ (spacing 1 cm and 5 mm, R = 0.1 m), on a lattice sphere 0.950 × 8πσR (tested).

What it reproduces (tests/test_surface_tension.py; README "Surface tension"): the 2D drop's
mode-2 period at 0.93-0.98 of Lamb's, whatever R (0.05-0.2 m), σ (2.5-40 N/m), the spacing or
the solver (PBF with its tensile correction off: PBF's s_corr is an attraction of its own, a
second surface tension that makes the drop ring at 0.7 of Lamb's period); a square becomes a
disc at constant area; the interior pressure is the Laplace σ/R only. Not exact: a relaxed
drop's second layer has 0.29 of the first layer's |∇c| (0.40 on the lattice), under the ramp,
so its static force is 0.84 × 2πσ, and its response to a mode-2 deformation is 1.3 × what
that static force predicts; the two errors meet in the 2-7 % short period. A 3D drop rings at
0.81, 0.87 and 0.88 (R = 8, 10, 12 spacings) of Lamb's 2π√(ρR³/(8σ)) (``python -m demo.bench
--drops``, rows 11-13).

Models tried before, kept here so nobody retries them: the pair cohesion of Tartakovsky &
Panchenko 2016 (a pair force κ m m cos(3πr/2h)), Akinci et al. 2013's cohesion kernel, and
wider smooth attractions (Nugent & Posch 2000's van der Waals term) all make the water a jelly.
The attraction's virial presses the interior to ~σ/H (3 kPa where σ/R is 100 Pa), and SPH
particles packed under a pressure resist shear like a jammed solid whose modulus grows with it:
the drop rang at 0.44-0.55 × Lamb's period (0.69 for the smooth attraction at 6 spacings) and a
square stopped as an octagon. (That model's σ calibration also assumed number density ρ0/m,
which is 0.785/Δx² at the engine's particle mass: its σ was 0.62 of the one asked for.) A pair
force with zero virial, attraction minus a shorter repulsion, swells the drop (its surface
energy falls as density does, and free-surface solvers hold no tension). The capillary stress
tensor (Hu & Adams 2006 forms) pulls the surface layer into pairs; CSF on lists within h shed
the lattice's tips.

Walls: the colour counts fluid particles only, so fluid against a wall has normals pointing
into it; along a flat wall κ ≈ 0 and nothing acts. There is no contact-angle model: walls are
neither wetting nor sticky.
Momentum: CSF forces are per particle, not pairwise; their sum over a closed surface vanishes
only to the accuracy of κ, so the net force is taken off the surface particles (``add_balanced``):
the body's momentum is kept to rounding. (Several drops in one body share that correction.)

Time step: capillary waves of wavelength ~Δx must be resolved, Brackbill et al.'s dt ≤
√(ρ0 Δx³ / (2π σ)); ``attach`` lowers the body's ``StepControl.max_dt`` to it.
Runs only on bodies with a SurfaceTension component; σ = 0 adds nothing.
"""
import math
from dataclasses import dataclass

import esper
import numba
import numpy as np

from systems.core.components import (Acceleration, CellGrid, Fluid, ListSkin, Mass,
                               NeighbourList, ParticleArray, Position, StepControl)
from systems.core.grid import neighbour
from systems.core.kernels import FASTMATH, constants, spiky_grad_factor, spiky_gradient
from systems.core.stages import FORCES
from systems.core.parallel import parallel_kernel
from systems.neighbour_grid import fill_lists, unsorted_drift

SUPPORT = 2.0          # the surface terms' kernel support, in units of h
# a particle's surface weight ramps from 0 to 1 as |∇c| goes from RAMP[0] to RAMP[1] times its
# value at a flat surface: inside, |∇c| is lattice noise (measured: ≤ 3 % of the surface's)
RAMP = (0.3, 0.4)
# δ = C|∇c|: the colour falls from 1 to ½ at the last particle, so the fluid side holds half of
# the jump (continuum); on a flat lattice Δx Σ|∇c| over the layers is 0.49 (tested)
DELTA_SCALE = 2.0


class SurfaceTensionParameterError(ValueError):
    """A bad ``surface_tension`` parameter, named in the message. A ValueError even for a value
    that is not a number (systems.core.checks would raise TypeError): Simulation.add_effect rewraps
    TypeErrors, which would lose the class."""


@dataclass(eq=False)
class SurfaceTension:
    """Surface tension σ (N/m) of the body and the constants of its surface force: support H
    (m), rest volume V of a particle (m^dim), the |∇c| (1/m) where a particle's surface weight
    starts and ends its ramp, the δ scale C, the largest curvature (1/m) the force uses, and
    the capillary time-step limit (s)."""
    sigma: float
    support: float
    volume: float
    ramp_start: float
    ramp_end: float
    delta_scale: float
    max_curvature: float
    capillary_dt: float = float("inf")


class SurfaceNeighbours(NeighbourList):
    """Fluid particles within the surface terms' support H = 2h (itself included)."""
    headroom = 8


class ColourGradient(ParticleArray):
    """(capacity, dim) ∇c (1/m), rebuilt every substep by SurfaceTensionForce."""
    recomputed = True


class SurfaceNormal(ParticleArray):
    """(capacity, dim) outward unit normal −∇c/|∇c| of a surface particle, 0 elsewhere."""
    recomputed = True


class SurfaceAcceleration(ParticleArray):
    """(capacity, dim) m/s²: each particle's surface force per mass before the net force is
    taken off (``add_balanced``)."""
    recomputed = True


class SurfaceWeight(ParticleArray):
    """(capacity,) how much of a surface particle a particle is, 0 to 1 (``surface_weight``)."""
    recomputed = True


@numba.njit(inline="always", cache=True)
def surface_weight(g, start, end):
    """0 below |∇c| = start, 1 above end, linear between: no particle's force or normal
    switches on at once as it nears the surface."""
    return min(max((g - start) / (end - start), 0.0), 1.0)


def flat_surface(spacing, support, dim):
    """|∇c| (1/m) of each layer of a square (cubic) lattice of ``spacing`` under a flat free
    surface, top layer first, down to where the kernel no longer reaches the surface: the spiky
    kernel of ``support``, summed over lattice points as the simulation sums it."""
    span = int(math.ceil(support / spacing))
    axis = np.arange(-span, span + 1) * spacing
    c_grad = constants(support, dim).spiky_grad
    gradients = []
    for layer in range(span + 1):
        ys = -np.arange(0, layer + span + 1) * spacing        # the lattice below the surface
        grids = np.meshgrid(*([axis, ys] + ([axis] if dim == 3 else [])), indexing="ij")
        pts = np.stack([g.ravel() for g in grids], axis=1)
        sep = np.zeros(dim)
        sep[1] = -layer * spacing
        d = sep - pts
        r = np.linalg.norm(d, axis=1)
        inside = np.nonzero((r > 0) & (r < support))[0]
        s = np.array([spiky_grad_factor(r[k], support, c_grad) for k in inside])
        gradients.append(abs(spacing ** dim * np.sum(s * d[inside, 1])))
    return np.array(gradients)


def calibration(spacing, h, dim):
    """(H, V, ramp start, ramp end) of a body: the support, the rest volume and the |∇c| of
    the surface weight's ramp, relative to a flat lattice's surface layer."""
    support = SUPPORT * h
    top = flat_surface(spacing, support, dim)[0]
    return support, spacing ** dim, RAMP[0] * top, RAMP[1] * top


def brackbill_dt(sigma, rest_density, spacing):
    """Brackbill et al. 1992's capillary limit √(ρ Δx³ / (2π σ)) (inf for σ = 0)."""
    return math.sqrt(rest_density * spacing ** 3 / (2.0 * math.pi * sigma)) if sigma > 0 else float("inf")


def _sigma(value):
    if isinstance(value, (bool, str, bytes)) or not hasattr(value, "__float__"):
        raise SurfaceTensionParameterError(
            f"sigma must be a number (surface tension, N/m), got {type(value).__name__} {value!r}")
    try:
        sigma = float(value)
    except (TypeError, ValueError):
        raise SurfaceTensionParameterError(
            f"sigma must be a number (surface tension, N/m), got {type(value).__name__} {value!r}") from None
    if not math.isfinite(sigma):
        raise SurfaceTensionParameterError(f"sigma must be finite (N/m), got {sigma}")
    if sigma < 0:
        raise SurfaceTensionParameterError(f"sigma must be ≥ 0 (N/m), got {sigma}")
    return sigma


class SurfaceTensionForce(esper.Processor):
    name = "surface_tension"
    effect = "surface_tension"
    stage = FORCES
    requires = (Fluid, SurfaceTension, Position, Mass, Acceleration, CellGrid, SurfaceNeighbours,
                ColourGradient, SurfaceNormal, SurfaceWeight, SurfaceAcceleration)

    @staticmethod
    def attach(sim, sigma):
        """Give the body surface tension ``sigma`` (N/m; water 0.0728) — Simulation.add_effect(
        "surface_tension", sigma=...), a scene file's [effects.surface_tension]. Replaces an
        earlier one. Lowers the body's max_dt to the capillary limit."""
        sigma = _sigma(sigma)
        support, volume, start, end = calibration(sim.spacing, sim.h, sim.dim)
        st = SurfaceTension(sigma, support, volume, start, end, DELTA_SCALE,
                            (sim.dim - 1) / sim.spacing,
                            brackbill_dt(sigma, sim.rest_density, sim.spacing))
        control = sim.component(StepControl)
        control.max_dt = min(control.max_dt, st.capillary_dt)
        rows, dtype = sim.component(Position).data.shape, sim.component(Position).data.dtype
        sim.attach(SurfaceNeighbours(np.zeros((rows[0], 1), np.int32), np.zeros(rows[0], np.int32)))
        sim.attach(ColourGradient(np.zeros(rows, dtype)))
        sim.attach(SurfaceNormal(np.zeros(rows, dtype)))
        sim.attach(SurfaceWeight(np.zeros(rows[0], dtype)))
        sim.attach(SurfaceAcceleration(np.zeros(rows, dtype)))
        return sim.attach(st)

    def process(self, dt):
        for ent, (fluid, st, pos, mass, acc, grid, nbrs, grad, normal, weight, surface) in \
                esper.get_components(*self.requires):
            n = fluid.count
            if st.sigma == 0.0 or n == 0:
                continue
            drift = unsorted_drift(esper.try_component(ent, ListSkin), n, grid)
            fill_lists(pos.data, n, pos.data, grid.start, grid, st.support * st.support, nbrs,
                       drift)
            real = pos.data.dtype.type        # the body's float type: one compiled signature
            c_grad = real(constants(st.support, pos.data.shape[1]).spiky_grad)
            surface_normals(pos.data, n, nbrs.index, nbrs.count, real(st.support), c_grad,
                            real(st.volume), real(st.ramp_start), real(st.ramp_end), grad.data,
                            normal.data, weight.data)
            curvature_force(pos.data, mass.data, n, nbrs.index, nbrs.count, real(st.support),
                            c_grad, real(st.volume), real(st.sigma * st.delta_scale),
                            real(st.max_curvature), grad.data, normal.data, weight.data,
                            surface.data)
            add_balanced(surface.data, mass.data, weight.data, n, acc.data)


@parallel_kernel(fastmath=FASTMATH)
def surface_normals(pos, n, index, count, support, c_grad, volume, start, end, grad, normal,
                    weight):
    """grad[i] = ∇cᵢ = V Σⱼ ∇ᵢW(xᵢ − xⱼ); weight[i] = surface_weight(|∇cᵢ|); normal[i] =
    −∇cᵢ/|∇cᵢ| where the weight is not 0, else 0. A gather, summed in list order."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for k in range(count[i]):
            wx, wy, wz = spiky_gradient(pos, i, pos, neighbour(index, i, k), support,
                                        c_grad)
            gx += wx
            gy += wy
            gz += wz
        gx *= volume
        gy *= volume
        gz *= volume
        g = math.sqrt(gx * gx + gy * gy + gz * gz)
        w = surface_weight(g, start, end)
        inv = -1.0 / g if w > 0.0 else 0.0
        weight[i] = w
        grad[i, 0] = gx
        grad[i, 1] = gy
        normal[i, 0] = gx * inv
        normal[i, 1] = gy * inv
        if dim == 3:
            grad[i, 2] = gz
            normal[i, 2] = gz * inv


@parallel_kernel(fastmath=FASTMATH)
def curvature_force(pos, mass, n, index, count, support, c_grad, volume, sigma_c, max_curvature,
                    grad, normal, weight, surface):
    """κᵢ from the neighbours' normals, each weighted by its surface weight (module docstring,
    pass 2), then surface[i] = −σC κᵢ wᵢ|∇cᵢ| n̂ᵢ V/mᵢ (0 for a particle without a normal). A
    gather: row i writes only its own row."""
    dim = pos.shape[1]
    for i in numba.prange(n):
        surface[i, 0] = 0.0
        surface[i, 1] = 0.0
        if dim == 3:
            surface[i, 2] = 0.0
        if weight[i] == 0.0:
            continue
        nx = normal[i, 0]
        ny = normal[i, 1]
        nz = normal[i, 2] if dim == 3 else 0.0
        spread = 0.0        # Σ V (n̂ⱼ − n̂ᵢ)·∇ᵢW
        moment = 0.0        # Σ V (xⱼ − xᵢ)·(I − n̂ᵢn̂ᵢᵀ)∇ᵢW
        for k in range(count[i]):
            j = neighbour(index, i, k)
            wj = weight[j]
            if wj == 0.0:
                continue
            mx = normal[j, 0]
            my = normal[j, 1]
            mz = normal[j, 2] if dim == 3 else 0.0
            wx, wy, wz = spiky_gradient(pos, i, pos, j, support, c_grad)
            wx *= wj
            wy *= wj
            wz *= wj
            spread += (mx - nx) * wx + (my - ny) * wy + (mz - nz) * wz
            rx = pos[j, 0] - pos[i, 0]
            ry = pos[j, 1] - pos[i, 1]
            rz = pos[j, 2] - pos[i, 2] if dim == 3 else 0.0
            rn = rx * nx + ry * ny + rz * nz
            wn = wx * nx + wy * ny + wz * nz
            moment += rx * wx + ry * wy + rz * wz - rn * wn
        if moment <= 0.0:
            continue
        kappa = min(max((dim - 1) * spread / moment, -max_curvature), max_curvature)
        g = math.sqrt(grad[i, 0] * grad[i, 0] + grad[i, 1] * grad[i, 1]
                      + (grad[i, 2] * grad[i, 2] if dim == 3 else 0.0))
        s = -sigma_c * kappa * weight[i] * g * volume / mass[i]
        surface[i, 0] = s * nx
        surface[i, 1] = s * ny
        if dim == 3:
            surface[i, 2] = s * nz


@numba.njit(cache=True)
def add_balanced(surface, mass, weight, n, acc):
    """acc += surface − wᵢ F/Σ mⱼwⱼ, F = Σ mⱼ surface[j]: the net force, which the curvature's
    errors leave (1–2 % of the inward total on a drop; a weightless drop drifted 6 mm in 3 s),
    is taken off the surface particles in proportion to their weight, so the body's momentum is
    kept. Summed serially, in row order: the same bits whatever the thread count."""
    dim = surface.shape[1]
    fx = 0.0
    fy = 0.0
    fz = 0.0
    total = 0.0
    for i in range(n):
        fx += mass[i] * surface[i, 0]
        fy += mass[i] * surface[i, 1]
        if dim == 3:
            fz += mass[i] * surface[i, 2]
        total += mass[i] * weight[i]
    if total == 0.0:
        return
    fx /= total
    fy /= total
    fz /= total
    for i in range(n):
        acc[i, 0] += surface[i, 0] - weight[i] * fx
        acc[i, 1] += surface[i, 1] - weight[i] * fy
        if dim == 3:
            acc[i, 2] += surface[i, 2] - weight[i] * fz
