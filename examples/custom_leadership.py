"""A leadership policy of your own: a fresh random order of all robots every N epochs.

Random like the paper's S2, but every robot leads exactly once per cycle, so airtime stays
fair at any team size (compare Jain at N=12 with S2's uniform draws).

    python examples/custom_leadership.py
"""

import numpy as np

import carrynet
from carrynet.net.leadership import register_leadership


@register_leadership("shuffled_cycles")
def shuffled_cycles(n_epochs, n_robots, cfg, rng):
    cycles = -(-n_epochs // n_robots)
    order = np.concatenate([rng.permutation(n_robots) for _ in range(cycles)])
    return order[:n_epochs]


for policy in ("random", "shuffled_cycles", "round_robin"):
    res = carrynet.run(
        "S2", n_robots=12, seed=1, comm_only=True, overrides={"leadership.policy": policy}
    )
    print(f"{policy}: Jain {res.summary['jain']:.3f}, Gini {res.summary['gini']:.3f}")
