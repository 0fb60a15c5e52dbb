"""The README's and docs/*.md's examples run as written.

- Every fenced ```python block runs in a fresh subprocess (the block written to a file) from the
  repository root, with SDL_VIDEODRIVER=dummy. A block whose first line is ``# fragment``
  needs a game around it (its own ``screen``, ``running``, ``draw`` ...): it is only parsed.
- The shell commands of README.md (```bash / ```sh / ```shell blocks and 4-space indented
  blocks, one command a line, a trailing ``# comment`` dropped) are matched against ``ALLOWED``,
  the quick ones; those run (the demo and the bench capped to a few frames and particles, their
  output redirected to a temporary folder) or, for the set-up and test commands, are checked
  without being run. Any other command is not run. Every ``ALLOWED`` command must appear in
  README.md, so a README whose commands change fails here until this list follows.

Each block or command is its own test, named ``FILE:LINE``.
"""
import ast
import os
import pathlib
import re
import shlex
import subprocess
import sys
import tomllib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TIMEOUT = 600
FRAMES_CAP = 3
PARTICLES_CAP = 1000
SHELL_LANGS = {"bash", "sh", "shell", "console"}

# the quick commands, as README.md writes them; "check": present, never run; "run": run capped.
# The runner also knows --particles, --record, --out and [optional] parts, for a bench or a
# recording command added here later.
ALLOWED = {
    'python -m pip install -e ".[bench]" && python -m demo': "check",
    'python -m pip install -e ".[test]" && python -m pytest': "check",
    "python -m demo --headless --scene dam_break --frames 120 --screenshot out.png": "run",
    "python -m demo --headless --scene dam_break --dim 3 --frames 60 --screenshot out.png": "run",
    "python -m demo.bench --particles 2000 --frames 10": "run",
}
TEST_COMMAND = "python -m pytest"   # what .ci/run runs


def docs():
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def blocks(path):
    """[(kind, line, text)]: kind is a fenced block's language (lower case, '' if none) or
    'indented'; line the 1-based line of the block's first line of code."""
    lines = path.read_text(encoding="utf-8").splitlines()
    found, k = [], 0
    while k < len(lines):
        fence = re.match(r"^ {0,3}(`{3,}|~{3,})\s*([^\s`{]*)", lines[k])
        if fence:
            mark, lang = fence.group(1), fence.group(2).lower()
            first = k + 2                    # 1-based line of the code after the fence
            body, k = [], k + 1
            while k < len(lines) and not re.match(rf"^ {{0,3}}{mark[0]}{{{len(mark)},}}\s*$", lines[k]):
                body.append(lines[k])
                k += 1
            found.append((lang, first, "\n".join(body)))
            k += 1
            continue
        if lines[k].startswith("    ") and lines[k].strip() and (k == 0 or not lines[k - 1].strip()):
            start, body = k, []
            while k < len(lines) and (lines[k].startswith("    ") or not lines[k].strip()):
                body.append(lines[k][4:])
                k += 1
            found.append(("indented", start + 1, "\n".join(body).rstrip("\n")))
            continue
        k += 1
    return found


def python_blocks():
    cases = []
    for path in docs():
        for lang, line, text in blocks(path):
            if lang in ("python", "py", "python3"):
                name = f"{path.relative_to(ROOT).as_posix()}:{line}"
                cases.append(pytest.param(text, id=name))
    return cases


def readme_commands():
    """[(line, command)] of README.md's shell blocks, a trailing comment dropped."""
    found = []
    for lang, line, text in blocks(ROOT / "README.md"):
        if lang not in SHELL_LANGS and lang != "indented":
            continue
        for offset, raw in enumerate(text.splitlines()):
            command = re.sub(r"\s+#\s.*$", "", raw.strip())
            command = re.sub(r"^\$\s+", "", command)
            if command and not command.startswith("#"):
                found.append((line + offset, command))
    return found


def run_env():
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    env.pop("PYTHONPATH", None)
    return env


def _result(done, what):
    assert done.returncode == 0, (f"{what} exited {done.returncode}\n--- stdout\n{done.stdout[-4000:]}"
                                  f"\n--- stderr\n{done.stderr[-4000:]}")


@pytest.mark.parametrize("code", python_blocks())
def test_python_block(code, tmp_path):
    if code.splitlines() and code.splitlines()[0].strip() == "# fragment":
        ast.parse(code)            # a fragment needs a game around it: it must still parse
        return
    # a file, not python -c: numba's cache=True needs a source file to key its cache on
    script = tmp_path / "block.py"
    script.write_text(code, encoding="utf-8")
    env = dict(run_env(), PYTHONPATH=str(ROOT))        # imports come from the repository root
    done = subprocess.run([sys.executable, script], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT)
    _result(done, "the block")


def test_readme_has_the_allowed_commands():
    commands = {command for _, command in readme_commands()}
    missing = [command for command in ALLOWED if command not in commands]
    assert not missing, ("README.md no longer has these commands of tests/test_readme.py's ALLOWED; "
                         f"update the list: {missing}")


def _extras():
    with open(ROOT / "pyproject.toml", "rb") as f:
        return set(tomllib.load(f)["project"]["optional-dependencies"])


def _check(command):
    """A set-up or test command: checked, never run."""
    for part in (p.strip() for p in command.split("&&")):
        argv = shlex.split(part)
        if argv[:4] == ["python", "-m", "pip", "install"]:
            for spec in argv[4:]:
                extras = re.fullmatch(r"\.\[([\w,-]+)\]", spec)
                if extras:
                    unknown = set(extras.group(1).split(",")) - _extras()
                    assert not unknown, f"{part}: pyproject.toml has no extra {sorted(unknown)}"
            assert "-e" in argv and "." in " ".join(argv[4:]), part
        elif part == TEST_COMMAND:
            ci = (ROOT / ".ci" / "run").read_text()
            assert TEST_COMMAND in ci, f".ci/run does not run the README's {TEST_COMMAND!r}"
        else:
            assert argv[:3] == ["python", "-m", "demo"], f"not a known set-up command: {part}"


def _capped(command, out):
    """The command's argv with --frames and --particles capped, the [optional] parts left out
    and every output path (--screenshot, --record, --out) moved into ``out``; and the outputs
    to look for."""
    argv = shlex.split(re.sub(r"\s*\[[^\]]*\]", "", command))
    argv[0] = sys.executable
    outputs = []
    for k, arg in enumerate(argv[:-1]):
        if arg == "--frames":
            argv[k + 1] = str(min(int(argv[k + 1]), FRAMES_CAP))
        elif arg == "--particles":
            argv[k + 1] = str(min(int(argv[k + 1]), PARTICLES_CAP))
        elif arg in ("--screenshot", "--record", "--out"):
            target = out / pathlib.PurePath(argv[k + 1]).name
            argv[k + 1] = str(target) + ("/" if argv[k + 1].endswith("/") else "")
            outputs.append(target)
    return argv, outputs


def _commands():
    cases = []
    for line, command in readme_commands():
        if command in ALLOWED:
            cases.append(pytest.param(command, id=f"README.md:{line}"))
    return cases


@pytest.mark.parametrize("command", _commands())
def test_readme_command(command, tmp_path):
    if ALLOWED[command] == "check":
        _check(command)
        return
    argv, outputs = _capped(command, tmp_path)
    done = subprocess.run(argv, cwd=ROOT, env=run_env(), capture_output=True, text=True,
                          timeout=TIMEOUT)
    _result(done, " ".join(argv))
    for target in outputs:
        assert target.exists() and (target.is_file() or any(target.iterdir())), \
            f"{command}: wrote nothing to {target}"
