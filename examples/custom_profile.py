"""A channel profile of your own: a long congestion with bursty extra loss, run comm-only.

python examples/custom_profile.py
"""

import carrynet
from carrynet.profiles import Phase, register_profile

register_profile(
    "long_congestion",
    [
        Phase(start_s=0.0, jitter_lo_s=0.0, jitter_hi_s=0.02, exp_mean_s=0.015, extra_loss=0.0),
        Phase(start_s=40.0, jitter_lo_s=0.05, jitter_hi_s=0.12, exp_mean_s=0.05, extra_loss=0.3),
        Phase(start_s=160.0, jitter_lo_s=0.0, jitter_hi_s=0.02, exp_mean_s=0.015, extra_loss=0.0),
    ],
)

for scenario in ("S0", "S1"):
    res = carrynet.run(scenario, profile="long_congestion", seed=1, comm_only=True)
    s = res.summary
    print(
        f"{scenario}: loss {s['loss_rate']:.3f}, mean T_s {s['mean_ts_s']:.4f} s, "
        f"J_combined {s['J_combined']:.4f}"
    )
