"""Benchmark of the event-triggered policy with the plant: its closed loop against an S1
plant run and bare MuJoCo stepping, in the same run.

Run: ``python bench/event.py [--n 4 12] [--repeat 3] [--reference]``.

For each team size N, on the full mission (200 s at 1 ms = 200000 steps), nominal profile:

- floor: the payload and N robots with the same joints, masses, drag and 1 ms step, but no
  coupling (bodies, joints and damping only), stepped by one bare ``mujoco.mj_step(m, d,
  nstep=200000)`` with zero force (as ``bench/plant.py``);
- S1: ``run_config(scenario_config("S1", n_robots=N))`` with the plant (open loop: the
  compiled network kernel, then the plant in one pass; summary and trace table included);
- event: the same with ``sampling.policy = "event_triggered"`` (the closed loop, compiled
  where every part has a compiled form);
- with ``--reference``: the event-triggered run in the plain closed loop (the reference,
  ``cosimulate(..., reference=True)`` where it exists).

Every time is the best of ``--repeat`` rounds, each round running every measurement of that
N once (interleaved, so a slow spell of the shared machine hits all alike); compilation is
excluded by a warm-up run. Ratios are to the S1 run and to the floor of the same N.
"""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Callable

from carrynet.api import run_config
from carrynet.cosim import Plants, cosimulate
from carrynet.scenarios import scenario_config
from floor import Stepper, floor_model, interleaved

TARGET = 1.5  # event-triggered run / S1 run


def measure_n(n_robots: int, repeat: int, reference: bool) -> dict[str, float]:
    s1 = scenario_config("S1", n_robots=n_robots)
    ev = s1.with_overrides({"sampling.policy": "event_triggered"})
    n_steps = int(round(s1.horizon_s / s1.plant.timestep_s))
    plants = Plants()
    fns: dict[str, Callable[[], object]] = {
        "floor": Stepper(floor_model(s1), n_steps),
        "S1": lambda: run_config(s1, plants=plants),
        "event": lambda: run_config(ev, plants=plants),
    }
    if reference and "reference" in inspect.signature(cosimulate).parameters:
        fns["event_reference"] = lambda: cosimulate(ev, plants=plants, reference=True)
    for key, fn in fns.items():  # warm-up: compilation and the plants
        if key != "floor":
            fn()
    return interleaved(fns, repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[4, 12])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--reference", action="store_true", help="also the plain closed loop")
    args = ap.parse_args()
    print("200 s mission at 1 ms, nominal; times in s (best of --repeat), ratios in the same run")
    print("  N | floor s | S1 s (x floor) | event s (x floor) | event / S1 | reference s")
    worst = 0.0
    for n in args.n:
        r = measure_n(n, args.repeat, args.reference)
        f, ratio = r["floor"], r["event"] / r["S1"]
        worst = max(worst, ratio)
        ref = f"{r['event_reference']:.3f}" if "event_reference" in r else "-"
        print(
            f"{n:3d} | {f:7.3f} | {r['S1']:6.3f} ({r['S1'] / f:4.2f}x) | "
            f"{r['event']:7.3f} ({r['event'] / f:5.2f}x) | {ratio:9.2f}x | {ref}"
        )
    verdict = "met" if worst <= TARGET else "NOT met"
    print(f"target event / S1 <= {TARGET}: worst {worst:.2f}x ({verdict})")


if __name__ == "__main__":
    main()
