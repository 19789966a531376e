"""Which vector form ``SamplingPeriod-v0``'s ``make_vec`` gives: the batched compiled form only
where it computes what the single environment does, else one process per environment.

The batched form keeps one shared controller state and runs the parametric channel with a
leader schedule drawn in advance; a per-robot handover (253 of 350 steps differed before it
was refused) or ns-3 (it ran the parametric channel instead) goes to :class:`ParallelVecEnv`.
"""

from __future__ import annotations

import gymnasium as gym
import pytest

import carrynet.gym  # noqa: F401  (registers the environments)
from carrynet.gym.batched import SamplingPeriodVecEnv
from carrynet.gym.parallel import ParallelVecEnv

SAMPLING_ID = "carrynet/SamplingPeriod-v0"


@pytest.mark.parametrize(
    ("overrides", "kind"),
    [
        ({}, SamplingPeriodVecEnv),
        ({"leadership.handover": "per_robot"}, ParallelVecEnv),
        ({"leadership.policy": "airtime_deficit"}, ParallelVecEnv),
    ],
)
def test_make_vec_gives_the_batched_form_only_where_it_is_exact(overrides, kind):
    env = gym.make_vec(SAMPLING_ID, num_envs=2, scenario="S2", overrides=overrides)
    try:
        assert type(env) is kind
    finally:
        env.close()


def test_the_batched_form_refuses_ns3():
    with pytest.raises(ValueError, match=r"network.simulator='ns3': the batched form runs the"):
        SamplingPeriodVecEnv(2, "S1", profile="nominal-ns3",
                             overrides={"network.simulator": "ns3"})  # fmt: skip
