"""The layout keeps the architecture visible: layers import one way, no cycles."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("swarm", "transport", "scenarios", "tools")

#: The one import against the layers: ``import swarm`` gives the Python API, which lives
#: in ``tools.runs.api``; ``swarm/__init__.py`` imports it lazily, inside its PEP 562
#: ``__getattr__``, so nothing above ``swarm`` is imported by ``import swarm`` itself.
LAZY_UPWARD = {("swarm", "tools"), ("swarm", "tools.runs"), ("swarm", "tools.runs.api")}
#: And the same for the PettingZoo environment: ``swarm.env`` reaches its implementation,
#: ``scenarios.learning_env``, lazily (it resolves scenario names).
LAZY_UPWARD |= {("swarm.env", "scenarios"), ("swarm.env", "scenarios.learning_env"),
                ("swarm.env.swarm_v0", "scenarios.learning_env")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _graph() -> dict[str, set[str]]:
    """Every project module -> the project modules it imports (anywhere in the file); a
    fresh copy of one parse of the tree (each test reads it; parsing is about a second)."""
    return {m: set(d) for m, d in _parsed_graph().items()}


@functools.cache
def _parsed_graph() -> dict[str, frozenset[str]]:
    mods = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    pkg = pkg[: len(pkg) - node.level + 1]
                    base = ".".join([*pkg, base] if base else pkg)
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                # the deepest project module named by the import
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name and (name, t) not in LAZY_UPWARD:
                    graph[name].add(t)
    return {m: frozenset(d) for m, d in graph.items()}


def test_the_only_upward_import_is_swarms_lazy_api() -> None:
    tree = ast.parse((ROOT / "swarm" / "__init__.py").read_text())
    top_level = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    # at module level only __future__ and typing: nothing of the project
    assert all(isinstance(n, ast.ImportFrom) and n.module in ("__future__", "typing")
               for n in top_level)
    getattr_fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef)
                      and n.name == "__getattr__")
    inner = [n for n in ast.walk(getattr_fn) if isinstance(n, ast.ImportFrom)]
    assert [(n.module, [a.name for a in n.names]) for n in inner if n.module == "tools.runs"] == [
        ("tools.runs", ["api"])]


def test_import_swarm_imports_nothing_above_it() -> None:
    import subprocess
    import sys

    code = ("import sys, swarm, swarm.agent.algorithm, swarm.env, swarm.env.swarm_v0; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('tools', 'scenarios', 'transport')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.strip()
    assert out == "[]"


def _ancestors(mod: str) -> set[str]:
    parts = mod.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


def test_no_import_cycle_among_project_modules() -> None:
    graph = _graph()
    # importing a.b.c also runs a/__init__ and a.b/__init__; a package may import its own
    # submodules without that being a cycle through its parent
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if n in _ancestors(m):
                continue
            if state.get(n) == 1:
                cycle = [*stack[stack.index(n):], n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_transport_imports_nothing_of_the_swarm_scenarios_or_tools() -> None:
    for mod, deps in _graph().items():
        if mod.split(".")[0] == "transport":
            bad = {d for d in deps if d.split(".")[0] != "transport"}
            assert not bad, f"{mod} imports {sorted(bad)}"


def test_layers_import_one_way() -> None:
    order = {"transport": 0, "swarm": 1, "scenarios": 2, "tools": 3}
    for mod, deps in _graph().items():
        for d in deps:
            assert order[d.split(".")[0]] <= order[mod.split(".")[0]], f"{mod} imports {d}"


def test_only_the_zenoh_transport_imports_zenoh() -> None:
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
                if any(n == "zenoh" or n.startswith("zenoh.") for n in names):
                    assert path.relative_to(ROOT).as_posix() == "transport/zenoh_transport.py", path


def test_algorithms_and_the_agent_side_import_neither_world_runtime_nor_transport() -> None:
    forbidden = ("swarm.world", "swarm.runtime", "swarm.radio", "swarm.simulation", "transport",
                 "scenarios", "tools")
    for mod, deps in _graph().items():
        if mod.startswith(("swarm.algorithms", "swarm.agent")):
            bad = {d for d in deps if d.startswith(forbidden)}
            assert not bad, f"{mod} imports {sorted(bad)}"


def test_offline_analysis_is_imported_by_nothing_below_tools() -> None:
    # the bound and the exact search read the world's setup with full knowledge: the
    # swarm, its runtimes and the scenario layer never lean on them
    for mod, deps in _graph().items():
        if mod.split(".")[0] in ("transport", "swarm", "scenarios") and not mod.startswith(
                "swarm.analysis"):
            bad = {d for d in deps if d.startswith("swarm.analysis")}
            assert not bad, f"{mod} imports {sorted(bad)}"


def test_infrastructure_imports_nothing_of_ours() -> None:
    for mod, deps in _graph().items():
        if mod.startswith("swarm.infra"):
            bad = {d for d in deps if not d.startswith("swarm.infra") and d != "swarm"}
            assert not bad, f"{mod} imports {sorted(bad)}"
