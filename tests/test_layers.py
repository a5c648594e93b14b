"""The package's layering: imports flow one way, and only cdviz.app imports viser.

Every ``import`` in ``cdviz/`` is read with :mod:`ast`, those inside functions
(imports deferred to keep start-up light) and under ``TYPE_CHECKING`` included:
a deferred import is still a dependency. ``cdviz/__init__.py`` is the facade
above everything and is left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "cdviz"

LAYERS: dict[str, int] = {
    # the bottom: no cdviz imports at all
    "errors": 0,
    "cancel": 0,
    "tolerances": 0,
    # the planner's search process: spawning it and its frames (errors only)
    "search_process": 1,
    # the problem
    "world": 1,
    "schema": 1,
    # merging a triangulation's convex parts (imports nothing of cdviz): for geometry's
    # sweeps and stage 2's parts
    "convex_merge": 1,
    "geometry": 2,
    "dynamics": 3,
    # the two stages and the grid searches, side by side
    "overlap": 4,
    "displace": 4,
    "grid": 4,
    # a plan: the typed result, its check, one two-stage run
    "result": 5,
    "verify": 6,
    "plan": 7,
    # what builds on plans
    "compare": 8,
    "planner": 8,
    "experiments": 9,
    "generate": 8,
    "batch": 9,
    "render": 8,
    # the front ends
    "app": 10,
    "commands": 11,
    "cli": 11,
    "__main__": 12,
}
"""Rank of each top-level module or package of cdviz; a module may import only modules of
lower or equal rank (equal: within its own package or a sibling of the same layer)."""


def cdviz_imports(path: Path) -> set[str]:
    """The cdviz modules a source file imports, wherever the import stands: dotted names,
    and ``module|name`` for each name of a ``from module import name``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "cdviz")
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "cdviz":
                # `from cdviz.overlap import codegen` names a submodule, `from cdviz.overlap
                # import run_overlap_stage` an attribute: graph() resolves each with "|"
                found.update(f"{node.module}|{a.name}" for a in node.names)
    return found


def imports_viser(path: Path) -> bool:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(
            a.name.split(".")[0] == "viser" for a in node.names
        ):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "viser":
            return True
    return False


def module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def top(name: str) -> str:
    """``cdviz.overlap.nlp`` -> ``overlap``."""
    return name.split(".")[1]


SOURCES = sorted(p for p in PACKAGE.rglob("*.py") if p != PACKAGE / "__init__.py")


def graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the cdviz modules it imports."""
    sources = sorted(p for p in package.rglob("*.py") if p != package / "__init__.py")
    modules = {module_name(p, package): p for p in sources}
    edges: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets = set()
        for imported in cdviz_imports(path):
            module, _, attribute = imported.partition("|")
            if attribute and f"{module}.{attribute}" in modules:
                module = f"{module}.{attribute}"  # a submodule, not the package's attribute
            while module not in modules and module.count(".") > 1:
                module = module.rsplit(".", 1)[0]
            if module in modules and module != name:
                targets.add(module)
        edges[name] = targets
    return edges


def test_every_module_has_a_layer():
    """Each top-level module or package of cdviz is placed in LAYERS (so new ones are placed
    on purpose)."""
    unplaced = sorted({top(module_name(p)) for p in SOURCES} - set(LAYERS))
    assert not unplaced, f"add these to LAYERS in {__file__}: {unplaced}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE.parent)))
def test_imports_flow_down(path):
    """A module imports only cdviz modules of its own layer or below."""
    name = module_name(path)
    rank = LAYERS.get(top(name))
    if rank is None:
        pytest.skip("unplaced (reported by test_every_module_has_a_layer)")
    upward = sorted(target for target in graph()[name] if LAYERS.get(top(target), -1) > rank)
    assert not upward, f"{name} (layer {rank}) imports higher layers: {upward}"


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a path that returns to its start, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target in sorted(edges[node]):
            if state.get(target) == 1:
                return [*stack[stack.index(target) :], target]
            if target not in state and (cycle := visit(target)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_no_import_cycles():
    """The module import graph (deferred imports included) has no cycle."""
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_only_the_app_imports_viser():
    """viser is imported only inside cdviz/app, so the solver works with no browser stack."""
    offenders = [
        module_name(p) for p in SOURCES if imports_viser(p) and top(module_name(p)) != "app"
    ]
    assert not offenders


def test_bottom_layer_imports_no_cdviz_module():
    """errors, cancel and tolerances import nothing of cdviz (anything may import them)."""
    for name in ("errors", "cancel", "tolerances"):
        assert cdviz_imports(PACKAGE / f"{name}.py") == set(), name


def test_the_checker_sees_a_cycle(tmp_path):
    """The cycle check is not vacuous: two modules importing each other, one of them in a
    function, are reported."""
    pkg = tmp_path / "cdviz"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "errors.py").write_text("import cdviz.cancel\n")
    (pkg / "cancel.py").write_text("def f():\n    from cdviz.errors import X\n")
    assert find_cycle(graph(pkg)) == ["cdviz.cancel", "cdviz.errors", "cdviz.cancel"]
