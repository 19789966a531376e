"""Benchmark: what a fresh process costs before and while it answers, per command.

Usage: python bench/startup.py [--repeat 5] [--only help,version,...]

Each command runs in a fresh ``python`` process (``-m carrynet.cli``, what the ``carrynet``
script runs). *cold*: the first process after emptying the compile cache (a private
``NUMBA_CACHE_DIR`` made for this run, so the numba part wrappers compile); *warm*: the best
of ``--repeat`` processes after it (the cache filled). The floor is ``python -c "import
numpy"``, best of ``--repeat``, measured in the same run; every time is also given as a ratio
to it, which is what to compare between machines.

Targets on a quiet machine: ``--help`` <= 0.4 s, ``run S0 --comm-only`` <= 1.5 s,
``run S2`` (plant, N = 4) <= 2.5 s (warm).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

COMMANDS: dict[str, list[str]] = {
    "import carrynet": ["-c", "import carrynet"],
    "--help": ["-m", "carrynet.cli", "--help"],
    "--version": ["-m", "carrynet.cli", "--version"],
    "config show S2": ["-m", "carrynet.cli", "config", "show", "S2"],
    "run S0 --comm-only": ["-m", "carrynet.cli", "run", "S0", "--comm-only"],
    "run S2 --comm-only": ["-m", "carrynet.cli", "run", "S2", "--comm-only"],
    "run S2": ["-m", "carrynet.cli", "run", "S2"],
}
FLOOR = ["-c", "import numpy"]


def once(args: list[str], env: dict[str, str]) -> float:
    """Wall seconds of one fresh ``python args`` (its output discarded; a failure exits)."""
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit(f"{' '.join(args)} failed ({p.returncode}): {p.stderr.strip()[-300:]}")
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default=None, help="comma-separated command names of the table")
    a = ap.parse_args()
    names = list(COMMANDS) if a.only is None else [n.strip() for n in a.only.split(",")]
    with tempfile.TemporaryDirectory(prefix="carrynet-startup-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        floor = min(once(FLOOR, env) for _ in range(a.repeat))
        print(f"floor: python -c 'import numpy', best of {a.repeat}: {floor:.3f} s")
        print(f"{'command':<22} {'cold s':>8} {'warm s':>8} {'cold/floor':>11} {'warm/floor':>11}")
        for name in names:
            cold = once(COMMANDS[name], env)
            warm = min(once(COMMANDS[name], env) for _ in range(a.repeat))
            print(
                f"{name:<22} {cold:8.3f} {warm:8.3f} {cold / floor:11.1f} {warm / floor:11.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
