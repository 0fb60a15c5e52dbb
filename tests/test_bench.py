"""The benchmarks' plumbing, cheaply: the probes load under names of their own, --help lists
every mode, the drop-period helpers measure what they say, the runtime reports what is in
force, and wall seconds per simulated second count slow motion."""
import json
import math
import subprocess
import sys
import types

import numpy as np
import pytest

from demo import bench, bench_drops, bench_peers, probes
from engine import runtime


def test_each_probe_file_gets_its_own_module_name_and_loads_once(tmp_path):
    a, b = tmp_path / "limit_probe.py", tmp_path / "other" / "limit_probe.py"
    c = tmp_path / "cached_pass_probe.py"
    b.parent.mkdir()
    for path, value in ((a, 1), (b, 2), (c, 3)):
        path.write_text(f"VALUE = {value}\n")
    saved = {k: sys.modules.get(k) for k in ("limit_probe", "cached_pass_probe")}
    try:
        for k in saved:
            sys.modules.pop(k, None)
        first, second, cached = probes.load_probe(a), probes.load_probe(b), probes.load_probe(c)
        assert (first.VALUE, second.VALUE, cached.VALUE) == (1, 2, 3)
        assert first.__name__ == "limit_probe" and cached.__name__ == "cached_pass_probe"
        assert second.__name__.startswith("limit_probe_") and second.__name__ != first.__name__
        assert sys.modules[second.__name__] is second
        assert probes.load_probe(a) is first and probes.load_probe(b) is second
        assert probes.load_probe(tmp_path / "missing.py") is None and probes.load_probe("") is None
    finally:
        for k, module in saved.items():
            if module is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = module
        for k in [k for k, m in sys.modules.items() if k.startswith("limit_probe_")]:
            del sys.modules[k]
    assert probes.module_name("x/my-probe.v2.py") == "my_probe_v2"
    assert probes.module_name("2x.py") == "probe_2x"


def test_help_lists_every_mode():
    done = subprocess.run([sys.executable, "-m", "demo.bench", "--help"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    for flag in ("--scene", "--wait-policy", "--render", "--targets", "--quick", "--effects",
                 "--drops", "--rows", "--json", "--pair-passes", "--pbf-iterations", "--lists"):
        assert flag in done.stdout, flag


def test_the_pair_pass_and_pbf_iteration_benchmarks_run_and_report_every_pass():
    from demo import bench_passes
    summary = bench_passes.run(particles=400, seconds=0.02, runs=1, out=lambda line: None)
    kept, computed = summary["with pair data"], summary["without"]
    assert set(kept["passes"]) == {"factors + pair data", "divergence error pass",
                                   "divergence correction pass", "density error pass",
                                   "density correction pass"}
    assert kept["substeps"] == computed["substeps"] > 0
    assert all(ns > 0 for ns in kept["passes"].values())
    (row,) = bench_passes.pbf_iterations(300, frames=40, settings=((3, 0.8),),
                                         out=lambda line: None)
    assert (row["iterations"], row["chebyshev"]) == (3, 0.8) and row["compression_pct"] >= 0


def test_a_dfsph_run_reports_each_pass_and_its_ratio_to_the_cached_pass_probe():
    done = subprocess.run([sys.executable, "-m", "demo.bench", "--scene", "dam_break",
                           "--solver", "dfsph", "--particles", "400", "--frames", "2", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    r = json.loads(done.stdout.strip().splitlines()[-1])
    passes = r["solver_passes"]
    assert passes["dfsph: factors + pair data"]["passes_per_substep"] == 1.0
    # each solve: one error pass more than correction passes (the last one ends it)
    for solve in ("divergence", "density"):
        errors = passes[f"dfsph: {solve} error pass"]["passes_per_substep"]
        assert errors == pytest.approx(passes[f"dfsph: {solve} correction pass"]
                                       ["passes_per_substep"] + 1.0)
    assert r["substeps_per_sim_s"] > 0
    if r["cached_pass_probe"] is not None:          # where ../shared/tools has it
        assert set(r["ratio_to_cached_probe"]) == {name for name in passes if "pass" in name
                                                   and "factors" not in name}


def test_a_pass_over_pair_data_is_set_beside_the_cached_pass_probe_where_it_ran():
    from demo.bench_targets import pass_table
    probe = {"grid": 50.0, "density": 36.0, "force": 68.0}
    solver = {"pbf: position corrections": ("cached", 28.0), "pbf: λ": ("force", 90.0)}
    rows = {name: (kind, ratio) for name, _, kind, _, ratio in pass_table({}, solver, probe)}
    assert rows["pbf: position corrections"] == ("force", pytest.approx(28.0 / 68.0))
    rows = pass_table({}, solver, dict(probe, cached=12.0))
    assert rows[0][2:] == ("cached", 12.0, pytest.approx(28.0 / 12.0))


def test_the_lists_benchmark_alternates_the_skins_and_counts_builds_and_reuses():
    from demo import bench_lists
    lines = []
    rows = bench_lists.run(300, skins=(0.0, 0.2), cases=(("dam_break", "wcsph", 2, 2),),
                           warm=1, out=lines.append)
    plain, lasting = rows
    assert plain["builds"] is None and plain["skin"] == 0.0
    assert lasting["builds"] >= 1 and lasting["reuses"] > lasting["builds"]
    assert plain["substeps_per_frame"] == lasting["substeps_per_frame"] > 0
    assert "reused" in lines[-1] and "built every substep" in lines[-2]


def test_lamb_periods_and_the_measured_period_of_a_sine():
    assert bench_drops.lamb_period(10.0, 0.1, 2) == pytest.approx(
        2 * math.pi * math.sqrt(1000 * 0.1 ** 3 / (6 * 10.0)))
    assert bench_drops.lamb_period(10.0, 0.1, 3) == pytest.approx(
        2 * math.pi * math.sqrt(1000 * 0.1 ** 3 / (8 * 10.0)))
    t = np.arange(0, 2.4, 1 / 60)                   # three whole periods of 0.8 s
    assert bench_drops.measured_period(t, 3 + np.cos(2 * math.pi * t / 0.8)) == pytest.approx(
        0.8, rel=1e-3)
    with pytest.raises(ValueError, match="crossed"):
        bench_drops.measured_period(t, t)
    disc = bench_drops.lattice_ball(0.1, 0.01, 2)
    assert len(disc) == 315 and np.allclose(disc.mean(0), 0.5, atol=1e-3)
    assert bench_drops.parse_rows("1-3,11") == [1, 2, 3, 11]
    assert bench_drops.parse_rows(None) == list(range(1, len(bench_drops.ROWS) + 1))
    with pytest.raises(ValueError, match="rows"):
        bench_drops.parse_rows(str(len(bench_drops.ROWS) + 1))


def test_the_runtime_reports_the_layer_and_policy_in_force():
    report = runtime.threading_report()
    assert report["threading_layer"] in ("omp", "tbb", "workqueue")
    assert report["wait_policy_requested"] in runtime.WAIT_POLICIES
    if report["threading_layer"] == "omp" and runtime.openmp_settings():
        assert report["wait_policy_in_force"] in runtime.WAIT_POLICIES
    else:
        assert report["wait_policy_in_force"] is None


def test_wall_seconds_per_simulated_second_count_every_frame_in_slow_motion(monkeypatch):
    """Half the asked-for time simulated each frame: wall / simulated is twice wall / asked."""
    class Slow:
        count, timings, components = 100, {"density": 1.0}, ()    # no solver pass records

        def step(self, dt):
            return types.SimpleNamespace(substeps=2, simulated=dt / 2)
    import engine.scenes
    monkeypatch.setattr(engine.scenes, "build", lambda *a, **k: Slow())
    monkeypatch.setattr(bench, "warm_up", lambda dim, solver: 0.0)
    clock = iter(np.arange(0.0, 100.0, 0.01))
    monkeypatch.setattr(bench.time, "perf_counter", lambda: float(next(clock)))
    args = bench.parse_args(["--frames", "6", "--probe", ""])
    r = bench.run(args)
    assert r["simulated_s"] == pytest.approx(6 / 120)
    assert r["wall_s_per_sim_s"] == pytest.approx(6 * 0.01 / (6 / 120))


def test_the_peer_scene_is_flots_dam_break_and_its_tank_is_closed_and_wound_outwards():
    """SPlisHSPlasH fills the inside of an inverted volume map: a tank whose faces point in
    turns the walls inside out (a first version of this box ran 6x slower, the water in them)."""
    config = bench_peers.SCENE["Configuration"]
    assert config["sim2D"] and config["DFSPH"]["maxError"] == 0.1
    block = bench_peers.SCENE["FluidBlocks"][0]
    diameter = 2 * config["particleRadius"]
    columns = [math.floor((hi - lo) / diameter + 1e-9) for lo, hi in
               zip(block["start"][:2], block["end"][:2])]
    assert columns == [101, 201]        # [start, end) holds 100 × 200 particles a diameter apart
    lines = bench_peers.UNIT_BOX.splitlines()
    v = np.array([[float(t) for t in line.split()[1:]] for line in lines if line[0] == "v"])
    faces = [[int(t) - 1 for t in line.split()[1:]] for line in lines if line[0] == "f"]
    volume = sum(np.dot(v[a], np.cross(v[b], v[c])) for a, b, c in faces) / 6.0
    assert volume == pytest.approx(1.0)             # closed, every face's normal outwards
    edges = [tuple(sorted((f[k], f[(k + 1) % 3]))) for f in faces for k in range(3)]
    assert all(edges.count(e) == 2 for e in edges)


def test_the_peer_benchmark_says_how_to_install_splishsplash_when_it_is_missing(monkeypatch):
    monkeypatch.setattr(bench_peers, "available", lambda: False)
    with pytest.raises(SystemExit, match="pip install pysplishsplash"):
        bench_peers.run(rounds=1)


def test_compile_times_count_a_kernel_and_its_helper_apart_and_its_passes():
    import numba
    from numba.core import event

    from demo.bench_compile import CompileTimes

    @numba.njit
    def helper(x):
        return x + 1.0

    @numba.njit
    def kernel(x):
        return helper(x) * 2.0

    times = CompileTimes()
    with event.install_listener("numba:compile", times):
        assert kernel(1.0) == 4.0
    names = {name.rsplit(".", 1)[-1]: name for name in times.own}
    assert set(names) == {"kernel", "helper"}
    k, h = names["kernel"], names["helper"]
    # the helper compiles inside the kernel: the kernel's total holds it, its own time does not
    assert times.total[k] >= times.own[k] + times.own[h] - 1e-9
    assert times.own[h] == times.total[h] > 0.0
    assert [d.py_func.__name__ for d in times.top] == ["kernel"]
    passes = times.passes()
    assert "nopython_type_inference" in passes
    assert sum(passes.values()) <= times.total[k] + 1e-6
