"""The batched comm-only form keeps one controller state for the whole team: with another
``leadership.handover`` it gave other numbers than the single environment (from the first
handover on), so it refuses it; the single environment runs it."""

from __future__ import annotations

import numpy as np
import pytest

from carrynet.gym import SamplingPeriodEnv, SamplingPeriodVecEnv


@pytest.mark.parametrize("mode", ["per_robot", "reset"])
def test_the_batched_form_refuses_a_per_robot_controller_state(mode):
    ov = {"leadership.handover": mode}
    with pytest.raises(ValueError, match=rf"leadership.handover='{mode}'.*SyncVectorEnv"):
        SamplingPeriodVecEnv(2, "S2", horizon_s=20.0, overrides=ov)
    env = SamplingPeriodEnv("S2", horizon_s=20.0, overrides=ov)  # the single one runs it
    obs, _ = env.reset(seed=3)
    assert np.isfinite(env.step(np.array([0.05]))[1])


def test_the_batched_form_runs_the_shared_state():
    env = SamplingPeriodVecEnv(2, "S2", horizon_s=20.0,
                               overrides={"leadership.handover": "shared"})  # fmt: skip
    obs, _ = env.reset(seed=3)
    assert obs.shape[0] == 2
