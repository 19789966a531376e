"""The environments with the plant in the compiled closed loop (:mod:`carrynet.closedloop`)
against the plain closed loop (``reference=True``): the same observations, rewards and infos,
step for step, bit for bit; and the batched form with the plant against ``SyncVectorEnv``."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

from carrynet.closedloop import CompiledClosedLoop
from carrynet.cosim import Plants
from carrynet.gym import LeadershipEnv, ParallelVecEnv, SamplingPeriodEnv


@pytest.fixture(scope="module")
def plants():
    return Plants(8)


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, float) and math.isnan(a):  # (a float or a NumPy float: the same value)
        return isinstance(b, float) and math.isnan(b)
    return a == b


def _run(env, actions, seed):
    """Observations, rewards and infos of one episode under ``actions(k)``."""
    out = [env.reset(seed=seed)]
    k = 0
    while True:
        obs, r, term, trunc, info = env.step(actions(k))
        out.append((obs, r, term, trunc, info))
        k += 1
        if term:
            return out


def _assert_same_episodes(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert all(_same(p, q) for p, q in zip(x, y, strict=True))


KW = {"comm_only": False, "horizon_s": 20.0}


@pytest.mark.parametrize("kw", [
    {"scenario": "S1", "reward_weights": {"J_imb": 1e-6, "V": 1.0}},
    {"scenario": "S2", "profile": "harsh", "action_type": "discrete", "observe_phase": True},
    {"scenario": "S1", "overrides": {"leadership.policy": "airtime_deficit"}},
    {"scenario": "S1", "overrides": {"plant.max_formation_error_m": 8e-4}},  # diverges at 10 s
])  # fmt: skip
def test_sampling_env_compiled_equals_plain(kw, plants):
    rng = np.random.default_rng(5)
    acts = rng.uniform(0.02, 0.13, 400)
    discrete = kw.get("action_type") == "discrete"
    pick = (lambda k: np.int64(int(acts[k] * 200) % 25)) if discrete else (
        lambda k: np.array([acts[k % 400]]))  # fmt: skip
    fast = SamplingPeriodEnv(**KW, **kw, plants=plants)
    plain = SamplingPeriodEnv(**KW, **kw, plants=plants, reference=True)
    a, b = _run(fast, pick, 3), _run(plain, pick, 3)
    assert isinstance(fast.run.closed, CompiledClosedLoop)
    assert not isinstance(plain.run.closed, CompiledClosedLoop)
    _assert_same_episodes(a, b)
    assert len(a) > 90  # about 98 decisions in 10 s (or fewer when the plant diverged)


def test_leadership_env_compiled_equals_plain(plants):
    kw = {"scenario": "S2", "comm_only": False, "horizon_s": 40.0, "plants": plants}
    a = _run(LeadershipEnv(**kw), lambda k: (3 * k + 1) % 4, 2)
    b = _run(LeadershipEnv(**kw, reference=True), lambda k: (3 * k + 1) % 4, 2)
    _assert_same_episodes(a, b)
    assert len(a) == 5  # the reset and 4 epochs of 10 s


# ---- the batched form with the plant: one process per core ------------------------------------
def _same_steps(a, b):
    for x, y in zip(a, b, strict=True):
        assert _same(x, y) if not isinstance(x, dict) else (
            x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x))  # fmt: skip


@pytest.mark.parametrize(("env_id", "kw", "n"), [
    ("carrynet/SamplingPeriod-v0", {"comm_only": False, "horizon_s": 10.0}, 3),
    ("carrynet/SamplingPeriod-v0", {"overrides": {"leadership.policy": "airtime_deficit"},
                                    "horizon_s": 10.0}, 2),
    ("carrynet/Leadership-v0", {"comm_only": False, "horizon_s": 20.0}, 3),
])  # fmt: skip
def test_parallel_equals_sync_vector_env_step_for_step(env_id, kw, n):
    sync = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(env_id, **kw).unwrapped] * n)
    par = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                             workers=2, **kw)  # fmt: skip
    assert isinstance(par, ParallelVecEnv)
    try:
        _same_steps(sync.reset(seed=11), par.reset(seed=11))
        sync.action_space.seed(2)
        steps = 120 if env_id.endswith("SamplingPeriod-v0") else 7  # through an autoreset
        for _ in range(steps):
            a = sync.action_space.sample()
            _same_steps(sync.step(a), par.step(a))
    finally:
        par.close()


def test_parallel_reports_a_worker_error():
    par = ParallelVecEnv(lambda: SamplingPeriodEnv(horizon_s=10.0), 2, workers=2)
    try:
        par.reset(seed=0)
        with pytest.raises(RuntimeError, match="ValueError: action"):
            par.step(np.array([[0.05], [np.nan]]))
    finally:
        par.close()
