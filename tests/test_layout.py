"""The layout keeps the architecture visible: layers import one way, no cycles."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("swarm", "transport", "scenarios", "tools")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _graph() -> dict[str, set[str]]:
    """Every project module -> the project modules it imports (anywhere in the file)."""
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
                if t and t != name:
                    graph[name].add(t)
    return graph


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
