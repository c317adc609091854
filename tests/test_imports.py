"""The package's imports form a DAG, counting imports inside functions too, and ``__init__`` files only re-export."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import splatfield

ROOT = Path(splatfield.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = ["splatfield", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in ROOT.rglob("*.py")}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(importer: str, level: int, module: str | None) -> str:
    if level == 0:
        return module or ""
    base = importer.split(".") if _is_package(importer) else importer.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def imports_of(name: str) -> set[str]:
    """splatfield modules that ``name`` imports anywhere in its body (module level, functions, methods)."""
    tree = ast.parse(MODULES[name].read_text(), str(MODULES[name]))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(name, node.level, node.module)
            # `from pkg import sub` imports the submodule pkg.sub; `from pkg import obj` imports pkg itself
            targets = [f"{target}.{a.name}" if f"{target}.{a.name}" in MODULES else target for a in node.names]
        else:
            continue
        found.update(t for t in targets if t in MODULES and t != name)
    return found


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_cycle_finder_finds_a_known_cycle_and_no_false_one():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert find_cycles(graph) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_resolve_relative_imports():
    assert _resolve("splatfield.vae.codec", 1, "models") == "splatfield.vae.models"
    assert _resolve("splatfield.vae.codec", 2, "io") == "splatfield.io"
    assert _resolve("splatfield.vae", 1, "codec") == "splatfield.vae.codec"
    assert _resolve("splatfield.vae", 2, None) == "splatfield"


def test_package_imports_form_a_dag():
    graph = {name: imports_of(name) for name in MODULES}
    cycles = find_cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


ALLOWED_IN_INIT = (ast.Import, ast.ImportFrom)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if _is_package(n)))
def test_init_files_only_re_export(name):
    """An ``__init__`` holds its docstring, imports, ``__all__`` / ``__version__`` and at most a ``__getattr__``
    that imports submodules on first use; everything else lives in a topic module."""
    tree = ast.parse(MODULES[name].read_text())
    for i, node in enumerate(tree.body):
        if i == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue  # docstring
        if isinstance(node, ALLOWED_IN_INIT):
            continue
        if isinstance(node, (ast.Assign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if all(isinstance(t, ast.Name) and t.id in ("__all__", "__version__") for t in targets):
                continue
        if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
            continue
        pytest.fail(f"{MODULES[name]}:{node.lineno}: {type(node).__name__} in an __init__ file (only re-exports)")


def test_the_viewer_and_the_cli_are_leaves():
    """Nothing in the core imports the viewer or the CLI (the viewer needs viser, an optional dependency); the CLI
    may import the viewer and ``python -m splatfield`` the CLI."""
    allowed = {"splatfield.viewer": ("splatfield.cli",), "splatfield.cli": ("splatfield.__main__",)}
    for leaf, users in allowed.items():
        importers = sorted(name for name in MODULES if not name.startswith((leaf, *users))
                           and any(t == leaf or t.startswith(leaf + ".") for t in imports_of(name)))
        assert not importers, f"{leaf} is imported by {importers}"
