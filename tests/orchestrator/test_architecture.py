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


def _external_imports(path: Path) -> set[str]:
    """The top-level packages outside the orchestrator that a module imports (every kind of import)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            out.update(alias.name.split(".")[0] for alias in node.names)
    return out


#: the packages of the shaft, its plant and its controller
_SHAFT = {"maglev_shaft", "maglev_plant", "maglev_control"}
#: runtime modules allowed to import them, and why
_SHAFT_ALLOWED = {
    "orchestrator.cli": "offers the build and the paper's layer, and installs their hooks",
    "orchestrator.ssp": "writes the controller's trajectory_preset next to its trajectory String "
                        "(maglev_control.trajectory.preset_of) for hosts that apply no String",
}


def test_the_runtime_imports_nothing_of_the_shaft() -> None:
    """The master and everything it runs on (``orchestrator/`` but the build chain and the
    paper's layer) import nothing of the shaft: what the master checks comes from the FMUs'
    declarations (``orchestrator.fmu_interface.FmuInterface.declared``) or from pre-run hooks
    that the paper's layer installs (``orchestrator.paper.clearance``)."""
    reach = {m: sorted(_external_imports(p) & _SHAFT) for m, p in _modules().items()
             if not m.startswith(("orchestrator.paper", "orchestrator.fmu_build")) and m not in _SHAFT_ALLOWED}
    assert {m: r for m, r in reach.items() if r} == {}
    # the test sees what it forbids
    assert _external_imports(PACKAGE / "paper" / "clearance.py") >= {"maglev_shaft", "maglev_control"}
    assert "maglev_control" in _external_imports(PACKAGE / "ssp.py")


def test_importing_the_master_loads_nothing_of_the_shaft() -> None:
    """Transitively too: a fresh interpreter that imports the runtime has no module of the shaft
    (nor numba) loaded; the FMUs bring theirs when they are instantiated."""
    import subprocess
    import sys

    code = ("import sys, orchestrator.master, orchestrator.scenario, orchestrator.metrics, orchestrator.plots, "
            "orchestrator.provenance, orchestrator.mapping, orchestrator.sweep\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{sorted(_SHAFT | {'numba'})!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent)
    assert out.stdout.strip() == "[]", out.stdout
