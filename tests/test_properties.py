"""Property tests (hypothesis): random scenes within the documented parameter ranges stay
finite and inside their domain, for every solver, dimension and precision, and bad input is
refused without changing anything."""
import math

import esper
import numpy as np
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from engine import Simulation
from systems.core.materials import FluidMaterial
from engine.schedule import SOLVERS

# compiled kernels are cached, but the first examples still compile: no per-example deadline
PROPERTY = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow], derandomize=True)


@st.composite
def scenes(draw):
    dim = draw(st.sampled_from([2, 3]))
    spacing = draw(st.floats(0.05, 0.1))
    box = [draw(st.floats(12 * spacing, 24 * spacing)) for _ in range(dim)]
    if dim == 3:
        box[2] = draw(st.floats(4 * spacing, 6 * spacing))
    lo = [draw(st.floats(-0.2, 0.5)) * b for b in box]
    hi = [a + draw(st.floats(3 * spacing, 0.8 * b)) for a, b in zip(lo, box)]
    return dict(
        dim=dim, domain=tuple(box), spacing=spacing,
        solver=draw(st.sampled_from(sorted(SOLVERS))),
        dtype=draw(st.sampled_from(["float32", "float64"])),
        mu=draw(st.sampled_from([0.0, 1e-3, 1.0, 1e4])),
        lo=lo, hi=hi,
        velocity=[draw(st.floats(-5.0, 5.0)) for _ in range(dim)],
        frame_dt=draw(st.sampled_from([1 / 240, 1 / 60, 1 / 30, 0.25])),
        restitution=draw(st.floats(0.0, 1.0)))


@PROPERTY
@given(scenes())
def test_random_scenes_stay_finite_and_inside(scene):
    sim = Simulation(dim=scene["dim"], domain=scene["domain"], spacing=scene["spacing"],
                     solver=scene["solver"], dtype=scene["dtype"],
                     restitution=scene["restitution"],
                     material=FluidMaterial("fluid", 1000.0, scene["mu"]))
    try:
        sim.add_block(scene["lo"], scene["hi"], velocity=scene["velocity"])
    except ValueError as error:           # wholly outside or thinner than a spacing: refused
        assert "outside" in str(error) or "thinner" in str(error)
        return
    count = sim.count
    lo, hi = sim.domain
    for _ in range(8):
        sim.step(scene["frame_dt"])
        pos = sim.positions
        assert np.all(np.isfinite(pos)) and np.all(np.isfinite(sim.velocities))
        assert np.all(pos >= lo) and np.all(pos <= hi)
        assert sim.count == count


def small_pool():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, solver="pbf")
    sim.add_block((0.0, 0.0), (0.4, 0.4))
    return sim


def state(sim):
    """Everything a refused call could have touched: the particles, the clock, the frame time
    carried over, the stirrer, and esper's worlds (a refused Simulation must leave none)."""
    return (sim.positions.tobytes(), sim.velocities.tobytes(), sim.time, sim.processor.carried,
            sim.last_step, sim.stirrer, esper.current_world, sorted(esper.list_worlds()))


@PROPERTY
@given(st.one_of(st.just(math.nan), st.just(math.inf), st.floats(-1e3, 0.0)),
       st.sampled_from(["spacing", "h", "max_dt", "frame_dt", "radius", "strength"]))
def test_non_positive_or_non_finite_sizes_are_refused_and_leave_the_simulation_as_it_was(value, name):
    """A bad size given to a new Simulation (spacing, h, max_dt), to a frame (frame_dt) or to
    the stirrer (radius, strength) raises an error that names it; the simulation already
    there is as it was — nothing carried into its next frame, no stirrer, no world added or
    switched to — and its next frame is bit for bit that of a twin that never saw the call."""
    assume(not (name == "frame_dt" and value == 0.0))      # a paused frame: test_worlds.py
    sim, twin = small_pool(), small_pool()
    for s in (sim, twin):
        s.step(1 / 60)
    before = state(sim)
    try:
        if name == "frame_dt":
            sim.step(value)
        elif name in ("radius", "strength"):
            sim.stir((0.2, 0.2), **{name: value})
        else:
            Simulation(domain=(1.0, 1.0), **{"spacing": 0.05, name: value})
    except (ValueError, TypeError) as error:
        assert name in str(error)
    else:
        raise AssertionError(f"{name}={value} was accepted")
    assert state(sim) == before
    for s in (sim, twin):
        s.step(1 / 60)
    assert sim.positions.tobytes() == twin.positions.tobytes() and sim.time == twin.time
    for s in (sim, twin):
        s.close()
