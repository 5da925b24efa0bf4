"""The import graph of the packages: no cycle, and the layers' arrows point one way.

The layers: ``experiments`` -> ``envs`` -> (nothing of ours) and ``experiments`` ->
``mcelmap``; ``mcelmap`` imports neither ``envs`` nor ``experiments``.  The graph is read from
the sources with :mod:`ast`: every ``import`` and ``from ... import`` statement, at module
level or inside a function or class, and every ``importlib.import_module("...")`` of a
constant name.  An edge goes to the module named: ``from envs.skills import press`` is an edge
to ``envs.skills.press`` when that is a module, else to ``envs.skills`` (a package's
``__init__`` that Python runs first is not an edge: that is how ``dm_control.suite``'s
``__init__`` imports its domains while they import ``suite.base``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mcelmap", "envs", "experiments")
#: Package -> the packages of ours it must not import.
FORBIDDEN = {"mcelmap": ("envs", "experiments"), "envs": ("experiments",)}


#: Compiled modules (Cython sources, built extensions): leaves of the graph.
COMPILED = ("*.pyx", "*.so", "*.pyd")


def module_files(root: Path = ROOT, packages=PACKAGES) -> dict[str, Path | None]:
    """Module name -> source file, for every module of ``packages`` under ``root`` (None for
    a compiled one, ``mcelmap._banded``)."""
    found: dict[str, Path | None] = {}
    for package in packages:
        for pattern in COMPILED:
            for path in (root / package).rglob(pattern):
                parent = path.parent.relative_to(root).parts
                found.setdefault(".".join([*parent, path.name.split(".")[0]]), None)
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = path
    return found


def _known(name: str, modules) -> str | None:
    """The longest prefix of the dotted ``name`` that is one of ``modules``."""
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in modules:
            return candidate
    return None


def imports_of(module: str, path: Path, modules) -> set[str]:
    """The modules of ``modules`` that ``module`` (source ``path``) imports."""
    is_package = path.name == "__init__.py"
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, *([node.module] if node.module else [])])
            else:
                base = node.module or ""
            for alias in node.names:
                full = f"{base}.{alias.name}"
                names.append(full if full in modules else base)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names = [node.args[0].value]
        for name in names:
            target = _known(name, modules)
            if target is not None and target != module:
                found.add(target)
    return found


def import_graph(root: Path = ROOT, packages=PACKAGES) -> dict[str, set[str]]:
    """Module -> the modules of ``packages`` it imports."""
    modules = module_files(root, packages)
    return {
        name: imports_of(name, path, modules) if path else set() for name, path in modules.items()
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) per strongly connected component that has one."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan's algorithm
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                components.append(component)

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return [_cycle_in(sorted(c), graph) for c in components]


def _cycle_in(component: list[str], graph) -> list[str]:
    """A cycle through the first module of a strongly connected component."""
    members, start = set(component), component[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:  # breadth first: a shortest cycle back to start
        nxt_frontier = []
        for node in frontier:
            for nxt in sorted(graph[node] & members):
                if nxt == start:
                    return [*paths[node], start]
                if nxt not in paths:
                    paths[nxt] = [*paths[node], nxt]
                    nxt_frontier.append(nxt)
        frontier = nxt_frontier
    raise AssertionError(f"no cycle through {start}")


def _text(found: list[list[str]]) -> str:
    return "\n".join(" -> ".join(cycle) for cycle in found)


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_the_graph_sees_every_kind_of_import(tmp_path):
    pkg = tmp_path / "envs"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from envs.a import x\n")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text(
        "import importlib\nimport envs.sub\nfrom .. import a\n"
        "def g():\n    importlib.import_module('envs')\n"
    )
    found = import_graph(tmp_path, ("envs",))
    assert found == {
        "envs": {"envs.a"},
        "envs.a": {"envs.sub.b"},
        "envs.sub": set(),
        "envs.sub.b": {"envs", "envs.sub", "envs.a"},
    }
    assert _text(cycles(found)) == "envs -> envs.a -> envs.sub.b -> envs"


def test_the_graph_has_the_registry_edges(graph):
    assert {"envs.skills.press", "envs.skills.base", "envs.task"} <= graph["envs.skills"]
    assert "envs.skills" in graph["envs.episode"]
    assert "envs.skills" not in graph["envs.task"]


def test_the_layers_arrows_point_one_way(graph):
    wrong = [
        f"{module} imports {target}"
        for module, targets in graph.items()
        for target in sorted(targets)
        if target.split(".")[0] in FORBIDDEN.get(module.split(".")[0], ())
    ]
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle(graph):
    found = cycles(graph)
    assert not found, f"import cycles:\n{_text(found)}"
