"""Architecture check: a lower layer never imports a higher one."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src" / "planecal"

# low -> high; a module may import from its own layer or any lower one
LAYERS = [
    {"_errors", "_util", "_perf", "_version"},
    {"sources"},  # image files, folders, videos and the worker pool (imports only the layer below, numpy, cv2)
    {"geometry"},
    {"models"},
    {"optim"},
    {"observations"},
    {"solvers"},
    {"targets"},
    {"sim"},
    {"io"},
    {"report"},
    {"cli", "__main__"},
]


def _layer(name: str) -> int:
    for i, group in enumerate(LAYERS):
        if name in group:
            return i
    raise AssertionError(f"module or package {name!r} is not assigned to a layer in tests/test_layers.py")


def _top(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0].removesuffix(".py")


def _imports(path: Path, top: str):
    tree = ast.parse(path.read_text())
    pkg_parts = path.relative_to(SRC).parts[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(pkg_parts[: len(pkg_parts) - node.level + 1])
                target = base + (node.module.split(".") if node.module else [])
                if target:
                    yield target[0], node.lineno
                elif node.names:
                    for alias in node.names:
                        yield alias.name, node.lineno
            elif node.module and node.module.startswith("planecal."):
                yield node.module.split(".")[1], node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("planecal."):
                    yield alias.name.split(".")[1], node.lineno


def test_no_upward_imports():
    bad = []
    for path in SRC.rglob("*.py"):
        if path.name == "__init__.py" and path.parent == SRC:
            continue  # the package root re-exports the public API from every layer
        top = _top(path)
        mine = _layer(top)
        for target, line in _imports(path, top):
            if target == top:
                continue
            if _layer(target) > mine:
                bad.append(f"{path.relative_to(SRC)}:{line} imports {target} (layer {_layer(target)} > {mine})")
    assert not bad, "upward imports:\n" + "\n".join(bad)


def _module_graph() -> dict[str, set[str]]:
    """Module -> the planecal modules it imports, at any depth (function-level imports too).

    ``from .pkg import name`` points at ``pkg.name`` when that is a module, else at ``pkg``.
    """
    mods = {}
    for f in SRC.rglob("*.py"):
        rel = f.relative_to(SRC.parent).with_suffix("")
        mods[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = f
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                for alias in node.names:
                    target = f"{base}.{alias.name}" if f"{base}.{alias.name}" in mods else base
                    if target in mods and target != m:
                        graph[m].add(target)
            elif isinstance(node, ast.Import):
                graph[m].update(a.name for a in node.names if a.name in mods and a.name != m)
    return graph


def _cycles(graph: dict[str, set[str]], packages: set[str]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), leaving out the edges
    into package ``__init__`` modules: a package re-exporting its children is no cycle of ideas."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w in packages:
                continue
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_counting_function_level_imports():
    graph = _module_graph()
    packages = {m for m in graph if (SRC.parent / m.replace(".", "/") / "__init__.py").is_file()}
    # it sees imports, also those inside functions (cli.main imports the solvers there)
    assert graph["planecal.models.camera"] and "planecal.solvers.single" in graph["planecal.cli.main"]
    cycles = _cycles(graph, packages)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_cycle_through_a_function_level_import():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "p": {"a"}, "a2": {"p"}}
    assert _cycles(graph, packages={"p"}) == [["a", "b", "c"]]
    assert _cycles({"x": {"y"}, "y": set()}, packages=set()) == []
