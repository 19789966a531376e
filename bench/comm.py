"""Communication-only episodes per second (200 s, N=4): built-in parts, a user MAC written the
documented way, and the plain reference loop, all measured in one run.

    python bench/comm.py [--episodes 400] [--plugin FILE ...] [--mac NAME]

``--plugin FILE`` loads your parts (a ``.py`` file or a module, repeatable, as ``carrynet
--plugin``) and ``--mac NAME`` names the MAC to time against the built-in TDMA (default: the
slotted ALOHA of ``examples/slotted_aloha.py``, loaded when no ``--plugin`` is given). A name
that is not a registered MAC, or a plugin that does not load, is one line on stderr, exit 2.

Each episode is what ``carrynet run S2 --comm-only`` does minus printing: the network (draws,
leader schedule, event loop) and the communication metrics. Rows:

- S2 (TDMA, FF+PI, random rotation), built-in parts, compiled kernel;
- S0 (TDMA, fixed period) and Baseline (CSMA), built-in, compiled;
- S0 with the user MAC (``--mac``; by default the slotted ALOHA of
  ``examples/slotted_aloha.py``, compiled the documented way with an ``@njit`` transmit
  function), against S0 with TDMA;
- S2 in the plain reference loop, the floor that the compiled path is checked against.

Targets: built-ins >= 1,000 episodes/s; the user MAC >= 50 % of the built-in TDMA's speed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from carrynet.errors import ConfigError
from carrynet.metrics import comm_metrics
from carrynet.net.network import simulate_network
from carrynet.parts import registry
from carrynet.plugins import load_plugins
from carrynet.scenarios import scenario_config

ALOHA = Path(__file__).resolve().parents[1] / "examples" / "slotted_aloha.py"


def load_user_mac(plugins: list[str], mac: str | None) -> str:
    """Load ``plugins`` (the slotted-ALOHA example when none) and return the MAC to time:
    ``mac``, or ``slotted_aloha`` by default. :class:`ConfigError` when it is not registered."""
    load_plugins(plugins or [str(ALOHA)])
    name = mac or "slotted_aloha"
    macs = registry("mac").names()
    if name not in macs:
        raise ConfigError(f"--mac {name}: not a registered MAC (registered: {', '.join(macs)})")
    return name


def episodes_per_s(scenario: str, n: int, reference: bool = False, **ov) -> float:
    """Best of three passes over ``n`` seeds."""
    cfgs = [scenario_config(scenario, seed=s, overrides=ov) for s in range(n)]
    simulate_network(cfgs[0], force_reference=reference)  # compile / warm up
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for cfg in cfgs:
            comm_metrics(simulate_network(cfg, force_reference=reference), cfg)
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--plugin", action="append", default=[], metavar="FILE",
                    help="a .py file or module that registers your MAC (repeatable)")  # fmt: skip
    ap.add_argument("--mac", default=None, metavar="NAME", help="the MAC to time (mac.name)")
    a = ap.parse_args()
    try:
        mac = load_user_mac(a.plugin, a.mac)
    except ConfigError as exc:
        print(f"bench/comm.py: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    n = a.episodes
    user_row = f"S0 with the user MAC {mac}"
    rows = {
        "S2 built-in (TDMA, FF+PI, random rotation)": episodes_per_s("S2", n),
        "S0 built-in (TDMA, fixed period)": episodes_per_s("S0", n),
        "Baseline built-in (CSMA, fixed period)": episodes_per_s("Baseline", n),
        user_row: episodes_per_s("S0", n, **{"mac.name": mac}),
        "S2 plain reference loop": episodes_per_s("S2", max(5, n // 40), reference=True),
    }
    for name, eps in rows.items():
        print(f"{name:48s} {eps:10,.0f} episodes/s")
    s2, tdma = (
        rows["S2 built-in (TDMA, FF+PI, random rotation)"],
        rows["S0 built-in (TDMA, fixed period)"],
    )
    user = rows[user_row]
    ref = rows["S2 plain reference loop"]
    print(f"built-ins >= 1,000 episodes/s: S2 {s2:,.0f} ({'met' if s2 >= 1000 else 'NOT met'})")
    print(
        f"user MAC / built-in TDMA: {user / tdma:.2f} "
        f"({'met' if user >= 0.5 * tdma else 'NOT met'}, target >= 0.50)"
    )
    print(f"compiled / plain reference (S2): {s2 / ref:,.0f}x")


if __name__ == "__main__":
    main()
