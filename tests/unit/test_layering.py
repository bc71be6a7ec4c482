"""Layering of the gaitflow packages, read from the source with ast (no imports are executed).

The arrows point down: studies -> engine (ocp, ioc) -> foundation (io, signal, model, muscles,
symbolic, kinematics and the top-level modules config, errors, stages, units). The checks:

- no package outside ``gaitflow.studies.<study>`` imports ``gaitflow.studies``;
- no study imports another study;
- no foundation package imports an engine package;
- the package-level import graph has no cycle (the failure names the cycle and the imports on it).

Every import counts: module level, inside functions and under ``if TYPE_CHECKING:``. The rule
scripts (workflow/scripts) are not library code and may import anything; they are not read.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = ROOT / "workflow" / "gaitflow"
TOP = "gaitflow"
STUDIES = "studies"
ENGINE = frozenset({"ocp", "ioc"})


@dataclass(frozen=True)
class Import:
    """One import statement of one module: ``importer`` (module) imports ``target`` (module)."""

    importer: str
    target: str
    path: str
    line: int


# ------------------------------------------------------------------------------------------------
# Reading the imports


def module_name(path: Path, root: Path) -> str:
    """Dotted module name of ``path`` in the package directory ``root`` (named ``root.name``)."""
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def read_imports(root: Path) -> tuple[set[str], list[Import]]:
    """All modules of the package directory ``root`` and every import of a module of that package
    (absolute and relative, at any depth of the syntax tree)."""
    files = sorted(root.rglob("*.py"))
    modules = {module_name(p, root) for p in files}
    imports: list[Import] = []
    for path in files:
        name = module_name(path, root)
        is_package = path.name == "__init__.py"
        rel = str(path.relative_to(root.parent))
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                # `from pkg import sub` imports the module pkg.sub when it is one
                targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem for a in node.names]
            for target in dict.fromkeys(targets):  # `from m import a, b` is one import of m
                if target == root.name or target.startswith(root.name + "."):
                    imports.append(Import(name, target, rel, node.lineno))
    return modules, imports


def package_of(module: str, modules: set[str]) -> str:
    """The layering unit of a module: ``studies.<study>`` for a study's modules, the subpackage
    (``io``, ``ocp``, ...) for the others, the module itself for top-level modules (``config``)
    and ``gaitflow`` for the package's ``__init__``."""
    parts = module.split(".")
    if len(parts) == 1:
        return parts[0]
    if parts[1] == STUDIES and len(parts) > 2:
        return f"{STUDIES}.{parts[2]}"
    return parts[1]


def package_graph(modules: set[str], imports: Iterable[Import]) -> dict[str, dict[str, list[Import]]]:
    """Package -> imported package -> the imports behind that edge (self-edges dropped)."""
    graph: dict[str, dict[str, list[Import]]] = {package_of(m, modules): {} for m in modules}
    for imp in imports:
        a, b = package_of(imp.importer, modules), package_of(imp.target, modules)
        if a != b:
            graph[a].setdefault(b, []).append(imp)
    return graph


# ------------------------------------------------------------------------------------------------
# The rules


def is_study(package: str) -> bool:
    return package.startswith(STUDIES + ".")


def is_foundation(package: str) -> bool:
    return package not in ENGINE and package != STUDIES and not is_study(package)


def find_cycles(graph: dict[str, Iterable[str]]) -> list[list[str]]:
    """One cycle (as a path a -> ... -> a) per strongly connected component with more than one
    package (Tarjan's algorithm, then a shortest cycle through the component's first package)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)

    cycles = []
    for component in sorted(components):
        members, start = set(component), component[0]
        # breadth-first search from start back to start inside the component
        parent: dict[str, str] = {}
        frontier, found = [start], None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph.get(v, ())):
                    if w == start:
                        found = v
                        break
                    if w in members and w not in parent:
                        parent[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [start]
        v = found
        while v != start:
            path.append(v)
            v = parent[v]
        cycles.append([start, *reversed(path[1:]), start])
    return cycles


def violations(graph: dict[str, dict[str, list[Import]]]) -> list[str]:
    """Every breach of the layering, one line each (empty when the layering holds)."""

    def where(a: str, b: str) -> str:
        return ", ".join(f"{i.path}:{i.line} imports {i.target}" for i in graph[a][b])

    out = []
    for a in sorted(graph):
        for b in sorted(graph[a]):
            if (b == STUDIES or is_study(b)) and not is_study(a):
                out.append(f"{a} (not a study) imports the study package {b}: {where(a, b)}")
            elif is_study(a) and is_study(b):
                out.append(f"study {a} imports another study {b}: {where(a, b)}")
            elif is_foundation(a) and b in ENGINE:
                out.append(f"foundation {a} imports the engine package {b}: {where(a, b)}")
    for cycle in find_cycles(graph):
        edges = "; ".join(f"[{a} -> {b}] {where(a, b)}" for a, b in zip(cycle, cycle[1:]))
        out.append(f"package cycle {' -> '.join(cycle)}: {edges}")
    return out


# ------------------------------------------------------------------------------------------------
# The test of the library


def test_library_layering() -> None:
    modules, imports = read_imports(LIBRARY)
    assert len(modules) > 50 and imports, "the library was not read"
    graph = package_graph(modules, imports)
    assert {"io", "model", "muscles", "ocp", "ioc"} <= set(graph)
    found = violations(graph)
    assert not found, "layering broken:\n" + "\n\n".join(found)


# ------------------------------------------------------------------------------------------------
# Self-tests of the checker (it must be able to fail)


def _graph(edges: dict[str, list[str]]) -> dict[str, dict[str, list[Import]]]:
    graph: dict[str, dict[str, list[Import]]] = {}
    for a, bs in edges.items():
        graph.setdefault(a, {})
        for b in bs:
            graph.setdefault(b, {})
            graph[a][b] = [Import(f"gaitflow.{a}.x", f"gaitflow.{b}.y", f"gaitflow/{a}/x.py", 1)]
    return graph


def test_checker_accepts_downward_arrows() -> None:
    graph = _graph({"studies.s1": ["ocp", "ioc", "io", "config"], "studies.s2": ["ocp"], "ocp": ["model", "io"],
                    "ioc": ["ocp"], "model": ["io", "errors"], "muscles": ["model"]})
    assert violations(graph) == []


@pytest.mark.parametrize(("edges", "expected"), [
    ({"ocp": ["studies.s1"]}, "ocp (not a study) imports the study package studies.s1"),
    ({"model": ["studies.s1"]}, "model (not a study) imports the study package studies.s1"),
    ({"config": ["studies"]}, "config (not a study) imports the study package studies"),
    ({"studies.s1": ["studies.s2"]}, "study studies.s1 imports another study studies.s2"),
    ({"muscles": ["ocp"]}, "foundation muscles imports the engine package ocp"),
    ({"model": ["muscles"], "muscles": ["model"]}, "package cycle model -> muscles -> model"),
    ({"ocp": ["ioc"], "ioc": ["kinematics"], "kinematics": ["ocp"]},
     "package cycle ioc -> kinematics -> ocp -> ioc"),
])
def test_checker_finds(edges: dict[str, list[str]], expected: str) -> None:
    found = violations(_graph(edges))
    assert any(line.startswith(expected) for line in found), found


def test_cycle_path_is_a_cycle_of_the_graph() -> None:
    edges = {"a": ["b"], "b": ["c", "d"], "c": ["a"], "d": ["e"], "e": ["d"], "f": ["a"]}
    cycles = find_cycles(edges)
    assert cycles == [["a", "b", "c", "a"], ["d", "e", "d"]]
    for cycle in cycles:
        assert all(b in edges[a] for a, b in zip(cycle, cycle[1:]))


def test_reader_sees_relative_and_function_level_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "gaitflow"
    files = {
        "__init__.py": "",
        "config.py": "import os\n",
        "io/__init__.py": "from .files import read\n",
        "io/files.py": "def read():\n    from gaitflow import config\n    return config\n",
        "model/__init__.py": "",
        "model/osim.py": "from ..io import files\nfrom . import tree\n",
        "model/tree.py": "def f():\n    import gaitflow.muscles.paths as p\n    return p\n",
        "muscles/__init__.py": "",
        "muscles/paths.py": "from gaitflow.model import osim\nfrom gaitflow.studies.s1 import a\n",
        "studies/__init__.py": "",
        "studies/s1/__init__.py": "",
        "studies/s1/a.py": "from gaitflow.studies.s2.b import c\nfrom gaitflow.ocp import x\n",
        "studies/s2/__init__.py": "",
        "studies/s2/b.py": "c = 1\n",
        "ocp/__init__.py": "",
        "ocp/x.py": "",
    }
    for name, text in files.items():
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(text)
    modules, imports = read_imports(pkg)
    edges = {(i.importer, i.target) for i in imports}
    assert ("gaitflow.io", "gaitflow.io.files") in edges
    assert ("gaitflow.io.files", "gaitflow.config") in edges  # inside a function
    assert ("gaitflow.model.osim", "gaitflow.io.files") in edges  # `from ..io import files`
    assert ("gaitflow.model.osim", "gaitflow.model.tree") in edges  # `from . import tree`
    assert ("gaitflow.model.tree", "gaitflow.muscles.paths") in edges
    graph = package_graph(modules, imports)
    assert set(graph["model"]) == {"io", "muscles"} and set(graph["studies.s1"]) == {"studies.s2", "ocp"}
    found = violations(graph)
    assert sum(line.startswith("muscles (not a study) imports the study package studies.s1") for line in found) == 1
    assert sum(line.startswith("study studies.s1 imports another study studies.s2") for line in found) == 1
    cycles = [line for line in found if line.startswith("package cycle")]
    assert len(cycles) == 1
    assert cycles[0] == ("package cycle model -> muscles -> model: "
                         "[model -> muscles] gaitflow/model/tree.py:2 imports gaitflow.muscles.paths; "
                         "[muscles -> model] gaitflow/muscles/paths.py:1 imports gaitflow.model.osim")
    assert len(found) == 3
