"""SurfaceTension: cohesion between fluid particles (the ``surface_tension`` effect), the
pairwise-force SPH model of Tartakovsky & Panchenko 2016 ("Pairwise Force Smoothed Particle
Hydrodynamics model for multiphase flow: surface tension and contact line dynamics", J.
Comput. Phys. 305, 1119-1146; the force shape is Tartakovsky & Meakin 2005, Phys. Rev. E 72,
026301).

Every pair of fluid particles closer than the kernel support h exchanges a central force

    F_ij = κ m_i m_j φ(r_ij / h) r̂_ij,     φ(q) = cos(3π q / 2)   (0 ≤ q < 1, r̂_ij = x_ij/r_ij)

repulsive for r < h/3 and attractive beyond, zero at r = h; so aᵢ += κ Σⱼ mⱼ φ r̂ᵢⱼ. The pair
terms are equal and opposite and central: momentum and angular momentum are conserved, and the
force is the gradient of a pair potential (it does no net work over a closed path).

Calibration to σ (N/m), derived, not fitted. For a pair potential u(r) (F = −u') in a fluid
of uniform number density n = ρ0/m, the work to split the fluid along a plane is 2σ per unit
area (mean-field, pair distribution g = 1: the relation T&P 2016 use to tie their pair
coefficient to σ). Integrating the pair energy of the two half-spaces and then by parts:

    2D:  σ = −n² ∫₀ʰ r² u dr = −(n²/3) ∫₀ʰ r³ F dr  = −(ρ0²/3) κ h⁴ I₃
    3D:  σ = −(π/2) n² ∫₀ʰ r³ u dr = −(π/8) n² ∫₀ʰ r⁴ F dr = −(π/8) ρ0² κ h⁵ I₄

with I_k = ∫₀¹ q^k cos(3πq/2) dq: I₃ = 2(16 + 24π − 9π³)/(27π⁴) = −0.142703,
I₄ = 2(144π² − 128 − 27π⁴)/(81π⁵) = −0.107862 (checked against quadrature in the tests). So κ
= −3σ/(ρ0² h⁴ I₃) in 2D and −8σ/(π ρ0² h⁵ I₄) in 3D: σ and ρ0 fix it, nothing is tuned.

What it reproduces and what it does not (measured; README "Surface tension"): it is stable
with every solver in 2D and 3D, a drop holds together at rest density, a square of water pulls
its corners in (outline spread 0.32 → 0.13) and keeps its area. It does NOT behave as a liquid
at rest: the 2D drop oscillates at about twice Lamb's frequency (period 0.44–0.55 × Lamb's
2π/√(6σ/(ρR³)) with DFSPH and WCSPH, shorter as R/h grows: 0.55 at R = 5h, 0.44 at R = 7.5h),
the relaxed square stops as a rounded octagon, and a weightless 2:1 slab keeps its aspect
ratio. The attraction's bulk virial presses the interior to ~6σ/h (measured 2150 Pa at σ = 10
N/m, h = 2 cm, where the Laplace pressure is σ/R = 100 Pa), and a packing of SPH particles
under that pressure resists shear like a jammed solid whose elastic and yield stresses dwarf
the capillary ones (σ/R). Every cohesion model tried shares this (Akinci et al. 2013's cohesion
is stiffer still, and a pair force with zero bulk virial, φ + 2.32 (1 − q), was 4× stiffer
again: 0.12 × Lamb's period); models that act only at the surface stay liquid but, with the 8
(2D) to 26 (3D) neighbours of h = 2 × spacing, their surfaces were noisy and shed particles.
Among those, the capillary stress σ|∇c|(I − n̂n̂) (Lafaurie et al. 1994) in SPH's symmetric
and difference forms (Hu & Adams 2006) pulled the surface layer into pairs within 5 frames
(tensile instability); with Monaghan 2000's artificial stress the drop kept its layer for
0.1 s and still fell apart within 3 s; CSF along the normal with a renormalised tangential
curvature, clamped to |κ| ≤ 1/h, grew bumps and shed the lattice's tips within 0.1 s.

Walls: fluid–wall pairs feel no cohesion (boundary neighbours are not used): walls are neither
wetting nor sticky (no contact-angle model).

Time step: a capillary wave of wavelength ~h must be resolved (Brackbill et al. 1992:
dt ≤ √(ρ0 h³ / (2π σ))), and the pair force is a stiff spring: dt ≤ 1/ω with ω² = κ m (3π/2h)
· 2N (``pair_dt``: φ's steepest slope, twice the rest lattice's N neighbours), 0.057 √(ρ0 h³/σ)
in 2D and 0.041 √(ρ0 h³/σ) in 3D at h = 2 × spacing — the tighter of the two. ``attach`` lowers
the body's ``StepControl.max_dt`` to it. Measured: a weightless square of water at σ = 300 N/m,
h = 4 cm, broke apart at dt = 0.5 √(ρ0 h³/(2πσ)) and relaxed at 0.26 of it (this limit: 0.14).
Limit not covered: a 30 cm drop at σ = 100 N/m (interior ~16 kPa) falling 0.8 m onto the floor
collapsed there (30 × rest density) with the balanced preset even at this limit (1.4 ms); it
landed with max_dt = 1 ms or the accurate preset, and at σ = 30 N/m with balanced.
Runs only on bodies with a SurfaceTension component; σ = 0 adds nothing.
"""
import math
from dataclasses import dataclass

import esper
import numba
import numpy as np

from engine.components import (Acceleration, Fluid, FluidNeighbours, Kernel, Mass, Position,
                               StepControl)
from engine.kernels import FASTMATH, separation
from engine.lattice import lattice_sites
from engine.schedule import FORCES

# ∫₀¹ q^k cos(3πq/2) dq, closed forms (see the module docstring)
MOMENT_3 = 2.0 * (16.0 + 24.0 * math.pi - 9.0 * math.pi ** 3) / (27.0 * math.pi ** 4)
MOMENT_4 = 2.0 * (144.0 * math.pi ** 2 - 128.0 - 27.0 * math.pi ** 4) / (81.0 * math.pi ** 5)


class SurfaceTensionParameterError(ValueError):
    """A bad ``surface_tension`` parameter, named in the message. A ValueError even for a value
    that is not a number (engine.checks would raise TypeError): Simulation.add_effect rewraps
    TypeErrors, which would lose the class."""


@dataclass(eq=False)
class SurfaceTension:
    """Surface tension σ (N/m) of the body and the pair coefficient κ it implies
    (aᵢ = κ Σⱼ mⱼ φ(rᵢⱼ/h) r̂ᵢⱼ, m³/(kg s²)·… in SI), and the capillary time-step limit (s)."""
    sigma: float
    coefficient: float
    capillary_dt: float = float("inf")


def pair_coefficient(sigma, rest_density, h, dim):
    """κ of the pair force that gives surface tension ``sigma`` (derivation: module docstring)."""
    if dim == 2:
        return -3.0 * sigma / (rest_density ** 2 * h ** 4 * MOMENT_3)
    return -8.0 * sigma / (math.pi * rest_density ** 2 * h ** 5 * MOMENT_4)


def brackbill_dt(sigma, rest_density, h):
    """Brackbill et al. 1992's capillary limit √(ρ h³ / (2π σ)) (inf for σ = 0)."""
    return math.sqrt(rest_density * h ** 3 / (2.0 * math.pi * sigma)) if sigma > 0 else float("inf")


def pair_dt(kappa, mass, spacing, h, dim):
    """1/ω for the pair force's stiffness, ω² = κ m Σⱼ max|dφ/dr| = κ m (3π/2h) · 2 N, N the
    rest lattice's neighbours within h (twice as many, all at the steepest point of φ: an
    upper bound that holds while water is compressed, as at an impact). Half of symplectic
    Euler's limit 2/ω; inf for κ = 0."""
    if kappa <= 0:
        return float("inf")
    _, r = lattice_sites(spacing, h, dim)
    neighbours = int(np.count_nonzero((r > 0) & (r < h)))
    omega2 = kappa * mass * (1.5 * math.pi / h) * 2 * neighbours
    return 1.0 / math.sqrt(omega2)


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
    requires = (Fluid, SurfaceTension, Position, Mass, Acceleration, Kernel, FluidNeighbours)

    @staticmethod
    def attach(sim, sigma):
        """Give the body surface tension ``sigma`` (N/m; water 0.0728) — Simulation.add_effect(
        "surface_tension", sigma=...), a scene file's [effects.surface_tension]. Replaces an
        earlier one. Lowers the body's max_dt to the capillary limit."""
        sigma = _sigma(sigma)
        rho0 = sim.rest_density
        kappa = pair_coefficient(sigma, rho0, sim.h, sim.dim)
        st = SurfaceTension(sigma, kappa, min(brackbill_dt(sigma, rho0, sim.h),
                                              pair_dt(kappa, sim.particle_mass, sim.spacing, sim.h, sim.dim)))
        control = sim.component(StepControl)
        control.max_dt = min(control.max_dt, st.capillary_dt)
        return sim.attach(st)

    def process(self, dt):
        for _, (fluid, st, pos, mass, acc, kernel, nbrs) in esper.get_components(*self.requires):
            if st.coefficient == 0.0 or fluid.count == 0:
                continue
            real = pos.data.dtype.type        # the body's float type: one compiled signature
            cohesion(pos.data, mass.data, fluid.count, nbrs.index, nbrs.count, real(kernel.h),
                     real(st.coefficient), acc.data)


@numba.njit(parallel=True, fastmath=FASTMATH, cache=True)
def cohesion(pos, mass, n, index, count, h, kappa, acc):
    """aᵢ += κ Σⱼ mⱼ cos(3π rᵢⱼ / 2h) (xᵢ − xⱼ)/rᵢⱼ over the fluid neighbours within h. A
    gather: row i writes only its own acceleration, summed in neighbour-list order."""
    dim = pos.shape[1]
    a = 1.5 * math.pi / h
    h2 = h * h
    for i in numba.prange(n):
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = index[i, k]
            dx, dy, dz, r2 = separation(pos, i, pos, j)
            if r2 >= h2 or r2 == 0.0:      # itself, or coincident: no direction to act along
                continue
            r = math.sqrt(r2)
            f = kappa * mass[j] * math.cos(a * r) / r
            ax += f * dx
            ay += f * dy
            az += f * dz
        acc[i, 0] += ax
        acc[i, 1] += ay
        if dim == 3:
            acc[i, 2] += az
