"""The orchestrator's module structure: no import cycles, no module using another's private names.

Every import counts: at module level, inside functions and under ``TYPE_CHECKING``, because
each one ties the two modules together whatever the moment it runs.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "orchestrator"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))
            if "scenarios" not in p.parts and "sweeps" not in p.parts}


def _imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, str | None]]:
    """``(imported module, imported name or None)`` for every import of an orchestrator module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in modules:
                    out.append((sub, None))
                elif target in modules:
                    out.append((target, alias.name))
        elif isinstance(node, ast.Import):
            out.extend((alias.name, None) for alias in node.names if alias.name in modules)
    return [(t, n) for t, n in out if t != name]


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {m: {t for t, _ in _imports(m, p, modules)} for m, p in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(frozenset(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_every_kind_of_import() -> None:
    graph = _graph()
    assert "orchestrator.errors" in graph["orchestrator.scenario"]          # module level
    assert "orchestrator.fmu_build.build" in graph["orchestrator.scenario"]           # inside a function
    assert "orchestrator.run_result" in graph["orchestrator.errors"]        # under TYPE_CHECKING
    assert "orchestrator.sweep.spec" in graph["orchestrator.sweep.runners"]  # inside the package
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset("abc")]


def test_no_import_cycles() -> None:
    cycles = [sorted(c) for c in _cycles(_graph())]
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("module", sorted(_modules()))
def test_no_module_imports_private_names_of_another(module: str) -> None:
    modules = _modules()
    private = [f"{target}.{name}" for target, name in _imports(module, modules[module], modules)
               if name is not None and name.startswith("_")]
    assert not private, f"{module} imports private names: {private}"


def test_only_the_cli_reaches_into_the_paper_layer() -> None:
    """Folders by purpose: the runtime (``orchestrator/``), its sweeps and the build chain
    (``orchestrator/fmu_build/``) import nothing of the paper's studies and report
    (``orchestrator/paper/``); the CLI, which offers both, is the one exception."""
    graph = _graph()
    outside = {m: sorted(t for t in deps if t.startswith("orchestrator.paper"))
               for m, deps in graph.items()
               if not m.startswith("orchestrator.paper") and m != "orchestrator.cli"}
    assert not {m: t for m, t in outside.items() if t}
    assert any(t.startswith("orchestrator.paper") for t in graph["orchestrator.cli"])
