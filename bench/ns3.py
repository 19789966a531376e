"""Benchmark of ns-3 as the network: a 200 s S1 episode with the plant under ns-3, as a ratio to
the same episode with the parametric channel, measured in the same run.

Run: ``python bench/ns3.py [--n 4 12] [--repeat 1] [--horizon-s 200] [--split] [--profile]
[--profile-n 4] [--profile-horizon-s T] [--comm-only] [--what-if]`` (``--n`` with no size: the
profile only).

- start: the process start ns-3 costs, measured apart: ``carrynet.net.ns3.runtime.load()``
  (the ``ns3`` import, in which cling compiles ns-3's headers, and carrynet's C++ helper), paid
  once per worker process;
- floor, for each team size N: ``run_config(S1 at N, plants=...)`` with the parametric channel
  (the compiled network kernel, then the plant open loop; compilation excluded by a warm-up);
- ns-3: the same configuration with ``network.simulator = "ns3"`` and profile
  ``nominal-ns3`` (the closed loop over ns-3 with the plant, in blocks of windows from one
  position update to the next, every 100 ms; the plant and compiled parts warmed up by a
  10 s episode), and with ``--comm-only`` the same without the plant (fixed positions),
  which separates the plant's share;
- ``--split``: one more ns-3 episode per N with ns-3's own simulation (the helper's
  ``SendAndRun``: the queued sends, then the run) timed apart in CPU time, against the
  parametric floor: the part no change of carrynet's loop can remove while the packet log
  stays the same;
- ``--what-if``: ns-3's own simulation of comm-only episodes under other loads than
  ``nominal-ns3``'s (none; the congested phase's 4.5 Mbit/s from 2 interferers instead of
  4): what the cost is made of, not a default (it would change every validation number);
- ``--profile``: cProfile of one ns-3 episode at the first N, its time split into ns-3's own
  simulation (the helper's ``SendAndRun``), the receptions handed back to Python, the plant,
  and the rest of the loop.

Every time is the best of ``--repeat`` rounds, wall and process CPU time (the CPU time is
what the ratio uses: the machine is shared, and ns-3 runs in this process). Target: ns-3 at
most 10x the parametric episode at N = 4.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from collections.abc import Callable
from pathlib import Path

from carrynet.api import run_config
from carrynet.config import RunConfig
from carrynet.cosim import Plants
from carrynet.net.ns3 import runtime, topology
from carrynet.scenarios import scenario_config

# ``python bench/ns3.py`` puts bench/ first on the path, where this file would shadow the ns3
# package that ns-3's bindings import (at runtime.load()): drop it
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]


def timed(repeat: int, fn: Callable[[], object]) -> tuple[float, float]:
    """Best ``(wall_s, cpu_s)`` of ``repeat`` calls of ``fn``."""
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        best = min(best, (time.perf_counter() - w0, time.process_time() - c0))
    return best


def configs(n: int, horizon_s: float, ns3_over: dict | None = None) -> tuple[RunConfig, RunConfig]:
    """The parametric S1 at team size ``n`` and its ns-3 counterpart (with ``ns3_over``)."""
    over = {"mission.n_segments": int(round(horizon_s / 10.0))}
    param = scenario_config("S1", n_robots=n, overrides=over)
    over3 = {**over, "network.simulator": "ns3", **(ns3_over or {})}
    ns3 = scenario_config("S1", n_robots=n, profile="nominal-ns3", overrides=over3)
    return param, ns3


#: ``--what-if``: the nominal-ns3 load phases of other designs (not defaults: they would change
#: every validation number), to tell what ns-3's own cost is made of.
WHAT_IF = {
    "nominal-ns3 (2, 4, 2 interferers)": None,
    "no interferers": [{"start_s": 0.0, "interferers": 0, "load_mbps": 0.0, "name": "good"}],
    "congested by 2 interferers (same 4.5 Mbit/s)": [
        {"start_s": 0.0, "interferers": 2, "load_mbps": 0.5, "name": "good"},
        {"start_s": 60.0, "interferers": 2, "load_mbps": 4.5, "name": "congested"},
        {"start_s": 120.0, "interferers": 2, "load_mbps": 0.5, "name": "recovery"},
    ],
}


def what_if(n: int, horizon_s: float, floor_cpu_s: float) -> None:
    """ns-3's own CPU time (``SendAndRun``) of a comm-only episode under each load of
    :data:`WHAT_IF`, against the parametric floor ``floor_cpu_s`` (the episode with the plant)."""
    for name, phases in WHAT_IF.items():
        cfg = configs(n, horizon_s, {} if phases is None else {"network.ns3.phases": phases})[1]
        total, own = ns3_own_cpu(cfg, None, comm_only=True)
        print(
            f"       what-if comm-only N={n} {name}: ns-3's own {own:6.2f} s = "
            f"{own / floor_cpu_s:5.1f}x the parametric (episode {total:.2f} s)",
            flush=True,
        )


def ns3_own_cpu(cfg: RunConfig, plants: Plants | None, comm_only: bool = False
                ) -> tuple[float, float]:  # fmt: skip
    """``(episode, ns-3)`` CPU seconds of one ns-3 episode, ns-3's own simulation timed around
    each call of the helper's ``SendAndRun`` (the built episode wrapped: without cProfile's
    distortion of the Python share)."""
    real, spent = topology.build, [0.0]

    class Timed:
        def __init__(self, ep: object) -> None:
            self.ep = ep

        def __getattr__(self, name: str) -> object:
            return getattr(self.ep, name)

        def SendAndRun(self, n_sends: int, t_ns: int) -> int:  # noqa: N802 - the C++ name
            c0 = time.process_time()
            try:
                return self.ep.SendAndRun(n_sends, t_ns)
            finally:
                spent[0] += time.process_time() - c0

    topology.build = lambda *a: Timed(real(*a))
    try:
        total = timed(1, lambda: run_config(cfg, plants=plants, comm_only=comm_only))[1]
    finally:
        topology.build = real
    return total, spent[0]


#: The functions of most own time that the profile lists.
TOP = 15
#: How a profiled episode's time is split: (part, substrings of the profiled function names).
PARTS = (
    ("ns-3 simulation (SendAndRun)", ("SendAndRun", "_run_ns3")),
    ("receptions to Python", ("_receive", "_take", "take_receptions", "CopyReceptions",
                              "plantloop.py:add", "plantloop.py:reserve")),
    ("commands (newest packet per robot)", ("window_commands", "robot_commands", "_available",
                                            "newest_generation_s", "_fill_commands")),
    ("packet log (tail per window, final)", ("tail_outcomes", "summarize_receivers",
                                             "loop.py:log")),
    ("plant (MuJoCo)", ("physics/", "mujoco")),
)  # fmt: skip


def profile_split(cfg: RunConfig, plants: Plants) -> list[tuple[str, float]]:
    """cProfile one ns-3 episode; the own (tottime) seconds of each part of :data:`PARTS`,
    the rest, and the total."""
    prof = cProfile.Profile()
    prof.enable()
    run_config(cfg, plants=plants)
    prof.disable()
    st = pstats.Stats(prof)
    shares = dict.fromkeys([p for p, _ in PARTS], 0.0)
    total = rest = 0.0
    for (file, _, name), (_, _, tt, _, _) in st.stats.items():
        total += tt
        key = f"{file}:{name}"
        for part, needles in PARTS:
            if any(s in key for s in needles):
                shares[part] += tt
                break
        else:
            rest += tt
    top = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:TOP]
    for (file, line, name), (_, nc, tt, ct, _) in top:
        print(f"    {tt:8.2f} s own {ct:8.2f} s cum {nc:9d} calls  {Path(file).name}:{line} {name}")
    return [*shares.items(), ("rest of the loop (generation, events, metrics)", rest),
            ("total (profiled)", total)]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="*", default=[4, 12], help="team sizes (none: none)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--horizon-s", type=float, default=200.0)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--profile-n", type=int, default=4, help="team size of the profiled episode")
    ap.add_argument("--profile-horizon-s", type=float, default=None,
                    help="its mission (default --horizon-s)")  # fmt: skip
    ap.add_argument("--comm-only", action="store_true", help="also ns-3 without the plant")
    ap.add_argument("--split", action="store_true",
                    help="also one episode with ns-3's own simulation timed apart")  # fmt: skip
    ap.add_argument("--what-if", action="store_true",
                    help="also ns-3's own cost comm-only under other loads (WHAT_IF)")  # fmt: skip
    args = ap.parse_args()

    w0, c0 = time.perf_counter(), time.process_time()
    runtime.load()
    start = (time.perf_counter() - w0, time.process_time() - c0)
    print(f"start (ns-3 import + helper, once per process): {start[0]:.1f} s wall, "
          f"{start[1]:.1f} s CPU")  # fmt: skip
    plants = Plants()
    for n in args.n:
        param, ns3 = configs(n, args.horizon_s)
        run_config(param, plants=plants)  # warm-up: compiled kernel and plant
        short = configs(n, 10.0)[1]  # warm-up of the ns-3 loop and the closed-loop plant
        run_config(short, plants=plants)
        floor = timed(args.repeat, lambda p=param: run_config(p, plants=plants))
        with_plant = timed(args.repeat, lambda c=ns3: run_config(c, plants=plants))
        line = (f"N={n:2d}: parametric {floor[1]:7.2f} s CPU ({floor[0]:.2f} wall) | ns-3 "
                f"{with_plant[1]:7.2f} s CPU ({with_plant[0]:.2f} wall) = "
                f"{with_plant[1] / floor[1]:5.1f}x")  # fmt: skip
        if args.comm_only:
            comm = timed(args.repeat, lambda c=ns3: run_config(c, comm_only=True))
            line += f" | ns-3 comm-only {comm[1]:7.2f} s CPU = {comm[1] / floor[1]:5.1f}x"
        print(line, flush=True)
        if args.split:
            total, own = ns3_own_cpu(ns3, plants)
            rest = total - own
            print(f"       split (one more episode, {total:.2f} s CPU): ns-3's own simulation "
                  f"{own:7.2f} s = {own / floor[1]:5.1f}x the parametric, the rest "
                  f"{rest:7.2f} s = {rest / floor[1]:5.1f}x", flush=True)  # fmt: skip
        if args.what_if:
            what_if(n, args.horizon_s, floor[1])
    if args.profile:
        n, horizon = args.profile_n, args.profile_horizon_s or args.horizon_s
        cfg = configs(n, horizon)[1]
        if not args.n:  # nothing measured before: warm the plant and the loop up first
            run_config(configs(n, 10.0)[1], plants=plants)
        print(f"profile of one ns-3 episode at N={n}, {horizon:g} s (own time, s):")
        for part, sec in profile_split(cfg, plants):
            print(f"  {part:48s} {sec:8.2f}")


if __name__ == "__main__":
    main()
