"""Imports run downward only, with no circles (docs/architecture.md, "Imports run downward").

Read from the source (``ast``), every import counted, also those inside a function (a lazy import
is still a dependency). The layers:

* the command line (``hhr.cli``, ``hhr.commands``) on top: nothing below imports it;
* the programs and their libraries (``hhr.<package>`` and the other top-level modules): the
  graph of which package imports which has no circle, so it orders them (an import against that
  order closes a circle and is named here); and no package imports another program's main
  (``hhr.<package>.process``), only its libraries;
* the leaf modules at the bottom (``LEAVES``): they import only other leaves.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "py_modules" / "hhr"

TOP = ("hhr.cli", "hhr.commands")
# the bottom layer: imported by everyone, importing only each other (and the generated types)
LEAVES = ("hhr", "hhr.rotation", "hhr.config", "hhr.msgs", "hhr.bus", "hhr.lcmlog", "hhr.process",
          "hhr.benchtime", "hhr.extensions", "hhr.octree", "hhr.scene", "hhr.paint_wire", "hhr.truth")
# a program's main imported by another package, left for the engineer who owns the importer
# (this list only shrinks)
MAIN_IMPORTS_PENDING: set[tuple[str, str]] = set()


def _modules() -> dict[str, Path]:
    mods = {}
    for f in sorted(PKG.rglob("*.py")):
        parts = ("hhr",) + f.relative_to(PKG).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = f
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The module of ours that ``name`` (a module or a name in one) is, or None (not ours: e.g. the
    generated message types, ``hhr.imu_t``, which count as part of ``hhr``)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def imports_of(mod: str) -> list[tuple[str, int]]:
    """(module imported, line) for every import of ours in ``mod``, function bodies included."""
    f = MODULES[mod]
    out = []
    here = mod.split(".") if f.name == "__init__.py" else mod.split(".")[:-1]
    for node in ast.walk(ast.parse(f.read_text(), str(f))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(here[:len(here) - node.level + 1] + ([base] if base else []))
            # `from hhr import config` imports the module hhr.config, `from hhr.x import f` hhr.x
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        for t in targets:
            r = _resolve(t)
            if r is not None and r != mod:
                out.append((r, node.lineno))
    return out


GRAPH = {m: imports_of(m) for m in MODULES}


def unit(mod: str) -> str:
    """The package (or top-level module) a module belongs to: hhr.drawing.task -> hhr.drawing."""
    return ".".join(mod.split(".")[:2])


def _where(src: str, dst: str) -> str:
    line = next(ln for d, ln in GRAPH[src] if d == dst)
    return f"{MODULES[src].relative_to(PKG.parent)}:{line} imports {dst}"


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one member (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read():
    """The reader sees the imports it must (a test that cannot miss everything)."""
    assert ("hhr.bus", ) and any(d == "hhr.bus" for d, _ in GRAPH["hhr.process"])
    assert any(d == "hhr.config" for d, _ in GRAPH["hhr.process"])   # `from hhr import config`
    assert len(MODULES) > 50


def test_cycles_are_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_circle():
    edges = {m: {d for d, _ in GRAPH[m]} for m in MODULES}
    assert _cycles(edges) == []


def test_no_package_circle():
    """Packages (and top-level modules) import each other in one order only."""
    edges: dict[str, set[str]] = {}
    for m, deps in GRAPH.items():
        for d, _ in deps:
            if unit(d) != unit(m):
                edges.setdefault(unit(m), set()).add(unit(d))
    problems = []
    for comp in _cycles(edges):
        members = set(comp)
        problems.append((comp, sorted(_where(m, d) for m in MODULES if unit(m) in members
                                      for d, _ in GRAPH[m] if unit(d) in members and unit(d) != unit(m))))
    assert problems == []


def test_nothing_imports_the_command_line():
    bad = [_where(m, d) for m in MODULES if unit(m) not in TOP and m != "hhr.__main__"
           for d, _ in GRAPH[m] if unit(d) in TOP]
    assert bad == []


@pytest.mark.parametrize("leaf", LEAVES)
def test_a_leaf_imports_only_leaves(leaf):
    assert leaf in MODULES, f"{leaf} is listed as a leaf but does not exist"
    bad = [_where(leaf, d) for d, _ in GRAPH[leaf] if d not in LEAVES]
    assert bad == []


def test_no_program_imports_another_programs_main():
    """A program's main (hhr.X.process) is imported only inside its package and by the CLI."""
    bad = sorted({(m, d) for m in MODULES for d, _ in GRAPH[m]
                  if d.endswith(".process") and d != "hhr.process" and unit(d) != unit(m)
                  and unit(m) not in TOP})
    assert [_where(m, d) for m, d in bad if (m, d) not in MAIN_IMPORTS_PENDING] == []
    assert MAIN_IMPORTS_PENDING <= set(bad), "a pending import is gone: take it off MAIN_IMPORTS_PENDING"


REPO = PKG.parents[1]


def _test_modules() -> set[str]:
    """The top-level names a bench could import from tests/ were it on sys.path (conftest, integration, ...)."""
    tests = REPO / "tests"
    return {p.stem for p in tests.glob("*.py")} | {p.name for p in tests.iterdir() if p.is_dir()}


def test_benches_import_no_test_harness():
    """Benches in bench/, harnesses in tests/: what both need is in the package (issue 17). A bench
    neither puts tests/ on its path nor imports a module from there."""
    harness = _test_modules()
    assert {"conftest", "integration"} <= harness
    bad = []
    for f in sorted((REPO / "bench").glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            bad += [f"{f.name}:{node.lineno} imports {n}" for n in names if n.split(".")[0] in harness]
            if isinstance(node, ast.Constant) and node.value == "tests":
                bad.append(f"{f.name}:{node.lineno} names the tests folder")
    assert bad == []
