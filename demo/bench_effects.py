"""``python -m demo.bench --effects``: what each effect costs.

A base scene — a tank of water, 2D, the ``balanced`` preset, no effects at all — is timed,
then the same scene with one effect added at a time. Each row, over the timed frames: the
median ms per 1/60 s frame, its difference to the base's median, the median ms per frame spent
in the effect's own systems (both medians: the machine is shared and a mean takes in every
stall), and the mean substeps per frame (an effect can change the step: explicit viscosity's
limit, a fast jet's CFL). Substeps are what the difference mostly is, so they are printed
beside it.
"""
import statistics
import time

from engine import Simulation
from systems.registry import EFFECTS, REGISTRY


def cases(width, height, s):
    """(label, effect name, parameters) for a tank width × height filled to a third, spacing s."""
    return [
        ("(base: no effects)", None, {}),
        ("viscosity (water, explicit)", "viscosity", {}),
        ("stir (a hand held in the water)", "stir", dict(position=(0.5 * width, 0.15 * height),
                                                         velocity=(1.0, 0.0), radius=0.1 * width)),
        ("gravity (turning 0.3 rad/s)", "gravity", dict(turn=0.3)),
        ("emitter (nozzle, 3 m/s)", "emitter", dict(position=(0.1 * width, 0.6 * height),
                                                    direction=(1.0, 0.3), speed=3.0, width=4 * s)),
        ("drain (a box in a corner)", "drain", dict(lo=(0.9 * width, 0.0), hi=(width, 0.1 * height))),
        ("obstacle (a rock on the floor)", "obstacle", dict(shape="circle", centre=(0.5 * width, 0.0),
                                                            radius=0.25 * height)),
        ("surface tension (water's σ)", "surface_tension", dict(sigma=0.0728)),
        ("sleep (settles, then sleeps)", "sleep", {}),
    ]


def time_scene(particles, frames, effect, params, solver_preset="balanced"):
    width, height = 4.0, 1.5
    fill = height / 3.0
    s = (width * fill / particles) ** 0.5
    sim = Simulation(dim=2, domain=(width, height), spacing=s, preset=solver_preset,
                     viscosity=effect == "viscosity")
    sim.add_block((0.0, 0.0), (width, fill), hydrostatic=True)
    if effect not in (None, "viscosity"):
        sim.add_effect(effect, **params)
    for _ in range(10):                       # compile / settle
        sim.step(1 / 60)
    frame_ms, own_ms, substeps = [], [], 0
    systems = _own_systems(effect)
    for _ in range(frames):
        t0 = time.perf_counter()
        info = sim.step(1 / 60)
        frame_ms.append(1e3 * (time.perf_counter() - t0))
        substeps += info.substeps
        own_ms.append(sum(ms for name, ms in sim.timings.items() if name in systems))
    return dict(ms=statistics.median(frame_ms), own=statistics.median(own_ms),
                substeps=substeps / frames, particles=sim.count)


def _own_systems(effect):
    if effect is None:
        return set()
    if effect == "viscosity":
        return {"viscosity_force", "viscosity_implicit"}
    cls = EFFECTS[effect]
    return {name for name, c in REGISTRY.items() if c is cls} | ({"stir"} if effect == "stir" else set())


def effects_table(particles=5000, frames=60):
    rows = []
    base = None
    for label, effect, params in cases(4.0, 1.5, (4.0 * 0.5 / particles) ** 0.5):
        r = time_scene(particles, frames, effect, params)
        base = r["ms"] if base is None else base
        rows.append(dict(effect=label, **r, delta=r["ms"] - base))
    return rows


def coupling_rows(particles=20000, frames=120, bodies=10, repeats=3):
    """The game pool (demo.bench_targets.game_frames, fast preset, rendered) without and with
    ``bodies`` floating crates, alternating ``repeats`` times (the machine drifts between
    runs): each figure the median over the repeats of each run's median."""
    from demo.bench_targets import game_frames
    runs = {0: [], bodies: []}
    for _ in range(repeats):
        for n in runs:
            runs[n].append(game_frames(particles, frames, bodies=n))
    return [dict(bodies=n, repeats=repeats, **{k: statistics.median(r[k] for r in rs)
                                               for k in rs[0]}) for n, rs in runs.items()]


def print_coupling(rows):
    base, with_bodies = rows
    print(f"\nfloating bodies in the stirred {base['particles']}-particle game pool (fast "
          f"preset, rendered 1280x720), {base['frames']:.0f} frames, the two alternated "
          f"{base['repeats']} times: medians")
    print("| bodies | sim ms | render ms | frame ms | substeps | Δ frame |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        delta = 100.0 * (r["frame_ms"] / base["frame_ms"] - 1.0)
        print(f"| {r['bodies']} | {r['sim_ms']:.1f} | {r['render_ms']:.1f} | {r['frame_ms']:.1f} "
              f"| {r['substeps_per_frame']:.2f} | {delta:+.1f} % |")


def print_table(rows, particles, frames):
    print(f"effects on a 2D tank of ~{particles} particles (balanced preset), "
          f"{frames} frames of 1/60 s: medians over the frames, substeps a mean")
    print("| effect | ms per frame (median) | Δ vs base (ms, medians) | ms per frame in its systems "
          "(median) | substeps per frame (mean) | particles |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['effect']} | {r['ms']:.2f} | {r['delta']:+.2f} | {r['own']:.2f} | "
              f"{r['substeps']:.1f} | {r['particles']} |")
