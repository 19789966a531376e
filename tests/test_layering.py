"""The layers, read from the source: the store below the experiments, the report reading the
store only, the command line on top, no import cycles through these packages and no imports
inside functions except the two that have a reason (MUJOCO_GL must be set before mujoco)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
# packages whose imports this test governs (the simulation layers below are another matter)
GOVERNED = ("carrynet.store", "carrynet.experiments", "carrynet.report", "carrynet.cli")
# the only imports of carrynet modules allowed inside a function, and why
LAZY_OK = {
    ("carrynet.cli.report", "carrynet.render"),  # importing it selects the GL backend
    ("carrynet.render", "carrynet.physics.model"),  # imports mujoco: after MUJOCO_GL is set
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in (SRC / "carrynet").rglob("*.py")}


MODULES = _modules()


def _imports(name: str) -> list[tuple[str, bool]]:
    """``(imported carrynet module, inside a function)`` for every import of ``name``."""
    tree = ast.parse(MODULES[name].read_text())
    out: list[tuple[str, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                out.extend((a.name, inner) for a in child.names if a.name.startswith("carrynet"))
            elif isinstance(child, ast.ImportFrom) and (child.module or "").startswith("carrynet"):
                for a in child.names:  # "from pkg import module" imports the module
                    sub = f"{child.module}.{a.name}"
                    out.append((sub if sub in MODULES else child.module, inner))
            visit(child, inner)

    visit(tree, False)
    return out


def _under(module: str, *packages: str) -> bool:
    return any(module == p or module.startswith(p + ".") for p in packages)


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        (
            "carrynet.store",
            ("carrynet.api", "carrynet.experiments", "carrynet.report", "carrynet.cli",
             "carrynet.render", "carrynet.simulate", "carrynet.network", "carrynet.physics"),
        ),
        (
            "carrynet.experiments",
            ("carrynet.report", "carrynet.cli", "carrynet.render"),
        ),
        (
            "carrynet.report",
            ("carrynet.api", "carrynet.experiments", "carrynet.cli", "carrynet.render",
             "carrynet.simulate", "carrynet.network", "carrynet.physics", "carrynet.config"),
        ),
        ("carrynet.render", ("carrynet.report", "carrynet.cli", "carrynet.store")),
    ],
)  # fmt: skip
def test_layer_does_not_import_above_it(package, forbidden):
    bad = [
        (m, imp)
        for m in MODULES
        if _under(m, package)
        for imp, _ in _imports(m)
        if _under(imp, *forbidden)
    ]
    assert not bad, bad


def test_report_reads_the_store_only():
    allowed = ("carrynet.report", "carrynet.store", "carrynet.errors")
    bad = [
        (m, imp)
        for m in MODULES
        if _under(m, "carrynet.report")
        for imp, _ in _imports(m)
        if imp != "carrynet" and not _under(imp, *allowed)
    ]
    assert not bad, bad


def test_only_the_cli_imports_the_cli():
    bad = [
        (m, imp)
        for m in MODULES
        if not _under(m, "carrynet.cli")
        for imp, _ in _imports(m)
        if _under(imp, "carrynet.cli")
    ]
    assert not bad, bad


def test_no_imports_inside_functions():
    lazy = {
        (m, imp)
        for m in MODULES
        if _under(m, *GOVERNED, "carrynet.render")
        for imp, inner in _imports(m)
        if inner
    }
    assert lazy <= LAZY_OK, sorted(lazy - LAZY_OK)


def test_no_import_cycle_through_the_governed_packages():
    # the package root only re-exports (and every module reads carrynet.__version__): not an edge
    graph = {m: {i for i, _ in _imports(m) if i in MODULES and i != "carrynet"} for m in MODULES}
    cycles = []

    def walk(node: str, path: list[str], on_path: set[str], done: set[str]) -> None:
        for nxt in graph[node]:
            if nxt in on_path:
                cycle = path[path.index(nxt) :] + [nxt]
                if any(_under(c, *GOVERNED) for c in cycle):
                    cycles.append(cycle)
            elif nxt not in done:
                on_path.add(nxt)
                walk(nxt, [*path, nxt], on_path, done)
                on_path.discard(nxt)
        done.add(node)

    done: set[str] = set()
    for m in sorted(graph):
        if m not in done:
            walk(m, [m], {m}, done)
    assert not cycles, cycles
