"""A sampling policy of your own: additive-increase / multiplicative-decrease of the rate.

Registered by name, it runs through carrynet's plain event loop (the compiled kernel covers
the built-in policies only); the three methods are the whole interface.

    python examples/custom_sampling.py
"""

import carrynet
from carrynet.sampling import register_sampling


class AIMD:
    """Every K frames: back off (T_s x 1.5) when the delay estimate exceeds the target,
    else speed up by one slot; bounded by [T_min, T_max]."""

    def __init__(self, cfg):
        s = cfg.sampling
        self.t_min, self.t_max, self.target = s.t_min_s, s.t_max_s, s.target_s
        self.slot = cfg.tdma.slot_s
        self.tick_s = s.k_frames * cfg.frame_s  # how often on_tick is called
        self.min_period_s = self.t_min  # lets carrynet size its random draws
        self.period = s.t_fixed_s
        self.dhat = None

    def initial_period_s(self):
        return self.period

    def on_delay(self, t_s, delay_s):
        self.dhat = delay_s if self.dhat is None else 0.7 * self.dhat + 0.3 * delay_s

    def on_tick(self, t_s):
        if self.dhat is not None:
            grown = self.period * 1.5 if self.dhat > self.target else self.period - self.slot
            self.period = min(self.t_max, max(self.t_min, grown))
        return self.period


register_sampling("aimd", AIMD)

res = carrynet.run("S1", seed=1, comm_only=True, overrides={"sampling.policy": "aimd"})
ref = carrynet.run("S1", seed=1, comm_only=True)
for name, r in (("AIMD", res), ("FF+PI", ref)):
    s = r.summary
    print(
        f"{name}: loss {s['loss_rate']:.3f}, mean T_s {s['mean_ts_s']:.4f} s, "
        f"J_combined {s['J_combined']:.4f}"
    )
