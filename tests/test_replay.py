"""Replay (engine/replay.py): a recorded input log played back gives the recorded state bit for
bit — stirring, impulses, blasts, effects and fluid added mid-run, from a saved file and in a
fresh process at another thread count; what cannot be recorded is refused, not dropped."""
import os
import subprocess
import sys

import numpy as np
import pytest

from engine import Box, Circle, Simulation, SnapshotError
from engine.replay import RECORDED, InputLog, Player, replay, state_digest


def played(sim, frames=24):
    """A run with every kind of recorded input, some frames paused."""
    for k in range(frames):
        if k == 2:
            sim.stir((0.3, 0.3), (1.0, 0.5), radius=0.15)
        if 2 < k < 10:
            sim.stir((0.3 + 0.02 * k, 0.3), (1.2, 0.0), radius=0.15)
        if k == 10:
            sim.stop_stirring()
        if k == 12:
            sim.apply_impulse(Box((0.0, 0.0), (0.3, 0.2)), (0.5, 0.8))
            sim.blast((0.4, 0.1), 0.2, 1.5)
        if k == 14:
            sim.add_block((0.7, 0.6), (0.85, 0.75))
            sim.set_gravity((0.5, -9.81))
        if k == 16:
            sim.apply_impulse(Circle((0.5, 0.2), 0.2), (-0.4, 0.0))
        sim.step(0.0 if k == 5 else 1 / 60)
    return sim


def pool(solver="pbf"):
    sim = Simulation(domain=(1.0, 1.0), spacing=0.04, solver=solver)
    sim.add_block((0.0, 0.0), (0.6, 0.4))
    return sim


def state(sim):
    return [sim.positions, sim.velocities, sim.ids, sim.densities, sim.time]


def same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(state(a), state(b)))


@pytest.mark.parametrize("solver", ["pbf", "dfsph"])
def test_a_replay_ends_bit_for_bit_where_the_recording_did(solver):
    sim = pool(solver)
    sim.step(1 / 60)
    log = sim.record_inputs()
    played(sim)
    assert sim.stop_recording() is log and sim._recording is None
    names = {name for name, *_ in log.calls}
    assert {"step", "stir", "stop_stirring", "apply_impulse", "blast", "add_block",
            "set_gravity"} <= names <= set(RECORDED)
    assert log.frames == 24
    again = replay(log, Simulation)
    assert same(again, sim) and state_digest(again) == state_digest(sim)
    # and it did depend on the inputs: without them the state differs
    assert not same(replay(InputLog(log.start, [c for c in log.calls if c[0] == "step"]),
                           Simulation), sim)


def test_a_replay_can_stop_at_a_frame_and_play_frame_by_frame():
    sim = pool()
    log = sim.record_inputs()
    checkpoints = []
    for _ in range(6):
        sim.step(1 / 60)
        checkpoints.append(state_digest(sim))
    player = Player(log, Simulation)
    for digest in checkpoints:
        assert player.frame() and state_digest(player.sim) == digest
    assert not player.frame()
    assert state_digest(replay(log, Simulation, frames=3)) == checkpoints[2]


def test_a_saved_log_replays_in_a_fresh_process_at_one_thread(tmp_path):
    sim = pool()
    log = sim.record_inputs()
    played(sim, frames=18)
    path = tmp_path / "run.npz"
    log.save(path)
    loaded = InputLog.load(path)
    assert loaded.calls == log.calls and same(replay(loaded, Simulation), sim)
    code = ("import sys; from engine import Simulation; from engine.replay import InputLog, "
            "replay, state_digest; print(state_digest(replay(InputLog.load(sys.argv[1]), "
            "Simulation)))")
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code, str(path)], env=env, check=True,
                         capture_output=True, text=True).stdout.split()[-1]
    assert out == state_digest(sim)


def test_what_cannot_be_recorded_is_refused_and_a_bad_log_raises(tmp_path):
    sim = pool()
    sim.record_inputs()
    sim.add_effect("stir", position=(0.3, 0.3), radius=0.1)   # a positional name, keywords
    with pytest.raises(TypeError, match="cannot be recorded"):
        sim.add_effect("stir", position=(0.3, 0.3), velocity=object())
    # a refused call did not run either: the recording and the state still agree
    sim.step(1 / 60)
    log = sim.stop_recording()
    assert same(replay(log, Simulation), sim)
    # bad inputs raise as without a recording, and are not logged
    sim.record_inputs()
    with pytest.raises(ValueError, match="frame_dt"):
        sim.step(-1.0)
    assert sim.stop_recording().calls == []
    path = tmp_path / "bad.npz"
    log.save(path)
    data = dict(np.load(path, allow_pickle=False))
    data["extra.inputs"] = np.frombuffer(b'{"version": 1, "calls": [["exec", [], {}]]}', np.uint8)
    np.savez(path, **data)
    with pytest.raises(SnapshotError, match="inputs"):
        InputLog.load(path)


def test_recording_costs_a_frame_nothing_it_does_not_hold():
    a, b = pool(), pool()
    b.record_inputs()
    for _ in range(5):
        a.step(1 / 60)
        b.step(1 / 60)
    assert same(a, b)


def test_bodies_added_pushed_and_removed_replay_bit_for_bit():
    sim = pool("dfsph")
    log = sim.record_inputs()
    crate = sim.add_body("box", size=(0.24, 0.12), density=500.0, position=(0.3, 0.6))
    ball = sim.add_body("circle", radius=0.08, density=700.0, position=(0.7, 0.7))
    for k in range(12):
        if k == 3:
            crate.apply_impulse((2.0, 1.0), point=crate.position + (0.05, 0.0))
            ball.velocity = (-1.0, 0.0)
        if k == 5:
            crate.apply_force((0.0, 30.0))
            ball.angular_velocity = 3.0
        if k == 8:
            sim.remove_body(ball)
        sim.step(1 / 60)
    sim.stop_recording()
    assert {"add_body", "drive_body", "remove_body"} <= {name for name, *_ in log.calls}
    again = replay(log, Simulation)
    assert same(again, sim) and len(again.bodies) == 1
    assert np.array_equal(again.bodies[0].position, crate.position)
    assert again.bodies[0].angle == crate.angle
