"""The package's import graph: no cycle, and no layer imports one above it.

Every import counts, also those inside functions (a lazy import is still a dependency); only
imports under ``if TYPE_CHECKING:`` (annotations) do not.
"""

import ast
from pathlib import Path

import gamma

ROOT = Path(gamma.__file__).parent
#: Each subpackage and the subpackages it may import (data flow: perception -> fusion ->
#: encoding -> pipeline; the simulator, rewards and plotting beside it; baselines, policy
#: learning and evaluation above; the command line on top).
ALLOWED = {
    "outputs": set(),  # checks of the paths a command writes to
    "seeding": set(),  # the seed derivation every layer's streams share
    "geometry": set(),
    "grasps": {"geometry"},
    "plotting": {"geometry", "grasps"},
    "perception": {"geometry", "grasps", "plotting", "outputs"},
    "fusion": {"geometry", "grasps", "plotting", "outputs"},
    "encoding": {"geometry", "grasps"},
    "pipeline": {"geometry", "grasps", "perception", "fusion", "encoding"},
    "rewards": {"geometry"},
    "sim": {"geometry", "grasps", "perception", "rewards", "outputs", "seeding"},
    "baselines": {"geometry", "grasps", "perception", "fusion", "encoding", "pipeline", "sim"},
    "rl": {"geometry", "grasps", "perception", "fusion", "encoding", "pipeline", "rewards",
           "sim", "plotting", "outputs", "seeding"},
    "eval": {"geometry", "grasps", "perception", "fusion", "encoding", "pipeline", "rewards",
             "sim", "plotting", "baselines", "rl", "outputs", "seeding"},
}
TOP = {"cli", "demo", "__init__"}  # may import anything


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = ("gamma", *path.relative_to(ROOT).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(path: Path, name: str, modules) -> set[str]:
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):  # annotation-only imports
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            names = [base, *(f"{base}.{a.name}" for a in node.names)]
        else:
            continue
        for n in names:
            while n and n not in modules:
                n = n.rpartition(".")[0]
            if n and n != name:
                found.add(n)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, name, modules) for name, path in modules.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_no_layer_imports_one_above_it():
    bad = []
    for a, targets in _graph().items():
        la = _layer(a)
        if la in TOP:
            continue
        assert la in ALLOWED, f"{a}: subpackage {la!r} has no place in ALLOWED"
        for b in targets:
            lb = _layer(b)
            if lb != la and lb not in ALLOWED[la]:
                bad.append(f"{a} -> {b}")
    assert not bad, "imports against the layering: " + ", ".join(sorted(bad))


def test_no_import_cycle():
    # a package's __init__ re-exporting its children is not a cycle; everything else is
    graph = {a: {b for b in bs if not b.startswith(a + ".") and not a.startswith(b + ".")}
             for a, bs in _graph().items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(v, stack):
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                cycles.append(" -> ".join([*stack[stack.index(w):], w]))
            elif w not in state:
                visit(w, stack)
        stack.pop()
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v, [])
    assert not cycles, "import cycles: " + "; ".join(cycles)


def test_the_checks_see_a_lazy_back_import(tmp_path):
    # the walker must find an import hidden in a function body (the form cycles took)
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from gamma.eval import runner\n")
    assert "gamma.eval.runner" in _imports(src, "gamma.sim.m", _modules())
