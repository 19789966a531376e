"""Every script in examples/ runs as it is (each in its own interpreter: they register
policies by name)."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.py"))
#: Examples that take long on their defaults run in their reduced form here (the full form is
#: what their docstring shows).
REDUCED = {"learn_sampling.py": ["--quick"]}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(path, tmp_path):
    cmd = [sys.executable, str(path), *REDUCED.get(path.name, [])]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()
