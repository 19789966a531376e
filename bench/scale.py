"""The cost of one run as the team grows: time (communication only and with the plant) and
memory at N = 2 ... 64, with the fitted growth.

Run: ``python bench/scale.py [--n 2 4 8 ...] [--repeat 3] [--scenario S2]``.

For each N, one run of the scenario (default S2, the paper's scalability scenario; nominal,
seed 0, the full 200 s mission): the best of ``--repeat`` wall times of ``run_config`` (summary
and trace table included; compilation and the plant's build excluded by a warm-up run), and
the peak of the memory the run allocates (``tracemalloc``: Python and NumPy, not MuJoCo's own
``mjData``), measured in a separate call. The table also gives each run's loss rate and
``every_packet_late`` (from N = 20 the TDMA frame and its queueing wait exceed the deadline,
docs/experiments.md, "Large N"). Below it: least-squares fits ``a + b N`` and the exponent
``k`` of ``c N^k`` (log-log) of each column.
"""

from __future__ import annotations

import argparse
import tracemalloc

import numpy as np

from carrynet.api import run_config
from carrynet.cosim import Plants
from carrynet.scenarios import scenario_config
from floor import best_of

NS = [2, 4, 8, 12, 16, 20, 24, 32, 48, 64]


def peak_mib(fn) -> float:
    """Peak memory allocated during ``fn()`` (MiB, tracemalloc)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def measure(scenario: str, n: int, repeat: int) -> dict[str, float]:
    cfg = scenario_config(scenario, n_robots=n, seed=0)
    plants = Plants(1)
    summary = run_config(cfg, plants=plants).summary  # warm-up: the plant and the kernels
    run_config(cfg, comm_only=True)
    return {
        "comm_s": best_of(repeat, lambda: run_config(cfg, comm_only=True)),
        "plant_s": best_of(repeat, lambda: run_config(cfg, plants=plants)),
        "comm_mib": peak_mib(lambda: run_config(cfg, comm_only=True)),
        "plant_mib": peak_mib(lambda: run_config(cfg, plants=plants)),
        "loss_rate": summary["loss_rate"],
        "every_packet_late": summary.get("every_packet_late", float("nan")),
    }


def fits(ns: np.ndarray, y: np.ndarray) -> str:
    b, a = np.polyfit(ns, y, 1)
    k = np.polyfit(np.log(ns), np.log(y), 1)[0]
    return f"{a:.4g} + {b:.4g} N (exponent {k:.2f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=NS)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenario", default="S2")
    args = ap.parse_args()
    print(f"{args.scenario}, nominal, seed 0, 200 s; time best of {args.repeat}; memory: peak "
          "allocated (tracemalloc)")  # fmt: skip
    print("  N | comm-only s | plant s | comm MiB | plant MiB | loss rate | every packet late")
    rows = []
    for n in args.n:
        r = measure(args.scenario, n, args.repeat)
        rows.append(r)
        late = r["every_packet_late"]
        print(f"{n:3d} | {r['comm_s']:11.4f} | {r['plant_s']:7.3f} | {r['comm_mib']:8.1f} | "
              f"{r['plant_mib']:9.1f} | {r['loss_rate']:9.3f} | {late}")  # fmt: skip
    ns = np.array(args.n, dtype=float)
    if ns.size >= 2:
        print("fitted growth:")
        for key, label in (("comm_s", "comm-only s"), ("plant_s", "plant s"),
                           ("comm_mib", "comm MiB"), ("plant_mib", "plant MiB")):  # fmt: skip
            print(f"  {label:12s} {fits(ns, np.array([r[key] for r in rows]))}")


if __name__ == "__main__":
    main()
