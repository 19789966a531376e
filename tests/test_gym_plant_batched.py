"""The batched form with the plant in one process (:class:`carrynet.gym.plant_batched.PlantVecEnv`,
threads over compiled steps) against ``SyncVectorEnv`` of the single environment: the same
observations, rewards, terminations, truncations and infos, step for step, bit for bit,
through autoresets and plant divergences; its compiled sums against NumPy's; its routing."""

from __future__ import annotations

import os

import gymnasium
import numpy as np
import pytest
from tests.test_gym_compiled import _same_steps

import carrynet.gym  # noqa: F401  (registers the environments)
from carrynet.cosim import Plants
from carrynet.gym import ParallelVecEnv, PlantVecEnv, SamplingPeriodEnv
from carrynet.gym import plant_kernel as pk
from carrynet.gym.plant_batched import NotBatchable
from carrynet.metrics import force_imbalance, lyapunov

SAMPLING_ID = "carrynet/SamplingPeriod-v0"


@pytest.fixture(scope="module")
def plants():
    return Plants(8)


# ---- the compiled sums: NumPy's order, so NumPy's bits -----------------------------------------
@pytest.mark.parametrize("n_robots", [1, 2, 3, 4, 5, 6, 12, 17, 64])
def test_row_sums_equal_numpy_bit_for_bit(n_robots):
    # a sequential sum of 8 squares differs from NumPy's pairwise one in about half the rows
    # of such data (checked when this was written), so equality on 400 rows pins the order
    rng = np.random.default_rng(n_robots)
    scale = rng.uniform(1e-3, 1e3, size=(400, 1, 1))
    f, p, v = (rng.standard_normal((400, n_robots, 2)) * scale for _ in range(3))
    scratch = np.empty(2 * n_robots)
    imb = np.array([pk.force_imbalance_row(f[j], scratch) for j in range(400)])
    lya = np.array([pk.lyapunov_row(p[j], v[j], scratch) for j in range(400)])
    assert np.array_equal(imb, force_imbalance(f))
    assert np.array_equal(lya, lyapunov(p, v))
    assert np.array_equal(imb[:1], force_imbalance(f[:1]))  # one row as many


def test_pairwise_sum_by_hand():
    # 8 terms: ((x0+x1)+(x2+x3)) + ((x4+x5)+(x6+x7)); 1e16 + 1 + 1 ... shows the order:
    # ((1e16 + 1) + (1 + 1)) = 1e16 + 2 (1e16 + 1 rounds to 1e16, then + 2 is exact) and
    # the second half 0, so 1e16 + 2; a sequential sum gives 1e16 (each + 1 is lost)
    x = np.array([1e16, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert pk.pairwise_sum(x, 0, 8) == 1e16 + 2.0
    assert pk.pairwise_sum(x, 0, 4) == 1e16  # below 8 terms: in order
    assert pk.pairwise_sum(np.arange(20.0), 0, 20) == 190.0


# ---- the batched form against SyncVectorEnv ----------------------------------------------------
def _compare(sync, vec, steps, seed=11):
    try:
        _same_steps(sync.reset(seed=seed), vec.reset(seed=seed))
        sync.action_space.seed(2)
        for _ in range(steps):
            a = sync.action_space.sample()
            _same_steps(sync.step(a), vec.step(a))
    finally:
        vec.close()


CASES = [
    ({"scenario": "S1", "horizon_s": 10.0, "reward_weights": {"J_imb": 1e-6, "V": 1.0}}, 3, 2),
    ({"scenario": "S2", "profile": "harsh", "action_type": "discrete", "observe_phase": True,
      "horizon_s": 10.0}, 2, 1),
    ({"scenario": "S1", "horizon_s": 10.0,
      "overrides": {"leadership.policy": "airtime_deficit"}}, 3, 2),
    # the guard trips near 10 s in some episodes: a divergence inside a batch step
    ({"scenario": "S1", "horizon_s": 20.0, "overrides": {"plant.max_formation_error_m": 8e-4}},
     3, 2),
]  # fmt: skip


@pytest.mark.parametrize(("kw", "n", "threads"), CASES)
def test_plant_vec_env_equals_sync_vector_env_step_for_step(kw, n, threads, plants):
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: SamplingPeriodEnv(comm_only=False, plants=plants, **kw)] * n
    )
    vec = PlantVecEnv(n, comm_only=False, plants=plants, threads=threads, **kw)
    assert vec._threads == threads
    steps = 230 if kw["horizon_s"] == 20.0 else 120  # through the end of the first episodes
    _compare(sync, vec, steps)


FULL = os.environ.get("CARRYNET_FULL") == "1"


@pytest.mark.slow
def test_whole_episodes_equal_sync_vector_env(plants):
    # CARRYNET_FULL=1: the mission's 200 s (1960 decisions) and on into the next episode;
    # by default two 10 s segments (195 decisions) and on
    horizon = None if FULL else 20.0
    steps = 2000 if FULL else 230
    kw = {"scenario": "S2", "horizon_s": horizon, "reward_weights": {"J_imb": 1e-6, "V": 0.5}}
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: SamplingPeriodEnv(comm_only=False, plants=plants, **kw)] * 4
    )
    vec = PlantVecEnv(4, comm_only=False, plants=plants, threads=2, **kw)
    _compare(sync, vec, steps, seed=5)


def test_plant_divergence_ends_the_episode_in_the_batch(plants):
    kw = {"horizon_s": 20.0, "overrides": {"plant.max_formation_error_m": 8e-4}}
    vec = PlantVecEnv(2, comm_only=False, plants=plants, **kw)
    try:
        vec.reset(seed=11)
        ends = []
        for _ in range(200):
            _, _, term, _, info = vec.step(np.full((2, 1), 0.12))
            if term.any():
                ends.extend(info["termination"][term].tolist())
        assert "plant_diverged" in ends
    finally:
        vec.close()


def test_make_vec_gives_the_threaded_form_with_the_plant(plants):
    vec = gymnasium.make_vec(SAMPLING_ID, num_envs=2, vectorization_mode="vector_entry_point",
                             comm_only=False, horizon_s=10.0, plants=plants)  # fmt: skip
    try:
        assert type(vec) is PlantVecEnv
    finally:
        vec.close()
    ref = gymnasium.make_vec(SAMPLING_ID, num_envs=2, vectorization_mode="vector_entry_point",
                             comm_only=False, horizon_s=10.0, reference=True)  # fmt: skip
    try:
        assert type(ref) is ParallelVecEnv  # the plain closed loop: one process per core
    finally:
        ref.close()


def test_plant_vec_env_refuses_what_it_cannot_step(plants):
    with pytest.raises(ValueError, match="comm_only must be False"):
        PlantVecEnv(2, horizon_s=10.0)
    with pytest.raises(ValueError, match="reference=True"):
        PlantVecEnv(2, comm_only=False, reference=True)
    with pytest.raises(NotBatchable, match="compiled closed loop"):
        PlantVecEnv(2, comm_only=False, plants=plants, overrides={"plant.coupling": "actuators"})
    with pytest.raises(ValueError, match="threads=0"):
        PlantVecEnv(2, comm_only=False, threads=0)


def test_plant_vec_env_step_before_reset_and_after_close_raise(plants):
    vec = PlantVecEnv(2, comm_only=False, plants=plants, horizon_s=10.0)
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(np.full((2, 1), 0.05))
    vec.reset(seed=0)
    vec.step(np.full((2, 1), 0.05))
    vec.close()
    with pytest.raises(RuntimeError, match="closed"):
        vec.step(np.full((2, 1), 0.05))
    vec.close()  # twice is harmless
