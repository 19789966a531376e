"""Benchmark: what a fresh process costs before and while it answers, per command.

Usage: python bench/startup.py [--repeat 5] [--only help,version,...]

Each command runs in a fresh ``python`` process (``-m carrynet.cli``, what the ``carrynet``
script runs). *cold*: each command's first process; the compile caches (a private
``NUMBA_CACHE_DIR`` and ``CARRYNET_CACHE_DIR`` made for this run) start empty for the whole
table, so the first command that compiles pays the kernel and the part wrappers; *warm*: the
best of ``--repeat`` processes after it (the caches filled). The floor is ``python -c "import
numpy"``, best of ``--repeat``, measured in the same run; every time is also given as a ratio
to it, which is what to compare between machines. Each process's CPU time (user + system,
its threads included) is given beside its wall time: on a loaded machine it is the better
estimate of the wall time the command takes on a quiet one.

Python's byte-code cache is on for the children, as in an installed Python: their ``.pyc``
files go to the same private folder (``PYTHONPYCACHEPREFIX``), so *cold* compiles them too
and *warm* reads them; ``PYTHONDONTWRITEBYTECODE`` is dropped from their environment.
``--no-bytecode`` keeps it set instead (every module compiled from its source in every
process, as in a container that sets it: about 0.1-0.2 s more per process).

Targets on a quiet machine (warm): ``--help`` <= 0.4 s, ``run S0 --comm-only`` <= 1.5 s,
``run S2`` (plant, N = 4) <= 2.5 s; the last column compares the warm wall time, and (in
brackets) the warm CPU time, with them. A comm-only ``run`` runs the plain loop when it is
cheaper than numba's start (docs/experiments.md, "Startup and bookkeeping"), so its cold and
warm processes compile nothing.
"""

from __future__ import annotations

import argparse
import os
import resource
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
#: warm wall-time targets (s) on a quiet machine
TARGETS = {"--help": 0.4, "run S0 --comm-only": 1.5, "run S2": 2.5}


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def once(args: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s) of one fresh ``python args`` (its output discarded; a failure exits)."""
    cpu0, t0 = _cpu_children(), time.perf_counter()
    p = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    if p.returncode != 0:
        sys.exit(f"{' '.join(args)} failed ({p.returncode}): {p.stderr.strip()[-300:]}")
    return wall, cpu


def best(args: list[str], env: dict[str, str], n: int) -> tuple[float, float]:
    """The best wall and the best CPU time of ``n`` fresh processes."""
    times = [once(args, env) for _ in range(n)]
    return min(t[0] for t in times), min(t[1] for t in times)


def _target(name: str, wall_s: float, cpu_s: float) -> str:
    """``<= T s: ok (CPU ok)``-style verdict of a command with a target, else empty."""
    if name not in TARGETS:
        return ""
    t = TARGETS[name]
    return f"<= {t} s: {'ok' if wall_s <= t else 'over'} (CPU {'ok' if cpu_s <= t else 'over'})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default=None, help="comma-separated command names of the table")
    ap.add_argument(
        "--no-bytecode", action="store_true",
        help="children run with PYTHONDONTWRITEBYTECODE=1 (no .pyc cache)",
    )  # fmt: skip
    a = ap.parse_args()
    names = list(COMMANDS) if a.only is None else [n.strip() for n in a.only.split(",")]
    with tempfile.TemporaryDirectory(prefix="carrynet-startup-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "CARRYNET_CACHE_DIR": cache}
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env.pop("PYTHONPYCACHEPREFIX", None)
        if a.no_bytecode:
            env["PYTHONDONTWRITEBYTECODE"] = "1"
        else:
            env["PYTHONPYCACHEPREFIX"] = os.path.join(cache, "pyc")
        print(f"byte-code cache: {'off' if a.no_bytecode else 'on (private folder)'}")
        floor, floor_cpu = best(FLOOR, env, a.repeat)
        print(
            f"floor: python -c 'import numpy', best of {a.repeat}: {floor:.3f} s wall, "
            f"{floor_cpu:.3f} s CPU"
        )
        print(
            f"{'command':<20} {'cold s':>7} {'cold CPU':>8} {'warm s':>7} {'warm CPU':>8} "
            f"{'warm/floor':>10} {'CPU/floor':>9}  target"
        )
        for name in names:
            cold, cold_cpu = once(COMMANDS[name], env)
            warm, warm_cpu = best(COMMANDS[name], env, a.repeat)
            print(
                f"{name:<20} {cold:7.3f} {cold_cpu:8.3f} {warm:7.3f} {warm_cpu:8.3f} "
                f"{warm / floor:10.1f} {warm_cpu / floor_cpu:9.1f}  "
                f"{_target(name, warm, warm_cpu)}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
