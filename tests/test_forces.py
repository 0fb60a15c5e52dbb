"""PressureForce and ViscosityForce: momentum conservation in free space, the right direction,
and hydrostatic pressure in a still pool."""
import numpy as np
import pytest

from engine import Simulation, materials, scenes
from systems.core.components import Acceleration


def free_blob(dim, rng, gamma="linear"):
    """A jittered, compressed blob with random velocities, far from every wall."""
    box = (2.0,) * dim
    sim = Simulation(dim=dim, domain=box, spacing=0.05, state_equation=gamma,
                     artificial_viscosity=0.1,
                     material=materials.FluidMaterial("syrup", 1000.0, viscosity=5.0), solver="wcsph")
    pos = 0.7 + rng.uniform(0, 0.6, (300 if dim == 2 else 600, dim))
    sim.add_particles(pos, rng.normal(0, 1.0, pos.shape))
    sim.tick("neighbour_grid")
    sim.tick("density")
    return sim


def total_force(sim, systems):
    acc = sim.component(Acceleration)
    acc.data[:] = 0.0
    for name in systems:
        sim.tick(name)
    a = acc.data[:sim.count]
    m = sim.masses[:, None]
    return (m * a).sum(0), np.abs(m * a).sum()


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("systems", [("pressure_force",), ("viscosity_force",),
                                     ("pressure_force", "viscosity_force")])
def test_forces_conserve_momentum_in_free_space(dim, systems, rng):
    sim = free_blob(dim, rng)
    net, scale = total_force(sim, systems)
    assert scale > 0
    assert np.all(np.abs(net) < 1e-12 * scale)


def test_tait_pressure_force_conserves_momentum_too(rng):
    sim = free_blob(2, rng, gamma="tait")
    net, scale = total_force(sim, ("pressure_force",))
    assert np.all(np.abs(net) < 1e-12 * scale)


def test_pressure_pushes_a_compressed_pair_apart():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, gravity=(0.0, 0.0),
                     artificial_viscosity=0.0, solver="wcsph")
    sim.add_particles([[0.5, 0.5], [0.52, 0.5]] + [[0.5 + 0.01 * k, 0.51] for k in range(3)])
    sim.tick("neighbour_grid")
    sim.tick("density")
    sim.tick("pressure_force")
    acc = sim.component(Acceleration).data[:sim.count]
    x = sim.positions[:, 0]
    assert acc[np.argmin(x), 0] < 0 < acc[np.argmax(x), 0]


def test_viscosity_slows_relative_motion():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, gravity=(0.0, 0.0),
                     material=materials.FluidMaterial("oil", 900.0, viscosity=1.0), solver="wcsph")
    sim.add_particles([[0.5, 0.5], [0.5, 0.55]], [[1.0, 0.0], [-1.0, 0.0]])
    sim.tick("neighbour_grid")
    sim.tick("density")
    sim.tick("viscosity_force")
    acc = sim.component(Acceleration).data[:2]
    v = sim.velocities
    assert np.all(acc[:, 0] * v[:, 0] < 0)


def test_tait_state_equation_pressure_is_tait():
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, state_equation="tait",
                     sound_speed=20.0, solver="wcsph")
    sim.add_block((0.3, 0.3), (0.7, 0.7))
    sim.tick("neighbour_grid")
    sim.tick("density")
    sim.tick("pressure_force")
    rho, p = sim.densities, sim.pressures
    B = 1000.0 * 20.0 ** 2 / 7.0
    np.testing.assert_allclose(p, np.maximum(B * ((rho / 1000.0) ** 7 - 1.0), 0.0), rtol=1e-9)


def test_still_pool_settles_to_hydrostatic_pressure():
    """p ≈ ρ0 g depth within 5 %, time-averaged over a second after 2 s of settling, over the
    middle 60 % of the depth: the top rows are under-dense (kernel deficit at the free surface)
    and the layer next to the floor reads high (the Akinci wall force; see README, limits)."""
    depth = 1.0
    sim = scenes.pool_at_rest(width=1.0, depth=depth, spacing=0.05, solver="wcsph")
    for _ in range(120):
        sim.step(1 / 60)
    bands = [(0.2, 0.4), (0.4, 0.6), (0.6, 0.8)]
    sums = np.zeros(len(bands))
    for _ in range(60):
        sim.step(1 / 60)
        d = depth - sim.positions[:, 1]
        p = sim.pressures
        for k, (a, b) in enumerate(bands):
            inside = (d > a) & (d < b)
            sums[k] += p[inside].mean() / (1000.0 * 9.81 * d[inside].mean())
    ratios = sums / 60
    np.testing.assert_allclose(ratios, 1.0, atol=0.05)
