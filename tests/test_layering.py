"""The layers: the import-linter contracts of ``pyproject.toml`` hold (``lint-imports``, also
run by CI), and no module imports carrynet inside a function except those that have a reason
(MUJOCO_GL must be set before mujoco loads; MuJoCo and numba only where a run uses them) and
the command line (the top layer), so that no lazy import hides a cycle."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
# the only imports of carrynet modules allowed inside a function, and why
LAZY_OK = {
    ("carrynet.cli.report", "carrynet.render"),  # importing it selects the GL backend
    ("carrynet.render.video", "carrynet.physics.model"),  # imports mujoco: after MUJOCO_GL is set
    ("carrynet._entry", "carrynet.cli"),  # after the Ctrl-C handler: the import takes seconds
    # MuJoCo and the compiled callback, only when a run has the plant: comm-only never loads them
    ("carrynet.cosim.plants", "carrynet.physics.plant"),
    ("carrynet.cosim.runner", "carrynet.closedloop"),
    ("carrynet.net.network", "carrynet.net.stepped"),  # numba, where the compiled loop runs
    ("carrynet.net.network", "carrynet.net.stepped_run"),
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


def test_import_contracts_hold():
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which(
        "lint-imports"
    )
    if exe is None:
        pytest.fail("lint-imports (import-linter) is not installed: pip install -e '.[test]'")
    proc = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "4 kept, 0 broken" in proc.stdout


def test_no_imports_inside_functions():
    # the command line (the top layer, which no module imports, so no cycle can pass through
    # it) imports what a command runs inside that command, so that ``--help`` and the light
    # commands start at once; lint-imports checks those imports against the layers too
    lazy = {
        (m, imp)
        for m in MODULES
        for imp, inner in _imports(m)
        if inner and not _under(m, "carrynet.cli")
    }
    assert lazy <= LAZY_OK, sorted(lazy - LAZY_OK)
