"""The still-pool measure (demo/still_water.py) reads what it says it reads."""
import numpy as np
import pytest

from demo.still_water import average, measure, pool
from systems.core.components import Pressure, Velocity


@pytest.fixture
def lattice_pool():
    return pool("pbf", spacing=0.05)


def test_exact_hydrostatic_pressure_reads_zero_error_and_unit_bands(lattice_pool):
    sim = lattice_pool
    surface = sim.positions[:, 1].max() + 0.5 * sim.spacing
    exact = sim.rest_density * 9.81 * (surface - sim.positions[:, 1])
    sim.component(Pressure).data[:sim.count] = exact
    m = measure(sim)
    assert m["error_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["error_with_floor_pct"] == pytest.approx(0.0, abs=1e-9)
    assert [ratio for _, _, ratio in m["bands"]] == pytest.approx([1.0] * len(m["bands"]))
    assert len(m["bands"]) == round(0.5 / sim.spacing)
    assert m["sunk"] == pytest.approx(0.0, abs=1e-12)
    assert m["speed_max"] == 0.0


def test_a_ten_percent_overpressure_reads_ten_percent_of_depth_over_height(lattice_pool):
    sim = lattice_pool
    surface = sim.positions[:, 1].max() + 0.5 * sim.spacing
    depth = surface - sim.positions[:, 1]
    sim.component(Pressure).data[:sim.count] = 1.1 * sim.rest_density * 9.81 * depth
    sim.component(Velocity).data[:sim.count, 0] = 0.002
    m = measure(sim)
    lo, hi = sim.domain
    middle = np.abs(sim.positions[:, 0] - 0.5 * hi[0]) <= 0.2 * hi[0]
    assert m["error_with_floor_pct"] == pytest.approx(10.0 * np.median(depth[middle]) / surface)
    assert [ratio for _, _, ratio in m["bands"]] == pytest.approx([1.1] * len(m["bands"]))
    assert m["speed_p99"] == pytest.approx(0.002) and m["speed_max"] == pytest.approx(0.002)


def test_the_mean_of_a_ringing_pool_tells_its_phase_from_a_lasting_error(lattice_pool):
    """Readings at 1.1 and 0.9 × ρ0 g d average to unit bands (the phase of a ring), while
    their errors, alike in size, average to that size (a lasting error stays)."""
    sim = lattice_pool
    surface = sim.positions[:, 1].max() + 0.5 * sim.spacing
    exact = sim.rest_density * 9.81 * (surface - sim.positions[:, 1])
    readings = []
    for factor in (1.1, 0.9):
        sim.component(Pressure).data[:sim.count] = factor * exact
        readings.append(measure(sim))
    mean = average(readings)
    assert [ratio for _, _, ratio in mean["bands"]] == pytest.approx([1.0] * len(mean["bands"]))
    assert mean["error_pct"] == pytest.approx(readings[0]["error_pct"])   # |±10 %| alike
    assert average(readings[:1])["bands"] == readings[0]["bands"]
