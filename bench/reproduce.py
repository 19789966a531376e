"""Benchmark: ``carrynet reproduce`` end to end in a temporary directory.

Usage: python bench/reproduce.py [--seeds 10] [--comm-only] [--jobs J] [--horizon-s T]
       [--executor local|dask|dask://HOST:PORT] [--keep DIR]

Prints the wall time, the number of runs and runs per second (distinct runs executed), the
sum of the single-run times (each run's ``wall_s``, measured in its worker) divided by the
number of workers, the ratio of the two (the study's overhead: scheduling, imports, writes;
target <= 1.15), and the store's size on disk (target <= 100 MB for the default 10 seeds).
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
    ap.add_argument(
        "--with-readings",
        action="store_true",
        help="also run the override readings (readings/<name>/; not in the ratio's floor)",
    )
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
        if not args.with_readings:
            cmd.append("--no-readings")
        if args.jobs:
            cmd += ["--jobs", str(args.jobs)]
        if args.horizon_s:
            cmd += ["--horizon-s", str(args.horizon_s)]
        t0 = time.perf_counter()
        rc = subprocess.run(cmd).returncode
        wall_s = time.perf_counter() - t0
        manifest = json.loads((out / "manifest.json").read_text())
        run_s = sum(json.loads(p.read_text())["wall_s"] for p in (out / "runs").glob("*.json"))
        # on disk: a reading's sub-store hard-links the main store's runs, counted once here
        sizes = {(st.st_dev, st.st_ino): st.st_size
                 for st in (p.stat() for p in out.rglob("*") if p.is_file())}  # fmt: skip
        size_mb = sum(sizes.values()) / 1e6
    n_runs, jobs = manifest["n_executed"], manifest["jobs"]
    print(
        f"carrynet reproduce --seeds {args.seeds}{' --comm-only' if args.comm_only else ''}"
        f" ({manifest['executor']}): {wall_s:.1f} s wall, {n_runs} runs "
        f"({manifest['n_rows']} table rows), {n_runs / wall_s:.2f} runs/s, "
        f"{manifest.get('n_failed', 0)} failed, exit {rc}"
    )
    floor = run_s / jobs
    print(
        f"sum of single-run times / {jobs} workers: {floor:.1f} s; wall / that: "
        f"{wall_s / floor:.2f} (target <= 1.15); store {size_mb:.1f} MB (target <= 100)"
    )
    return rc


if __name__ == "__main__":
    sys.exit(main())
