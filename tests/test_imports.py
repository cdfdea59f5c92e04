"""The package's import graph has no cycles, between modules or between subpackages.

Read from the source (ast), every import counted wherever it sits (a function-level import
is a dependency too), except those under ``if TYPE_CHECKING:`` (annotations only). The
folders come from pyproject.toml's ``package-dir`` (kernels/ and training/ install as
garl_warp.kernels and garl_warp.training).
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "garl_warp"


def _modules() -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package."""
    dirs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    mods: dict[str, Path] = {}
    for name, folder in dirs.items():
        for f in (ROOT / folder).rglob("*.py"):
            parts = list(f.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join([name, *parts])] = f
    return mods


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Import nodes of a module, skipping the bodies of ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _known(name: str, mods: dict[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is a module of the package."""
    while name not in mods:
        if "." not in name:
            return None
        name = name.rsplit(".", 1)[0]
    return name


def import_graph() -> dict[str, dict[str, str]]:
    """module -> {imported module: the file and line of the import}."""
    mods = _modules()
    graph: dict[str, dict[str, str]] = {}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        out: dict[str, str] = {}
        for node in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    here = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    here = here[:len(here) - (node.level - 1)]
                    base = ".".join(here + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names]
            for t in targets:
                k = _known(t, mods) if t.split(".")[0] == PACKAGE else None
                if k is not None and k != mod:
                    out.setdefault(k, f"{path.relative_to(ROOT)}:{node.lineno}")
        graph[mod] = out
    return graph


def _group(mod: str) -> str:
    """The subpackage of a module (garl_warp.env for garl_warp.env.base), or the module
    itself for the package's top-level modules."""
    return ".".join(mod.split(".")[:2])


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(set(edges) | {w for ws in edges.values() for w in ws}):
        if v not in index:
            visit(v)
    return found


def _explain(comp: list[str], graph: dict[str, dict[str, str]], group) -> str:
    """The imports that make up one cycle, with where they are."""
    members = set(comp)
    lines = [f"cycle among {comp}:"]
    for mod in sorted(graph):
        for target, where in sorted(graph[mod].items()):
            if {group(mod), group(target)} <= members and group(mod) != group(target):
                lines.append(f"  {mod} -> {target} ({where})")
    return "\n".join(lines)


def test_the_walk_sees_the_whole_package():
    graph = import_graph()
    files = sum(1 for d in ("garl_warp", "kernels", "training") for _ in (ROOT / d).rglob("*.py"))
    assert len(graph) == files
    assert "garl_warp.kernels.pipeline" in graph["garl_warp.env.warp_env"]
    assert "garl_warp.training.config" in graph["garl_warp.training.ippo"]
    # Relative imports resolve: rollout's ``from .env.base import ...``.
    assert "garl_warp.env.base" in graph["garl_warp.rollout"]


def test_every_package_is_installed():
    # A folder missing from pyproject's list is left out of a wheel, and its importers fail.
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {mod for mod, path in _modules().items() if path.name == "__init__.py"}
    assert found == set(setup["packages"])


def test_no_cycle_between_modules():
    graph = import_graph()
    cycles = _cycles({m: set(t) for m, t in graph.items()})
    assert not cycles, "\n".join(_explain(c, graph, lambda m: m) for c in cycles)


def test_no_cycle_between_subpackages():
    graph = import_graph()
    edges: dict[str, set[str]] = {}
    for mod, targets in graph.items():
        for t in targets:
            if _group(mod) != _group(t):
                edges.setdefault(_group(mod), set()).add(_group(t))
    cycles = _cycles(edges)
    assert not cycles, "\n".join(_explain(c, graph, _group) for c in cycles)
