"""Print the state digests of a fixed set of scenes, to compare two commits bit for bit.

Every solver in float64 and float32, several materials, each effect, 2D and 3D: each case is
built through the public API only (``engine.Simulation``, ``engine.scenes``,
``Simulation.add_effect``), stepped a few 1/60 s frames, and reduced to a sha256 prefix of its
particle state (positions, velocities, densities, pressures, ids) and its clock. A refactor
that must not change behaviour shows the same lines before and after::

    git worktree add /tmp/base <base-commit>
    python tests/state_digests.py --repo /tmp/base > before.txt
    python tests/state_digests.py > after.txt
    diff before.txt after.txt && echo unchanged

Run both on the same machine: numba compiles for the host CPU, so another CPU may round
differently. ``--repo`` imports the project from that checkout instead of this one; each run
uses a numba cache of its own, so one commit's compiled kernels never serve the other's.
"""
import argparse
import hashlib
import os
import pathlib
import sys
import tempfile

FRAMES = 3
FRAME_DT = 1.0 / 60.0


def cases():
    """{name: a function building the case's Simulation}: small, so all run in about a minute."""
    from engine import Simulation, scenes

    def dam(solver, dtype="float64", dim=2):
        if dim == 2:
            return scenes.dam_break(spacing=0.1, solver=solver, dtype=dtype)
        return scenes.dam_break(dim=3, spacing=0.1, solver=solver, dtype=dtype,
                                column_width=0.5, column_height=0.8, tank_width=1.2,
                                tank_height=1.0, tank_depth=0.5, column_depth=0.5)

    def blob_3d_surface_tension():
        sim = Simulation(dim=3, domain=(0.8, 0.8, 0.8), spacing=0.05, solver="dfsph",
                         gravity=(0.0, 0.0, 0.0))
        sim.add_block((0.25, 0.25, 0.25), (0.55, 0.55, 0.55))
        sim.add_effect("surface_tension", sigma=5.0)
        return sim

    def stirred(solver):
        sim = scenes.pool_at_rest(width=1.0, depth=0.4, spacing=0.05, solver=solver)
        sim.add_effect("stir", position=(0.5, 0.3), velocity=(1.5, 0.0), radius=0.2)
        return sim

    def sweep():
        sim = scenes.pool_at_rest(width=1.0, depth=0.4, spacing=0.05, solver="pbf")
        sim.add_effect("sweep", points=[(0.2, 0.3), (0.8, 0.3)], speed=2.0, radius=0.2)
        return sim

    def implicit_viscosity(dim):
        domain = (1.0, 0.8) if dim == 2 else (0.6, 0.6, 0.4)
        hi = (0.4, 0.5) if dim == 2 else (0.3, 0.4, 0.2)
        sim = Simulation(dim=dim, domain=domain, spacing=0.05, solver="dfsph", material="honey",
                         viscosity=False)
        sim.add_block((0.0,) * dim, hi)
        sim.add_effect("viscosity", solver="implicit")
        return sim

    out = {}
    for solver in ("wcsph", "dfsph", "pbf"):
        for dtype in ("float64", "float32"):
            out[f"dam_break-{solver}-{dtype}"] = lambda s=solver, d=dtype: dam(s, d)
        out[f"dam_break-3d-{solver}"] = lambda s=solver: dam(s, dim=3)
        out[f"stir-{solver}"] = lambda s=solver: stirred(s)
    out["dam_break-3d-dfsph-float32"] = lambda: dam("dfsph", "float32", dim=3)
    out["sweep-pbf"] = sweep
    out["implicit-viscosity-2d"] = lambda: implicit_viscosity(2)
    out["implicit-viscosity-3d"] = lambda: implicit_viscosity(3)
    out["surface-tension-3d"] = blob_3d_surface_tension
    scene_spacing = {"drop": 0.04, "fountain": 0.08, "honey": 0.06, "honey_water": 0.06,
                     "obstacles": 0.06, "tilt": 0.08, "wave_maker": 0.08}
    for name, spacing in scene_spacing.items():
        out[f"scene-{name}"] = lambda n=name, s=spacing: scenes.build(n, spacing=s)
    out["scene-fountain-float32"] = lambda: scenes.build("fountain", spacing=0.08, dtype="float32")
    out["scene-honey_water-wcsph"] = lambda: scenes.build("honey_water", spacing=0.06,
                                                           solver="wcsph", preset=None)
    out["pool-game-fast"] = lambda: scenes.pool(particles=2000, preset="fast")
    # the fast preset where its substeps shorten (the pool keeps 2 a frame)
    out["dam_break-fast"] = lambda: scenes.dam_break(spacing=0.05, preset="fast")
    return out


def digest(sim):
    """sha256 prefix of the particle state and the simulated time."""
    import numpy as np
    h = hashlib.sha256()
    for a in (sim.positions, sim.velocities, sim.densities, sim.pressures, sim.ids):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(np.float64(sim.time).tobytes())
    return h.hexdigest()[:16]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo", type=pathlib.Path, default=pathlib.Path(__file__).parents[1],
                        help="the checkout to import the project from (default: this one)")
    parser.add_argument("-k", default="", help="only the cases whose name contains this")
    args = parser.parse_args(argv)
    os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="flot-digests-"))
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    sys.path.insert(0, str(args.repo.resolve()))
    import engine
    print(f"# project imported from {pathlib.Path(engine.__file__).parents[1]}", file=sys.stderr)
    for name, make in cases().items():
        if args.k not in name:
            continue
        try:
            sim = make()
            for _ in range(FRAMES):
                sim.step(FRAME_DT)
            line = f"{name:32s} {sim.count:6d} {digest(sim)}"
        except Exception as exc:       # a case the checkout cannot build is a line, not a stop
            line = f"{name:32s} error {type(exc).__name__}: {exc}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
