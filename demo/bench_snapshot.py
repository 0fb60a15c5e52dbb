"""What snapshots cost: ``sim.snapshot()``, ``sim.restore(snap)``, ``sim.save(path)`` and
``Simulation.load(path)`` on the game pool (``engine.scenes.pool``: the fast preset, float32,
stirred by its sweep), in milliseconds and bytes, at 20,000 and 100,000 particles.

``run(counts=(20000, 100000))`` builds each pool, steps it a few frames (so the solver's
scratch, the neighbour lists and the sweep's stirrer exist, as in a game), then times each
operation ``repeats`` times and prints the median, with the snapshot's bytes (its arrays) and
the file's. A restore writes into the arrays already there (no allocation when the capacity
is unchanged); a load builds a new simulation from the file's settings first, so it also
pays for a constructor and the file's checks (engine.snapshot_files). Returns the rows.
"""
import pathlib
import statistics
import tempfile
import time

from engine import Simulation, scenes


def _median_ms(action, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        action()
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def measure(particles: int, frames: int = 5, repeats: int = 5) -> dict:
    """One row: {particles, snapshot_ms, restore_ms, save_ms, load_ms, snapshot_bytes,
    file_bytes} for the pool of about ``particles``."""
    sim = scenes.build("pool", particles=particles, preset="fast")
    for _ in range(frames):
        sim.step()
    snap = sim.snapshot()
    loaded: list[Simulation] = []
    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / "pool.npz"
        row = {"particles": sim.count,
               "snapshot_ms": _median_ms(sim.snapshot, repeats),
               "restore_ms": _median_ms(lambda: sim.restore(snap), repeats),
               "save_ms": _median_ms(lambda: sim.save(path), repeats),
               "load_ms": _median_ms(lambda: loaded.append(Simulation.load(path)), repeats),
               "snapshot_bytes": snap.nbytes,
               "file_bytes": path.stat().st_size}
    for other in loaded:
        other.close()
    sim.close()
    return row


def run(counts=(20000, 100000), frames: int = 5, repeats: int = 5, out=print) -> list[dict]:
    """Measure one row per particle count (see the module docstring), each printed through
    ``out`` as it comes (None: print nothing)."""
    say = out or (lambda *_: None)
    say("snapshots of the pool (fast preset, float32, stirred), median of "
        f"{repeats}: ms and bytes")
    say(f"{'particles':>10} {'snapshot':>10} {'restore':>10} {'save':>10} {'load':>10} "
        f"{'snapshot MB':>12} {'file MB':>9}")
    rows = []
    for n in counts:
        r = measure(n, frames, repeats)
        rows.append(r)
        say(f"{r['particles']:>10} {r['snapshot_ms']:>8.1f}ms {r['restore_ms']:>8.1f}ms "
            f"{r['save_ms']:>8.1f}ms {r['load_ms']:>8.1f}ms {r['snapshot_bytes'] / 1e6:>12.2f} "
            f"{r['file_bytes'] / 1e6:>9.2f}")
    return rows


if __name__ == "__main__":
    run()
