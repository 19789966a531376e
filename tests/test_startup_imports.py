"""``carrynet --help`` and ``--version`` import no numerical library (docs/experiments.md,
"Startup"): every command module imports its heavy parts when it runs; a comm-only run imports
no numba (it runs the plain loop), pandas, scipy or MuJoCo, a plant run no pandas. Checked in
a fresh interpreter, since this test process has imported everything already."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numba", "mujoco", "pandas", "pyarrow", "scipy", "matplotlib", "optuna", "dask", "ns3")

_PROBE = """
import contextlib, io, json, sys
from carrynet.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    status = main({args!r})
heavy = sorted(m for m in {heavy!r} if m in sys.modules)
print(json.dumps([status, heavy]))
"""


def _probe(args: list[str], heavy: tuple[str, ...], timeout_s: float) -> tuple[int, list[str]]:
    """``(exit status, the modules of heavy it imported)`` of ``carrynet ARGS`` in a fresh
    process."""
    code = _PROBE.format(args=args, heavy=heavy)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=timeout_s)  # fmt: skip
    assert out.returncode == 0, out.stderr
    status, imported = json.loads(out.stdout.splitlines()[-1])
    return status, imported


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["optimize", "--help"],
                                  ["calibrate", "--help"], ["check-part", "--help"]])  # fmt: skip
def test_help_and_version_import_no_numerical_library(args):
    status, heavy = _probe(args, HEAVY, 120)
    assert status == 0
    assert heavy == [], f"carrynet {' '.join(args)} imported {heavy}"


#: what a comm-only run in the plain loop needs none of (a plant run needs MuJoCo and numba)
NOT_FOR_COMM_ONLY = (*HEAVY, "llvmlite", "carrynet.physics.plant", "carrynet.closedloop")


@pytest.mark.parametrize(
    "args",
    [["run", "S0", "--comm-only"], ["run", "S2", "--comm-only", "--json", "-"],
     ["run", "Baseline", "--comm-only", "--profile", "harsh"], ["config", "show", "S2"]],
)  # fmt: skip
def test_comm_only_run_imports_no_numba_pandas_or_mujoco(args):
    status, heavy = _probe(args, NOT_FOR_COMM_ONLY, 300)
    assert status == 0
    assert heavy == [], f"carrynet {' '.join(args)} imported {heavy}"


def test_writing_a_trace_imports_pandas_and_a_plant_run_no_pandas(tmp_path):
    # the parquet trace needs pandas (and pyarrow); a plant run needs MuJoCo and numba, not
    # pandas or matplotlib
    cases = [(["run", "S0", "--comm-only", "--trace", str(tmp_path / "t.parquet")],
              ["pandas", "pyarrow"]),
             (["run", "S0", "--set", "mission.n_segments=1"], ["mujoco", "numba"])]  # fmt: skip
    for args, expected in cases:
        status, heavy = _probe(args, ("pandas", "pyarrow", "mujoco", "numba", "matplotlib"), 600)
        assert status == 0 and sorted(heavy) == sorted(expected), (args, heavy)


def test_import_carrynet_net_imports_no_numba():
    code = (
        "import sys, carrynet.net, carrynet.api; print(sorted(m for m in %r if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code % (NOT_FOR_COMM_ONLY,)], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
