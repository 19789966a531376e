"""A MAC of your own: slotted ALOHA, compiled, in about 40 lines.

Slots of ``frame.slot_s`` (4 ms) on a global grid. The leader's packet waits for the next slot
boundary, then in each slot it sends with probability ``p``; each of the other N-1 robots sends
its own traffic in that slot with the same ``p``, and the leader's attempt succeeds only when
none of them sends (a collision erases it). The textbook figures: per-attempt success
``(1 - p)^(N-1)``; the attempt falls in slot ``k`` of a geometric law with mean ``1/p``.

Use it as a plugin (it registers ``mac.name = "slotted_aloha"`` when imported):

    carrynet run S0 --plugin examples/slotted_aloha.py --set mac.name=slotted_aloha \\
        --set mac.params.p=0.3 --comm-only

or run this file to compare simulation and textbook:

    python examples/slotted_aloha.py
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from carrynet.net.mac import MacBase, register_mac
from carrynet.net.packets import DELIVERED, DROPPED, ERASED
from carrynet.params import Params, param
from carrynet.rng import stream


@dataclass(frozen=True)
class AlohaParams(Params):
    p: float = param(0.2, 0.0, 1.0, lo_open=True, doc="send probability per slot")
    max_slots: int = param(10_000, 1, 10**9, doc="slots before a packet is dropped")


class AlohaConsts(NamedTuple):
    p: float
    max_slots: int


@njit  # no cache=True: this file is loaded under more than one module name
def aloha_transmit(ctx, c, draws):
    """draws = [k, u_1 .. u_{N-1}]: the slot of the attempt (1 = the first slot) and the other
    robots' uniforms; robot i sends in that slot iff u_i < p."""
    k = int(draws[0])
    if k > c.max_slots:
        return np.nan, np.nan, 0.0, DROPPED
    first_ns = -((-ctx.t_ns) // ctx.slot_ns) * ctx.slot_ns  # next slot boundary at or after t
    tx_ns = first_ns + (k - 1) * ctx.slot_ns
    status = DELIVERED
    for i in range(1, ctx.n_robots):
        if draws[i] < c.p:
            status = ERASED  # another robot sent in the same slot
    return tx_ns * 1e-9, (tx_ns - ctx.t_ns) * 1e-9, 0.0, status


class SlottedAloha(MacBase):
    Params = AlohaParams
    compiled = aloha_transmit

    def constants(self, params, cfg):
        return AlohaConsts(params.p, params.max_slots)

    def draws(self, params, cfg, capacity):
        k = stream(cfg.seed, "aloha.slot").geometric(params.p, capacity).astype(np.float64)
        others = stream(cfg.seed, "aloha.others").random((capacity, cfg.n_robots - 1))
        return np.column_stack((k, others))


register_mac("slotted_aloha", SlottedAloha())


if __name__ == "__main__":
    import carrynet
    from carrynet.profiles import Phase

    p, n = 0.3, 4
    ov = {"mac.name": "slotted_aloha", "mac.params.p": p, "channel.p_loss": 0.0}
    cfg = carrynet.scenario_config("S0", n_robots=n, overrides=ov)
    cfg = cfg.with_phases([Phase(0.0, 0.0, 0.0, 0.001, 0.0)])  # no channel loss: MAC alone
    res = carrynet.run(cfg, seed=1, comm_only=True)
    pk = res.packets
    first = np.ceil(pk.gen_time_s / 0.004 - 1e-9) * 0.004
    k = np.rint((pk.tx_time_s - first) / 0.004) + 1
    collided = (pk.status == "erased").mean()
    print(f"slotted ALOHA, p = {p}, N = {n}: {len(pk)} packets")
    print(f"  mean attempt slot {k.mean():.3f}   (textbook 1/p = {1 / p:.3f})")
    q = (1 - p) ** (n - 1)
    print(f"  attempt success   {1 - collided:.3f}   (textbook (1-p)^(N-1) = {q:.3f})")
    print(f"  loss rate {res.summary['loss_rate']:.3f}, J_combined {res.summary['J_combined']:.4f}")
