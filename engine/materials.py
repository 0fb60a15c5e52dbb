"""Fluids by name. A material is its rest density and dynamic viscosity (SI units)."""
from dataclasses import dataclass
import math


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
                     "(or pass an engine.materials.FluidMaterial)")
