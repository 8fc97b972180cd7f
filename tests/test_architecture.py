"""What docs/architecture.md claims about the package's layering, checked.

- the data pipeline, globalplan, scene, world, geometry and ``evaluation.metrics`` import no torch (a fresh
  interpreter imports every one of their modules and then looks in ``sys.modules``);
- ``model`` does not import ``data``; ``inference`` and ``evaluation`` do not import ``train``;
- the package has no import cycles.

The import graph is read statically with :mod:`ast`: every ``import`` / ``from ... import`` of a
``tridentnet`` module anywhere in a file (function-level imports included: they run when the function does),
except under ``if TYPE_CHECKING:``. ``from tridentnet.a import b`` is an edge to ``tridentnet.a.b`` when that is
a module, else to ``tridentnet.a``. Importing a submodule also runs its parent package's ``__init__``; those
implicit edges are left out (a package that re-exports its submodules is not a cycle).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "tridentnet"

#: Parts that must stay importable without torch (docs/architecture.md, first paragraph).
TORCH_FREE = ("tridentnet.geometry", "tridentnet.globalplan", "tridentnet.scene", "tridentnet.world", "tridentnet.data")
TORCH_FREE_MODULES = ("tridentnet.evaluation.metrics", "tridentnet.io", "tridentnet.errors", "tridentnet.config")


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def all_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The tridentnet modules ``name`` (at ``path``) imports, statically."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    is_package = path.name == "__init__.py"
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "tridentnet")
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base_parts = name.split(".") if is_package else name.split(".")[:-1]
                base_parts = base_parts[: len(base_parts) - node.level + 1]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base.split(".")[0] != "tridentnet":
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.add(sub if sub in modules else base)
    out.discard(name)
    return {m for m in out if m in modules}


@pytest.fixture(scope="module")
def graph() -> nx.DiGraph:
    modules = all_modules()
    g = nx.DiGraph()
    g.add_nodes_from(modules)
    for name, path in modules.items():
        g.add_edges_from((name, dep) for dep in imports_of(name, path, modules))
    return g


def _in(module: str, part: str) -> bool:
    return module == part or module.startswith(part + ".")


def _reaching(graph: nx.DiGraph, sources: str, targets: str) -> list[list[str]]:
    """Import chains from a module of ``sources`` to one of ``targets`` (one shortest chain per target hit)."""
    chains = []
    for src in (m for m in graph if _in(m, sources)):
        paths = nx.single_source_shortest_path(graph, src)
        chains += [p for dst, p in paths.items() if _in(dst, targets) and not _in(dst, sources)]
    return chains


def test_the_graph_sees_known_edges(graph):
    # the checks below are only as good as the graph: these imports exist today
    assert graph.has_edge("tridentnet.cli", "tridentnet.world.cli")
    assert graph.has_edge("tridentnet.train.loop", "tridentnet.model.cvae")
    assert graph.has_edge("tridentnet.world.cli", "tridentnet.world.importers.cli")
    assert graph.has_edge("tridentnet.demo", "tridentnet.train.loop")  # a function-level import


#: Cycles known today, each to be broken by its owner; the test fails on any other cycle and once one is gone.
KNOWN_CYCLES = [
    # benchmark_real runs other commands in-process through tridentnet.cli.main, which registers benchmark_real
    ["tridentnet.benchmark_real", "tridentnet.cli"],
]


def test_no_import_cycles(graph):
    cycles = sorted(sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1)
    assert cycles == sorted(KNOWN_CYCLES), f"import cycles: {cycles}"


def test_model_does_not_import_data(graph):
    assert _reaching(graph, "tridentnet.model", "tridentnet.data") == []


def test_inference_and_evaluation_do_not_import_train(graph):
    chains = _reaching(graph, "tridentnet.inference", "tridentnet.train")
    chains += _reaching(graph, "tridentnet.evaluation", "tridentnet.train")
    assert chains == [], "\n".join(" -> ".join(c) for c in chains)


def test_torch_free_parts_import_without_torch():
    modules = all_modules()
    names = sorted(m for m in modules if any(_in(m, p) for p in TORCH_FREE)) + list(TORCH_FREE_MODULES)
    code = (
        "import importlib, json, sys\n"
        f"names = {names!r}\n"
        "for n in names:\n"
        "    importlib.import_module(n)\n"
        "print(json.dumps(sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.'))))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1]) == [], f"torch imported by one of {names}"
    assert len(names) > 30  # every module of those parts, not a few


def test_the_torch_check_can_fail():
    code = "import sys, tridentnet.model.cvae; print('torch' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert res.stdout.strip() == "True"
