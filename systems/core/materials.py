"""Fluids by name. A material is its rest density and dynamic viscosity (SI units).

One body of fluid may hold several materials (``Simulation.add_block(..., material="honey")``
in a water simulation): each particle carries its material's index (``components.Phase``), its
mass is its material's ρ0 times the rest-lattice volume, and the kernels use the material of
each particle (systems/density.py explains the density, systems/pressure_force.py the forces).
"""
from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class FluidMaterial:
    """``rest_density`` ρ0 in kg/m³, ``viscosity`` μ in Pa·s (0 = inviscid: no viscosity system
    runs), and optionally a fixed WCSPH ``stiffness`` k = c² in m²/s² (None: c follows the
    scene, see ``Simulation``)."""
    name: str
    rest_density: float
    viscosity: float = 0.0
    stiffness: float | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"material name must be a non-empty string, got {self.name!r}")
        for key in ("rest_density", "viscosity"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"material {self.name!r}: {key} must be a finite number, got {value!r}")
        if self.rest_density <= 0:
            raise ValueError(f"material {self.name!r}: rest_density must be > 0 kg/m³, got {self.rest_density}")
        if self.viscosity < 0:
            raise ValueError(f"material {self.name!r}: viscosity must be ≥ 0 Pa·s, got {self.viscosity}")
        if self.stiffness is not None and not (isinstance(self.stiffness, (int, float))
                                               and math.isfinite(self.stiffness) and self.stiffness > 0):
            raise ValueError(f"material {self.name!r}: stiffness must be a finite number > 0, got {self.stiffness!r}")


MATERIALS = {
    "water": FluidMaterial("water", rest_density=1000.0, viscosity=1e-3),
    # the original design's "honey": 1e4 Pa·s (real honey is 2–10 Pa·s); needs implicit viscosity
    "honey": FluidMaterial("honey", rest_density=1420.0, viscosity=1e4),
}


def material(spec) -> FluidMaterial:
    """A FluidMaterial from a name in MATERIALS or a FluidMaterial itself."""
    if isinstance(spec, FluidMaterial):
        return spec
    if isinstance(spec, str) and spec in MATERIALS:
        return MATERIALS[spec]
    raise ValueError(f"unknown material {spec!r}; known: {sorted(MATERIALS)} "
                     "(or pass an systems.core.materials.FluidMaterial)")


def pair_viscosity(mu_a, mu_b):
    """The viscosity μ_ab acting between a particle of viscosity μ_a and one of μ_b: the
    harmonic mean 2 μ_a μ_b / (μ_a + μ_b) (0 if either is 0), symmetric, so the pair forces
    stay equal and opposite and the implicit solver's matrix symmetric positive definite.

    Why the harmonic mean: momentum diffuses across the interface through half a particle
    spacing of each fluid in series, and resistances in series add — the same reason the
    conductivity between SPH particles of two materials is the harmonic mean (Cleary &
    Monaghan 1999, "Conduction modelling using SPH", J. Comput. Phys. 148) and the
    inter-particle viscosity of Hu & Adams 2006 ("A multi-phase SPH method for macroscopic
    and mesoscopic flows", J. Comput. Phys. 213) is 2 μ_a μ_b/(μ_a + μ_b). It keeps the shear
    stress continuous across the interface, so the thin fluid takes the velocity jump: water
    slides over honey (μ_ab ≈ 2e-3 Pa·s for water and 1e4 Pa·s honey). The arithmetic mean
    (≈ 5e3 Pa·s there) would glue a kernel's width of water to the honey and make water's
    explicit viscosity step as short as honey's."""
    if mu_a <= 0.0 or mu_b <= 0.0:
        return 0.0
    return 2.0 * mu_a * mu_b / (mu_a + mu_b)


def tables(materials):
    """(rest densities (k,), viscosities (k,), pair viscosities (k, k)) of ``materials``, as
    float64 arrays for the kernels."""
    rest = np.array([m.rest_density for m in materials], np.float64)
    mu = np.array([m.viscosity for m in materials], np.float64)
    pair = np.array([[pair_viscosity(a, b) for b in mu] for a in mu], np.float64).reshape(len(mu), len(mu))
    return rest, mu, pair
