"""Integrate (symplectic Euler with gravity) and Collision (walls with restitution and friction)."""
import numpy as np
import pytest

from engine import Simulation
from systems.core.components import Acceleration


def lone_particle(pos, vel, **options):
    sim = Simulation(dim=2, domain=(1.0, 1.0), spacing=0.05, **options)
    sim.add_particles([pos], [vel])
    return sim


def test_symplectic_euler_kicks_then_drifts():
    sim = lone_particle((0.5, 0.5), (1.0, 2.0), gravity=(0.0, -10.0), solver="wcsph")
    sim.component(Acceleration).data[0] = (3.0, 0.0)
    sim.tick("integrate", 0.01)
    np.testing.assert_allclose(sim.velocities[0], [1.03, 1.9])
    np.testing.assert_allclose(sim.positions[0], [0.5 + 0.01 * 1.03, 0.5 + 0.01 * 1.9])
    assert np.all(sim.component(Acceleration).data[0] == 0.0)   # consumed


def test_free_fall_follows_gravity():
    sim = lone_particle((0.5, 0.9), (0.0, 0.0), solver="wcsph")
    while sim.time < 0.2 - 1e-12:
        sim.step(1 / 60)
    assert sim.velocities[0, 1] == pytest.approx(-9.81 * sim.time, rel=1e-9)


@pytest.mark.parametrize("restitution", [0.0, 0.5, 1.0])
def test_wall_reflects_the_normal_velocity_with_restitution(restitution):
    sim = lone_particle((0.99, 0.5), (2.0, 0.0), gravity=(0.0, 0.0), restitution=restitution, solver="wcsph")
    sim.tick("integrate", 0.1)      # now beyond the right wall
    assert sim.positions[0, 0] > 1.0
    sim.tick("collision")
    assert sim.positions[0, 0] == 1.0
    assert sim.velocities[0, 0] == pytest.approx(-restitution * 2.0)


def test_wall_friction_slows_tangential_motion_but_never_reverses_it():
    sim = lone_particle((0.5, 0.01), (3.0, -1.0), gravity=(0.0, 0.0), friction=0.5, solver="wcsph")
    sim.tick("integrate", 0.1)
    sim.tick("collision")
    assert sim.positions[0, 1] == 0.0
    assert sim.velocities[0, 0] == pytest.approx(3.0 - 0.5 * 1.0)
    sim = lone_particle((0.5, 0.01), (0.1, -1.0), gravity=(0.0, 0.0), friction=0.5, solver="wcsph")
    sim.tick("integrate", 0.1)
    sim.tick("collision")
    assert sim.velocities[0, 0] == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_no_particle_leaves_the_box_even_at_absurd_speed(dim, rng):
    box = (1.0,) * dim
    sim = Simulation(dim=dim, domain=box, spacing=0.05, restitution=1.0, solver="wcsph")
    sim.add_particles(rng.uniform(0.2, 0.8, (50, dim)), rng.normal(0, 1e4, (50, dim)))
    sim.tick("integrate", 1.0)
    sim.tick("collision")
    p = sim.positions
    assert np.all((p >= 0.0) & (p <= 1.0))
