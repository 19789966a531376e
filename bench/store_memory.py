"""Peak memory of a communication-only sweep through the command line, sampled with psutil
every 50 ms over the study's whole process tree (the study process and its workers).

    python bench/store_memory.py --runs 2000 --out /tmp/mem2000 [--jobs 2]

The sweep: ``carrynet sweep --comm-only --horizon-s 10 --grid channel.p_loss=<20 values>
--seeds runs/20``; a rerun of the same command resumes (every run verified, none executed),
which is measured too. Prints the peak RSS of the study process, of the largest worker and
of the tree (their sum at one moment), the wall time and the store's size.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import psutil

N_VALUES = 20


def _tree_rss(p: psutil.Process) -> tuple[int, int, int]:
    """(study process RSS, largest child RSS, tree total) in bytes."""
    try:
        own = p.memory_info().rss
        kids = [c.memory_info().rss for c in p.children(recursive=True)]
    except psutil.Error:
        return 0, 0, 0
    return own, max(kids, default=0), own + sum(kids)


def measure(cmd: list[str]) -> dict[str, float]:
    t0 = time.perf_counter()
    proc = psutil.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = [0, 0, 0]
    while proc.poll() is None:
        peak = [max(a, b) for a, b in zip(peak, _tree_rss(proc), strict=True)]
        time.sleep(0.05)
    err = proc.stderr.read().decode()
    if proc.returncode != 0:
        sys.exit(f"the sweep failed ({proc.returncode}): {err.strip().splitlines()[-1:]}")
    mib = 1 << 20
    return {"wall_s": time.perf_counter() - t0, "study_mib": peak[0] / mib,
            "worker_mib": peak[1] / mib, "tree_mib": peak[2] / mib}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    values = ",".join(f"{0.01 + 0.01 * i:.2f}" for i in range(N_VALUES))
    cmd = [sys.executable, "-m", "carrynet.cli", "sweep", "--comm-only", "--horizon-s", "10",
           "--grid", f"channel.p_loss={values}", "--seeds", str(a.runs // N_VALUES),
           "--jobs", str(a.jobs), "--out", str(a.out)]  # fmt: skip
    print(" ".join(cmd[1:]))
    for label in ("fresh", "resumed"):
        m = measure(cmd)
        size = sum(p.stat().st_size for p in a.out.rglob("*") if p.is_file()) / (1 << 20)
        print(f"{label}: {a.runs} runs, {m['wall_s']:.1f} s; peak RSS: study process "
              f"{m['study_mib']:.0f} MiB, largest worker {m['worker_mib']:.0f} MiB, tree "
              f"{m['tree_mib']:.0f} MiB; store {size:.0f} MiB")  # fmt: skip


if __name__ == "__main__":
    main()
