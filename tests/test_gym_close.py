"""A closed environment cannot be stepped: ``step`` (and ``reset``) after ``close`` raise
instead of running on released state."""

from __future__ import annotations

import pytest

from carrynet.gym import LeadershipEnv, SamplingPeriodEnv, SamplingPeriodVecEnv


@pytest.mark.parametrize("make", [lambda: SamplingPeriodEnv("S0", horizon_s=10.0),
                                  lambda: LeadershipEnv(horizon_s=10.0)])  # fmt: skip
def test_step_after_close_raises(make):
    env = make()
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(env.action_space.sample())
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)
    env.close()  # closing twice is harmless


def test_the_batched_env_step_after_close_raises():
    env = SamplingPeriodVecEnv(2, "S0", horizon_s=10.0)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(env.action_space.sample())
