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
