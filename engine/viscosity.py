"""Which viscosity a body simulates: explicit (cheap, time-step limited) or implicit.

``Simulation(viscosity_solver=...)`` and the ``viscosity`` effect ask here. Explicit viscosity
(systems/viscosity_force.py) is stable for dt ≤ 0.125 h² ρ0/μ, a limit the substeps then obey
(``StepControl.viscous_dt``); implicit (systems/viscosity_implicit.py) has none.
"""
import math

import numpy as np

from .components import Viscosity


def viscosity_components(sim, choice):
    """[Viscosity] (explicit, with its time-step limit set) or [ImplicitViscosity, its warm
    start array] for ``sim``'s material, for ``choice`` "auto", "explicit" or "implicit"."""
    body = sim.material
    control = sim._control
    if solver_for(sim, choice) == "implicit":
        from systems.viscosity_implicit import ImplicitViscosity, ViscousCorrection
        control.viscous_dt = float("inf")
        return [ImplicitViscosity(body.viscosity),
                ViscousCorrection(np.zeros((sim._fluid.capacity, sim.dim), sim.dtype))]
    control.viscous_dt = 0.125 * sim.h ** 2 * body.rest_density / body.viscosity
    return [Viscosity(body.viscosity)]


def solver_for(sim, choice):
    """"explicit" or "implicit" for ``choice`` ("auto": explicit when its limit 0.125 h² ρ0/μ
    is at least an estimate of the substep the scene takes anyway — the CFL step at rest for
    the domain's height, or max_dt; the force limit and the flow's speed are left out, so
    explicit may still shorten some substeps, which stays stable)."""
    if choice != "auto":
        return choice
    body = sim.material
    c = sim._control
    lo, hi = sim.domain
    height = float(hi[1] - lo[1])
    signal = sim._sound_speed_given or sim._auto_sound_speed(height)
    if sim.solver != "wcsph" or body.stiffness is not None:
        signal = math.sqrt(body.stiffness) if sim.solver == "wcsph" else signal / 10.0
    usual = min(c.max_dt, c.cfl * sim.h / signal)
    return "explicit" if 0.125 * sim.h ** 2 * body.rest_density / body.viscosity >= usual else "implicit"
