"""The house rules, checked on the source: imports go one way, no cycles, no oversized files.

Layers, bottom to top: ``systems.core`` (data and maths every system uses) ← the systems
(``systems.*``) ← the assembly (``engine``: simulation, schedule, presets, scenes, embedding,
measures) ← ``demo``. Every import counts, at module level or inside a function: a project
module never imports one of a higher layer, and no chain of imports comes back to where it
started.
"""
import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("systems", "engine", "demo")
LINE_LIMIT = 400
# a solver kept whole where a split would cut one algorithm in two (DEVELOPERS' ~450 lines)
SOLVER_FILES = {"systems/dfsph.py", "systems/pbf.py"}
SOLVER_LIMIT = 450


def module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules():
    """{module name: path} of every .py file in the project's packages."""
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    return {module_name(p): p for p in files}


def layer(module):
    top = module.split(".")[0]
    if module == "systems" or module == "systems.core" or module.startswith("systems.core."):
        return 0
    return {"systems": 1, "engine": 2, "demo": 3}[top]


def imports_of(name, path, modules):
    """The project modules ``name`` imports, anywhere in its source (module level and inside
    functions), each as (module, line)."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            targets = []
            for alias in node.names:
                sub = f"{stem}.{alias.name}"
                targets.append(sub if sub in modules else stem)
        else:
            continue
        for target in targets:
            while target and target not in modules:       # "import a.b.c" names a.b.c's module
                target = target.rpartition(".")[0]
            if target and target.split(".")[0] in PACKAGES:
                found.append((target, node.lineno))
    return found


def graph():
    modules = project_modules()
    return modules, {name: imports_of(name, path, modules) for name, path in modules.items()}


def parents(module):
    parts = module.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def test_no_module_imports_a_higher_layer():
    modules, edges = graph()
    upward = []
    for name, targets in edges.items():
        for target, line in targets:
            # importing a.b.c runs a and a.b first: their layers count too
            for reached in [target, *parents(target)]:
                if layer(reached) > layer(name):
                    upward.append(f"{modules[name].relative_to(ROOT)}:{line} imports {reached} "
                                  f"(layer {layer(reached)} above {layer(name)})")
    assert not upward, "\n".join(upward)


def test_the_import_graph_has_no_cycle():
    modules, edges = graph()
    state = {}      # 1 on the current path, 2 done
    cycles = []

    def visit(name, path):
        state[name] = 1
        for target, _ in edges[name]:
            if target == name:
                continue
            if state.get(target) == 1:
                cycles.append(" → ".join(path[path.index(target):] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[name] = 2

    for name in sorted(edges):
        if name not in state:
            visit(name, [name])
    assert not cycles, "\n".join(cycles)


def test_the_layer_rules_catch_an_upward_import_and_a_cycle(tmp_path, monkeypatch):
    """The checks above fail on a planted violation (so they are not vacuous)."""
    for pkg, files in {"systems": {"__init__.py": "", "core/__init__.py": "",
                                   "core/kernels.py": "import engine.simulation\n"},
                       "engine": {"__init__.py": "", "simulation.py": "from . import scenes\n",
                                  "scenes.py": "def f():\n    from .simulation import x\n"},
                       "demo": {"__init__.py": ""}}.items():
        for rel, text in files.items():
            (tmp_path / pkg / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / pkg / rel).write_text(text)
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    with pytest.raises(AssertionError, match="systems/core/kernels.py:1 imports engine"):
        test_no_module_imports_a_higher_layer()
    with pytest.raises(AssertionError, match="engine.scenes → engine.simulation → engine.scenes"
                                             "|engine.simulation → engine.scenes → engine.simulation"):
        test_the_import_graph_has_no_cycle()


def test_no_file_is_over_the_line_limit():
    files = [p for d in (*PACKAGES, "tests") for p in sorted((ROOT / d).rglob("*.py"))]
    over = []
    for path in files:
        rel = path.relative_to(ROOT).as_posix()
        limit = SOLVER_LIMIT if rel in SOLVER_FILES else LINE_LIMIT
        lines = len(path.read_text().splitlines())
        if lines > limit:
            over.append(f"{rel}: {lines} lines (limit {limit})")
    assert not over, "\n".join(over)
