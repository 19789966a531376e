"""carrynet's own parts are there at the first lookup, whatever was imported first.

In a fresh process (this test process has long imported :mod:`carrynet.net`), building a
scenario through the public API or through :mod:`carrynet.scenarios` alone must find the
built-in MAC: before the fix it failed with "mac.name='tdma' is not a registered MAC; choose
one of " (an empty list), because the lazy ``import carrynet`` no longer imported them.
"""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "code",
    [
        "import carrynet; print(carrynet.scenario_config('S2').mac.name)",
        "from carrynet.scenarios import scenario_config; print(scenario_config('S0').mac.name)",
        "from carrynet.config import RunConfig; print(RunConfig().mac.name)",
    ],
)
def test_a_fresh_process_finds_the_built_in_parts(code):
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "tdma"
