"""``python -m demo.bench --lists``: what neighbour lists that last (``list_skin``,
systems/neighbour_grid.py) save, per solver and scene.

For each case the same scene is built once per skin (0, lists built every substep, then each
skin asked for) in one process and the simulations are stepped alternately, frame by frame,
so the machine's drift between runs falls on all alike. Printed for each: ms and ns per
particle per substep (the whole substep, every system), substeps a frame, and how many
substeps built the lists and how many reused them.
"""
import time

from engine import scenes
from systems.core.components import ListSkin

# (scene, solver, frames, dim): the stirred game pool and the dam break, each solver at its
# defaults, and WCSPH's pool in 3D
CASES = (("pool", "wcsph", 20, 2), ("dam_break", "wcsph", 15, 2), ("pool", "wcsph", 6, 3),
         ("pool", "dfsph", 60, 2), ("dam_break", "dfsph", 40, 2), ("pool", "pbf", 120, 2))


def run(particles=5000, skins=(0.0, 0.1, 0.2, 0.3), cases=CASES, warm=5, out=print):
    rows = []
    for scene, solver, frames, dim in cases:
        sims = [scenes.build(scene, particles=particles, solver=solver, dim=dim, list_skin=s)
                for s in skins]
        seconds = [0.0] * len(sims)
        substeps = [0] * len(sims)
        for k in range(warm + frames):
            for i, sim in enumerate(sims):
                t0 = time.perf_counter()
                info = sim.step(1 / 60)
                if k >= warm:
                    seconds[i] += time.perf_counter() - t0
                    substeps[i] += info.substeps
        for skin, sim, s, m in zip(skins, sims, seconds, substeps):
            lists = sim.components_of(ListSkin)
            rows.append(dict(scene=scene, solver=solver, dim=dim, particles=sim.count, skin=skin,
                             ms_per_substep=1e3 * s / m, ns_per_particle=1e9 * s / m / sim.count,
                             substeps_per_frame=m / frames,
                             builds=lists.builds if lists else None,
                             reuses=lists.reuses if lists else None))
            sim.close()
        if out is not None:
            print_rows(rows[-len(skins):], out)
    return rows


def print_rows(rows, out=print):
    first = rows[0]
    out(f"{first['scene']} {first['solver']} {first['dim']}D, {first['particles']} particles "
        f"({first['substeps_per_frame']:.1f} substeps a frame), the skins alternated in one process:")
    base = first["ns_per_particle"]
    for r in rows:
        lists = ("lists built every substep" if r["builds"] is None
                 else f"built {r['builds']}, reused {r['reuses']}")
        out(f"   skin {r['skin']:.2f} h  {r['ms_per_substep']:7.3f} ms/substep  "
            f"{r['ns_per_particle']:6.0f} ns/particle  ×{r['ns_per_particle'] / base:5.2f}  {lists}")
