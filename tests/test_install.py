"""A regular install works, not only the editable one: the wheel is built from a copy of the
source, installed into a fresh virtual environment, and every named scene and one frame of the
headless demo run from there.

The venv sees the system site-packages (numpy, numba, esper, pygame are not downloaded again)
and the wheel goes in with ``--no-deps``. The project's own editable install lives in those
system site-packages too, so everything runs from a temporary folder outside the repository and
the test asserts that ``engine``, ``systems`` and ``demo`` are imported from the venv. The numba
cache is a fresh temporary folder: nothing compiled from the source tree serves the wheel.
Most of the time is numba compiling the demo's kernels (cold cache, about 30 s here).
"""
import os
import pathlib
import shutil
import subprocess
import sys
import textwrap
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TIMEOUT = 600
IGNORED = ("__pycache__", "*.pyc", ".git", "build", "dist", "*.egg-info", ".venv", ".pytest_cache",
           ".ruff_cache", ".mypy_cache", ".hypothesis", ".benchmarks", "out", "frames", "bench_out",
           "accuracy", "*.gif", "*.mp4", "*.nbi", "*.nbc")


def _copy_source(dst):
    """The files a fresh clone (plus untracked, not ignored files) would have, copied to ``dst``:
    a build in the working tree would leave build/ behind, and a stale build/lib can put files
    into the wheel that the source no longer has."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", "-co", "--exclude-standard"], cwd=ROOT,
                                capture_output=True, check=True, timeout=60).stdout
        files = [f for f in listed.decode().split("\0") if f and (ROOT / f).is_file()]
    except (OSError, subprocess.SubprocessError):
        shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(*IGNORED))
        return
    for name in files:
        target = dst / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)


def _run(args, cwd, env, what):
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 0, (f"{what} failed ({done.returncode}): {' '.join(map(str, args))}\n"
                                  f"--- stdout\n{done.stdout[-4000:]}\n--- stderr\n{done.stderr[-4000:]}")
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv python, environment, a working folder outside the repo, the wheel's path)."""
    base = tmp_path_factory.mktemp("install")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env.update(NUMBA_CACHE_DIR=str(base / "numba_cache"), SDL_VIDEODRIVER="dummy",
               SDL_AUDIODRIVER="dummy", PIP_NO_INPUT="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    work = base / "work"
    work.mkdir()
    src = base / "src"
    src.mkdir()
    _copy_source(src)

    wheels = base / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", wheels, src], work, env,
         "building the wheel")
    (wheel,) = wheels.glob("flot-*.whl")

    venv = base / "venv"
    try:   # pip comes from the system site-packages, so the venv needs none of its own
        subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip",
                        venv], check=True, capture_output=True, timeout=TIMEOUT)
    except (OSError, subprocess.SubprocessError) as error:
        pytest.skip(f"cannot create a virtual environment: {error}")
    python = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    # --ignore-installed: the editable flot of the same version in the system site-packages
    # would otherwise count as already installed
    _run([python, "-m", "pip", "install", "-q", "--no-deps", "--ignore-installed", wheel], work, env,
         "installing the wheel")
    return python, env, work, wheel, venv


def test_wheel_contents(installed):
    _, _, _, wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {p.relative_to(ROOT).as_posix()
                for pkg in ("engine", "systems", "demo") for p in (ROOT / pkg).rglob("*")
                if p.is_file() and (p.suffix in (".py", ".toml") or p.name == "py.typed")
                and "__pycache__" not in p.parts}
    missing = sorted(expected - names)
    assert not missing, f"the wheel leaves out {missing}"
    assert not [n for n in names if n.startswith("tests/")], "the wheel ships the tests"


def test_every_scene_builds_from_the_installed_wheel(installed):
    python, env, work, _, venv = installed
    script = textwrap.dedent("""
        import pathlib, sys
        import demo, engine, systems, systems.core
        from engine import scenes
        venv = pathlib.Path(sys.argv[1]).resolve()
        for mod in (engine, systems, systems.core, demo):
            where = pathlib.Path(mod.__file__).resolve()
            assert venv in where.parents, f"{mod.__name__} imported from {where}, not the venv"
        assert (pathlib.Path(engine.__file__).parent / "py.typed").is_file()
        names = scenes.names()
        assert "fountain" in names and "dam_break" in names, names
        for name in names:
            try:           # small, so that building is quick; a scene too small to build
                sim = scenes.build(name, particles=300)     # (an obstacle thinner than h)
            except ValueError:                              # is built at its own size
                sim = scenes.build(name)
            assert len(sim.positions) > 0, name
            print(name, len(sim.positions))
    """)
    done = _run([python, "-c", script, venv], work, env, "building the scenes from the wheel")
    built = [line.split()[0] for line in done.stdout.splitlines()]
    assert "fountain" in built and "wave_maker" in built, done.stdout


def test_headless_demo_runs_from_the_installed_wheel(installed):
    python, env, work, _, venv = installed
    shot = work / "x.png"
    done = _run([python, "-m", "demo", "--headless", "--scene", "dam_break", "--frames", "1",
                 "--particles", "500", "--size", "320x180", "--screenshot", shot], work, env,
                "the headless demo")
    assert shot.is_file() and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", done.stdout
