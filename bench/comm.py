"""Communication-only episodes per second (200 s, N=4, S2), and the plain reference.

    python bench/comm.py [--episodes 400] [--scenario S2]

Prints episodes/s of the compiled path (network + communication metrics, what
``carrynet run S2 --comm-only`` does minus printing) and of the plain Python event loop in the
same process, and their ratio. Target: >= 500 episodes/s on a 2-core machine.
"""

from __future__ import annotations

import argparse
import time

from carrynet.experiments.scenarios import scenario_config
from carrynet.metrics import comm_metrics
from carrynet.network import simulate_network


def episodes_per_s(scenario: str, n: int, reference: bool) -> float:
    cfgs = [scenario_config(scenario, seed=s) for s in range(n)]
    simulate_network(cfgs[0], force_reference=reference)  # compile / warm up
    t0 = time.perf_counter()
    for cfg in cfgs:
        comm_metrics(simulate_network(cfg, force_reference=reference), cfg)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--scenario", default="S2")
    a = ap.parse_args()
    fast = episodes_per_s(a.scenario, a.episodes, reference=False)
    ref = episodes_per_s(a.scenario, max(5, a.episodes // 40), reference=True)
    print(
        f"{a.scenario} comm-only, 200 s, N=4: compiled {fast:,.0f} episodes/s, "
        f"plain reference {ref:,.1f} episodes/s, ratio {fast / ref:,.0f}x"
    )


if __name__ == "__main__":
    main()
