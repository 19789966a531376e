"""Benchmark: ``carrynet reproduce`` end to end in a temporary directory.

Usage: python bench/reproduce.py [--seeds 10] [--comm-only] [--jobs J] [--horizon-s T]
       [--executor local|dask|dask://HOST:PORT] [--keep DIR]

Prints the wall time, the number of runs and runs per second (distinct runs executed).
The report is not built (``--no-report``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--comm-only", action="store_true")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--horizon-s", type=float, default=None)
    ap.add_argument("--executor", default="local")
    ap.add_argument("--keep", type=Path, default=None, help="write results here, not a temp dir")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="carrynet-bench-") as tmp:
        out = args.keep or Path(tmp) / "results"
        cmd = [
            sys.executable,
            "-m",
            "carrynet.cli",
            "reproduce",
            "--seeds",
            str(args.seeds),
            "--out",
            str(out),
            "--no-report",
            "--executor",
            args.executor,
        ]
        if args.comm_only:
            cmd.append("--comm-only")
        if args.jobs:
            cmd += ["--jobs", str(args.jobs)]
        if args.horizon_s:
            cmd += ["--horizon-s", str(args.horizon_s)]
        t0 = time.perf_counter()
        rc = subprocess.run(cmd).returncode
        wall_s = time.perf_counter() - t0
        manifest = json.loads((out / "manifest.json").read_text())
    n_runs = manifest["n_executed"]
    print(
        f"carrynet reproduce --seeds {args.seeds}{' --comm-only' if args.comm_only else ''}"
        f" ({manifest['executor']}): {wall_s:.1f} s wall, {n_runs} runs "
        f"({manifest['n_rows']} table rows), {n_runs / wall_s:.2f} runs/s, "
        f"{manifest.get('n_failed', 0)} failed, exit {rc}"
    )
    return rc


if __name__ == "__main__":
    sys.exit(main())
