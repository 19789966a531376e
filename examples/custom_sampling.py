"""A sampling policy of your own: additive-increase / multiplicative-decrease of the period,
with its own parameters (``[sampling.params]``, ``--set sampling.params.backoff=2``).

Plain Python (``compiled = None``), so it runs in carrynet's reference event loop; write
``tick`` as a module-level ``@njit`` function ``tick(t_s, dhat_s, state, consts)`` and set
``compiled`` to it to run it in the compiled kernel (``docs/extending.md`` shows it).

    python examples/custom_sampling.py
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

import carrynet
from carrynet.net.sampling import SamplingBase, register_sampling
from carrynet.params import Params, param


@dataclass(frozen=True)
class AimdParams(Params):
    target_s: float = param(0.06, 0.0, None, lo_open=True, doc="delay estimate to stay under")
    backoff: float = param(1.5, 1.0, None, doc="period multiplier when over target")


class AimdConsts(NamedTuple):
    target_s: float
    backoff: float
    slot_s: float
    t_min_s: float
    t_max_s: float


class AIMD(SamplingBase):
    """Every K frames: back off (T_s x backoff) when the network's delay estimate exceeds
    the target, else speed up by one slot; bounded by [T_min, T_max]."""

    Params = AimdParams

    def tick_s(self, params, cfg):
        return cfg.sampling.k_frames * cfg.frame_s

    def constants(self, params, cfg):
        s = cfg.sampling
        return AimdConsts(params.target_s, params.backoff, cfg.frame.slot_s, s.t_min_s, s.t_max_s)

    def tick(self, t_s, dhat_s, state, consts, plant=None):
        target, backoff, slot, t_min, t_max = consts
        if not np.isnan(dhat_s):  # no estimate before the first arrival
            grown = state[0] * backoff if dhat_s > target else state[0] - slot
            state[0] = min(t_max, max(t_min, grown))
        return state[0]


register_sampling("aimd", AIMD())

if __name__ == "__main__":
    runs = {
        "AIMD x1.5": carrynet.run(
            "S1", seed=1, comm_only=True, overrides={"sampling.policy": "aimd"}
        ),
        "AIMD x2": carrynet.run(
            "S1",
            seed=1,
            comm_only=True,
            overrides={"sampling.policy": "aimd", "sampling.params.backoff": 2.0},
        ),
        "FF+PI": carrynet.run("S1", seed=1, comm_only=True),
    }
    for name, r in runs.items():
        s = r.summary
        print(
            f"{name}: loss {s['loss_rate']:.3f}, mean T_s {s['mean_ts_s']:.4f} s, "
            f"J_combined {s['J_combined']:.4f}"
        )
