"""The modules meet along public seams (README, "Architecture"): no module imports another's
private names (``from carrynet.x import _name``, ``x._name``) or reads another module's
private attributes of an object (``plant._nstate``), and a communication-only run imports no
MuJoCo (the physics side loads when a run first builds a plant)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "carrynet"
#: private names of other libraries that carrynet reads: MuJoCo's struct addresses, a
#: NamedTuple's fields, os._exit, optuna's trial id and storage (no public form)
FOREIGN = {"_address", "_fields", "_exit", "_trial_id", "_storage"}
#: the cross-module private uses still allowed (none: a new one fails this test); each
#: is ``(module, name)``; the list may only shrink (an entry no longer found is harmless)
LEFT: set[tuple[str, str]] = set()


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _module(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _defined_here(tree: ast.AST) -> set[str]:
    """Every private name the module defines: functions, classes, assignments, attributes it
    sets (``self._x = ...``, ``object.__setattr__(self, "_x", ...)``)."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.add(node.value)  # setattr(obj, "_x", ...), "_x" in state
    return {n for n in out if _private(n)}


def _uses(path: Path) -> set[tuple[str, str]]:
    """``(module, what)`` for every use of another module's private name in ``path``."""
    me, tree = _module(path), ast.parse(path.read_text())
    here, aliases, out = _defined_here(tree), {}, set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("carrynet"):
            for a in node.names:
                if _private(a.name):
                    out.add((me, f"{node.module}.{a.name}"))
                aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("carrynet"):
                    aliases[a.asname or a.name] = a.name
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and _private(node.attr)):
            continue
        base = node.value
        if isinstance(base, ast.Name) and base.id in aliases:  # module._name
            out.add((me, f"{aliases[base.id]}.{node.attr}"))
        elif ast.unparse(base) in ("self", "cls", "super()"):  # its own (or inherited)
            continue
        elif node.attr not in here and node.attr not in FOREIGN:  # obj._attr of elsewhere
            out.add((me, f"{ast.unparse(base)}.{node.attr}"))
    return out


def test_no_module_uses_another_modules_private_names():
    found = set().union(*(_uses(p) for p in sorted(PKG.rglob("*.py"))))
    assert found - LEFT == set(), sorted(found - LEFT)


def test_the_check_sees_each_kind_of_private_use(tmp_path, monkeypatch):
    # the check itself: a private import, a module's private name, an object's private
    # attribute set in another module; an object's own private attribute is no finding
    pkg = tmp_path / "carrynet"
    pkg.mkdir()
    (pkg / "a.py").write_text(
        "from carrynet.b import _hidden\nfrom carrynet import c\n"
        "def f(plant):\n    return c._x, plant._nstate\n"
        "class K:\n    def g(self, other):\n        self._y = 1\n        return other._y\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "PKG", pkg)
    assert _uses(pkg / "a.py") == {
        ("carrynet.a", "carrynet.b._hidden"),
        ("carrynet.a", "carrynet.c._x"),
        ("carrynet.a", "plant._nstate"),
    }


_PROBE = """
import json, sys
from carrynet.api import run_config
from carrynet.scenarios import scenario_config
cfg = scenario_config("S0").with_overrides({"mission.n_segments": 1})
res = run_config(cfg, comm_only=True)
print(json.dumps([res.summary["packets_delivered"], sorted(
    m for m in ("mujoco", "carrynet.physics.plant", "carrynet.closedloop") if m in sys.modules)]))
"""


def test_a_comm_only_run_imports_no_mujoco():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    delivered, loaded = json.loads(out.stdout.splitlines()[-1])
    assert delivered > 0
    assert loaded == [], f"a comm-only run imported {loaded}"
