"""``carrynet --help`` and ``--version`` import no numerical library (docs/experiments.md,
"Startup"): every command module imports its heavy parts when it runs. Checked in a fresh
interpreter, since this test process has imported everything already."""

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


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["optimize", "--help"],
                                  ["calibrate", "--help"], ["check-part", "--help"]])  # fmt: skip
def test_help_and_version_import_no_numerical_library(args):
    code = _PROBE.format(args=args, heavy=HEAVY)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    status, heavy = json.loads(out.stdout.splitlines()[-1])
    assert status == 0, out.stdout
    assert heavy == [], f"carrynet {' '.join(args)} imported {heavy}"
