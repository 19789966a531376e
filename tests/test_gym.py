"""The Gymnasium environments (``carrynet.gym``, docs/gym.md): exact replay of ``carrynet run``
with the same seed, rewards that sum to ``-J_combined``, the batched form against
``SyncVectorEnv`` step for step, the closed loop with the plant, and the worked example."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import carrynet
from carrynet.config import RunConfig
from carrynet.cosim import ClosedLoop, Plants, cosimulate
from carrynet.gym import (
    LEADERSHIP_ID,
    SAMPLING_ID,
    FfpiPolicy,
    LeadershipEnv,
    SamplingPeriodEnv,
    SamplingPeriodVecEnv,
)
from carrynet.gym.options import align_periods_s
from carrynet.metrics import comm_metrics
from carrynet.net.episode import prepare
from carrynet.net.reference import ReferenceLoop
from carrynet.net.sampling import DelayAwareFFPI, align_period_s, ffpi_tick, register_sampling

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("J_D", "J_rate", "C_loss", "C_delay")


def _episode(env, policy, seed):
    """Run one episode; ``policy(obs, info) -> action``. Returns (obs, rewards, infos)."""
    obs, info = env.reset(seed=seed)
    out_obs, rewards, infos = [obs], [], [info]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs, info))
        assert not trunc
        out_obs.append(obs)
        rewards.append(r)
        infos.append(info)
        if term:
            return np.array(out_obs), np.array(rewards), infos


def _same(a, b) -> bool:
    """Equal, nan equal to nan."""
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


@pytest.fixture(scope="module")
def plants():
    return Plants()


# ---- registration, spaces, checker --------------------------------------------------------------
def test_registered_with_the_documented_spaces():
    env = gymnasium.make(SAMPLING_ID, scenario="S1", n_robots=4, horizon_s=20.0)
    u = env.unwrapped
    assert u.observation_names == ("dhat_s", "loss_recent", "ts_s", "segment_time_s")
    assert env.action_space.low[0] == 0.022 and env.action_space.high[0] == 0.12
    disc = gymnasium.make(SAMPLING_ID, action_type="discrete", observe_phase=True)
    assert disc.action_space.n == 25  # 0.024, 0.028, ..., 0.120 s
    assert disc.unwrapped.opts.periods_s[0] == 0.024 and disc.unwrapped.opts.periods_s[-1] == 0.12
    assert disc.unwrapped.observation_names[-1] == "phase"
    plant = gymnasium.make(SAMPLING_ID, comm_only=False, horizon_s=10.0)
    assert plant.unwrapped.observation_names[-2:] == ("formation_error_m", "command_age_s")
    lead = gymnasium.make(LEADERSHIP_ID, n_robots=8)
    assert lead.action_space.n == 8 and lead.observation_space.shape == (20,)


@pytest.mark.parametrize(
    "env_id, kw",
    [
        (SAMPLING_ID, {}),
        (SAMPLING_ID, {"action_type": "discrete", "observe_phase": True, "scenario": "Baseline"}),
        (LEADERSHIP_ID, {"horizon_s": 30.0}),
    ],
)
def test_passes_the_gymnasium_checker(env_id, kw):
    with warnings.catch_warnings():  # physical units: the Box is neither symmetric nor bounded
        warnings.filterwarnings("ignore", message=".*(symmetric|infinity).*")
        check_env(gymnasium.make(env_id, **kw).unwrapped)


# ---- exact replay of carrynet run ---------------------------------------------------------------
def test_the_fixed_period_reproduces_S0_exactly():
    env = SamplingPeriodEnv("S0")
    _, rewards, infos = _episode(env, lambda o, i: np.array([0.06]), seed=3)
    ref = carrynet.run("S0", seed=3, comm_only=True)
    assert ref.packets.equals(env.packet_log().to_frame())
    assert np.array_equal(ref.log.dhat_s, env.packet_log().dhat_s)
    got = infos[-1]["metrics"]
    for k in ("J_D", "J_rate", "C_loss", "C_delay", "J_combined", "jain", "loss_rate"):
        assert got[k] == ref.summary[k], k
    assert rewards.sum() == pytest.approx(-ref.summary["J_combined"], rel=1e-12, abs=1e-15)
    assert len(rewards) == int(200.0 / 0.102)  # one step per controller update


def test_ffpi_on_the_env_outputs_reproduces_S1_exactly():
    env = SamplingPeriodEnv("S1", profile="harsh")
    pol = FfpiPolicy(env.opts.cfg)
    _, rewards, infos = _episode(env, lambda o, i: pol(i), seed=5)
    ref = carrynet.run("S1", profile="harsh", seed=5, comm_only=True)
    log = env.packet_log()
    assert ref.packets.equals(log.to_frame())
    assert np.array_equal(ref.log.ts_time_s, log.ts_time_s)
    assert np.array_equal(ref.log.ts_s, log.ts_s)
    got = infos[-1]["metrics"]
    assert all(_same(got[k], ref.summary[k]) for k in got), "summary differs"
    assert rewards.sum() == pytest.approx(-ref.summary["J_combined"], rel=1e-12)


def test_rewards_sum_to_minus_each_part_of_J_combined_in_a_window():
    ov = {"metrics.window_start_s": 35.0, "metrics.window_end_s": 130.0}
    env = SamplingPeriodEnv("S2", horizon_s=150.0, overrides=ov,
                            reward_weights={"J_rate": 2.0, "C_delay": 0.5})  # fmt: skip
    rng = np.random.default_rng(1)
    _, rewards, infos = _episode(env, lambda o, i: rng.uniform(0.0, 0.2, 1), seed=2)
    m = comm_metrics(env.packet_log(), env.opts.cfg.replace(seed=2))
    for part in PARTS:
        total = sum(i[f"d{part}"] for i in infos[1:])
        assert total == pytest.approx(m[part], rel=1e-11, abs=1e-15), part
    weighted = m["J_D"] + 2.0 * m["J_rate"] + m["C_loss"] + 0.5 * m["C_delay"]
    assert rewards.sum() == pytest.approx(-weighted, rel=1e-11)
    assert any(i["action_clipped"] for i in infos[1:])


def test_reset_seed_gives_bit_identical_episodes():
    env = SamplingPeriodEnv("S2", horizon_s=20.0, observe_phase=True)
    acts = np.random.default_rng(0).uniform(0.02, 0.12, (200, 1))
    runs = []
    for seed in (11, 11, 12):
        obs, info = env.reset(seed=seed)
        out, k, done = [obs], 0, False
        while not done:
            obs, r, done, _, _ = env.step(acts[k])
            out.append(np.append(obs, r))
            k += 1
        runs.append((np.concatenate(out), env.packet_log().to_frame()))
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][1].equals(runs[1][1])
    assert not runs[0][1].equals(runs[2][1])
    # without a seed, the next run seeds come from the generator reset(seed=...) seeded
    seq = [env.reset(seed=4)[1]["run_seed"]] + [env.reset()[1]["run_seed"] for _ in range(2)]
    again = [env.reset(seed=4)[1]["run_seed"]] + [env.reset()[1]["run_seed"] for _ in range(2)]
    assert seq == again and seq[0] == 4 and len(set(seq)) == 3


def test_the_observation_is_what_the_leader_knows():
    env = SamplingPeriodEnv("S1", horizon_s=90.0, observe_phase=True, loss_window_s=2.0)
    obs, info = env.reset(seed=9)
    for _ in range(700):  # to t = 71.5 s, in the congested phase
        obs, _, _, _, info = env.step(np.array([0.05]))
    t = info["t_s"]
    assert obs[0] == info["dhat_s"] and obs[2] == 13 * 0.004  # 0.05 rounded up to 13 slots
    assert obs[3] == pytest.approx(t % 10.0) and obs[4] == 1.0
    # the loss among the packets whose deadline (D_max = 0.15 s) fell in the last 2 s
    gen_ns, t_ns = np.rint(env.packet_log().gen_time_s * 1e9), round(t * 1e9)
    sel = (gen_ns >= t_ns - 2_150_000_000) & (gen_ns < t_ns - 150_000_000)
    assert sel.sum() >= 38 and obs[1] == np.mean(env.packet_log().status[sel] != 0) > 0


# ---- bad input ----------------------------------------------------------------------------------
def test_actions_are_clipped_by_the_rule_or_refused():
    env = SamplingPeriodEnv("S1", horizon_s=10.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5]))
    assert info["period_s"] == 0.12 and info["action_clipped"]
    _, _, _, _, info = env.step(np.array([0.0301]))  # rounded up to whole slots, not clipped
    assert info["period_s"] == 8 * 0.004 and not info["action_clipped"]
    for bad in (np.array([np.nan]), np.array([0.05, 0.06]), "0.05", np.array([np.inf])):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    disc = SamplingPeriodEnv("S1", horizon_s=10.0, action_type="discrete")
    disc.reset(seed=0)
    assert disc.step(3)[4]["period_s"] == 9 * 0.004  # the 4th period: 9 slots
    for bad in (25, -1, 2.0, np.array([1])):
        with pytest.raises(ValueError, match=r"integer in \[0, 24\]"):
            disc.step(bad)
    p = np.random.default_rng(0).uniform(-0.1, 0.3, 2000)
    p = np.concatenate((p, np.arange(0, 0.14, 0.004)))
    assert np.array_equal(align_periods_s(p, 0.004, 0.022, 0.12),
                          [align_period_s(x, 0.004, 0.022, 0.12) for x in p])  # fmt: skip


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"scenario": "S9"}, "S9.*S0, S1, S2"),
        ({"profile": "stormy"}, "channel.profile.*harsh, nominal"),
        ({"action_type": "box"}, "action_type='box' is not one of continuous, discrete"),
        ({"horizon_s": 25.0}, "horizon_s=25.0 must be a whole number of mission segments"),
        ({"reward_weights": {"J_X": 1.0}}, r"reward_weights\['J_X'\].*J_D, J_rate"),
        ({"reward_weights": {"V": 1.0}}, "needs the plant"),
        ({"reward_weights": {"J_D": math.nan}}, "finite number"),
        ({"loss_window_s": 0.0}, r"loss_window_s=0.0 is out of range: allowed \(0, inf\)"),
        ({"comm_only": "yes"}, "comm_only='yes': expected True or False"),
        ({"n_robots": 1}, r"n_robots=1 is out of range: allowed \[2, 256\]"),
        ({"overrides": {"sampling.policy": "fixed"}}, "sets the sampling policy"),
        ({"overrides": {"sampling.kp": 1.0}}, "unknown setting 'sampling.kp'"),
    ],
)
def test_invalid_options_raise_value_error_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        SamplingPeriodEnv(**kw)


def test_stepping_an_ended_episode_is_refused():
    env = SamplingPeriodEnv("S1", horizon_s=10.0)
    _episode(env, lambda o, i: np.array([0.12]), seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.05]))


# ---- the batched compiled form ------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [
        {"scenario": "S1", "observe_phase": True},
        {"scenario": "S2", "action_type": "discrete", "profile": "harsh"},
        {"scenario": "Baseline", "overrides": {"channel.loss_model": "gilbert_elliott"}},
    ],
)
def test_batched_equals_sync_vector_env_step_for_step(kw):
    n, horizon = 3, 10.0  # 98 decisions an episode: the run crosses two autoresets
    sync = gymnasium.vector.SyncVectorEnv([lambda: SamplingPeriodEnv(horizon_s=horizon, **kw)] * n)
    batched = gymnasium.make_vec(SAMPLING_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                 horizon_s=horizon, **kw)  # fmt: skip
    assert isinstance(batched, SamplingPeriodVecEnv)
    assert batched.single_observation_space == sync.single_observation_space
    o1, i1 = sync.reset(seed=40)
    o2, i2 = batched.reset(seed=40)
    assert np.array_equal(o1, o2) and np.array_equal(i1["run_seed"], i2["run_seed"])
    sync.action_space.seed(1)
    for _ in range(230):
        a = sync.action_space.sample()
        s, b = sync.step(a), batched.step(a)
        for x, y in zip(s[:4], b[:4], strict=True):
            assert np.array_equal(x, y)
        assert np.array_equal(s[4]["run_seed"], b[4]["run_seed"])
        assert np.array_equal(s[4]["period_s"], b[4]["period_s"])


def test_batched_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="communication only"):
        SamplingPeriodVecEnv(2, comm_only=False)
    with pytest.raises(ValueError, match="num_envs"):
        SamplingPeriodVecEnv(0)
    env = SamplingPeriodVecEnv(2, horizon_s=10.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.array([[0.05], [np.nan]]))


# ---- with the plant -----------------------------------------------------------------------------
def test_with_the_plant_ffpi_reproduces_carrynet_run(plants):
    env = SamplingPeriodEnv("S1", comm_only=False, horizon_s=10.0, plants=plants,
                            reward_weights={"J_imb": 1e-6, "V": 1.0})  # fmt: skip
    pol = FfpiPolicy(env.opts.cfg)
    obs, rewards, infos = _episode(env, lambda o, i: pol(i), seed=4)
    ref = carrynet.run("S1", seed=4, overrides={"mission.n_segments": 1}, plants=plants)
    assert ref.packets.equals(env.packet_log().to_frame())
    got = infos[-1]["metrics"]
    assert all(_same(got[k], ref.summary[k]) for k in got)
    # the plant terms sum to the run's mean J_imb and mean V (to rounding)
    assert sum(i["dJ_imb"] for i in infos[1:]) == pytest.approx(ref.summary["J_imb_mean"], 1e-9)
    assert sum(i["dV"] for i in infos[1:]) == pytest.approx(np.mean(ref.trace["V"]), 1e-9)
    assert np.all(obs[:, 4] < 0.01) and np.all(obs[1:, 5] < 0.2)  # grasp held, commands fresh


class _PlantFfpi(DelayAwareFFPI):
    """FF+PI that declares it reads the plant (so the co-simulation runs closed-loop)."""

    reads_plant, compiled = True, None

    def tick(self, t_s, dhat_s, state, consts, plant=None):
        return ffpi_tick.py_func(t_s, dhat_s, state, consts) + 0.004 * (plant.time_s % 0.02 > 0.01)


register_sampling("test_gym_plant_ffpi", _PlantFfpi())


def test_the_steppable_closed_loop_is_the_closed_loop(plants):
    cfg = carrynet.scenario_config("S2", seed=6, overrides={"mission.n_segments": 1,
                                   "sampling.policy": "test_gym_plant_ffpi"})  # fmt: skip
    want = cosimulate(cfg, plants=plants)
    loop = ClosedLoop(cfg, plants.get(cfg), ReferenceLoop(prepare(cfg)))
    while (t := loop.until_tick()) is not None:  # stop at every tick, then go on
        loop.pass_tick(t)
    got = loop.finish()
    assert got.log.to_frame().equals(want.log.to_frame())
    assert np.array_equal(got.log.ts_s, want.log.ts_s)
    assert np.array_equal(got.trace.pos_err_m, want.trace.pos_err_m)


@pytest.mark.parametrize("guard_m, steps", [(8e-4, 98), (1e-4, 1)])
def test_a_diverging_plant_ends_the_episode_with_its_reason(plants, guard_m, steps):
    # 0.8 mm: the transient of the direction change at 10 s; 0.1 mm: before the first
    # decision (the first step then ends the episode)
    env = SamplingPeriodEnv("S1", comm_only=False, horizon_s=20.0, plants=plants,
                            overrides={"plant.max_formation_error_m": guard_m})  # fmt: skip
    obs, rewards, infos = _episode(env, lambda o, i: np.array([0.06]), seed=0)
    assert infos[-1]["termination"] == "plant_diverged" and len(rewards) == steps
    assert "formation error" in infos[-1]["reason"]
    assert -1.01 < rewards[-1] < -1.0  # the divergence weight (1 by default)
    assert env.observation_space.contains(obs[-1])


# ---- leadership ---------------------------------------------------------------------------------
def test_leadership_round_robin_reproduces_S2_RR():
    env = LeadershipEnv("S2-RR", reward_weights={"unfairness": 2.0})
    _, rewards, infos = _episode(env, lambda o, i: (i["epoch"]) % 4, seed=2)
    ref = carrynet.run("S2-RR", seed=2, comm_only=True)
    assert ref.packets.equals(env.packet_log().to_frame())
    got = infos[-1]["metrics"]
    assert all(_same(got[k], ref.summary[k]) for k in got)
    j = 2.0 * (1.0 - ref.summary["jain"]) + ref.summary["loss_rate"]
    assert rewards.sum() == pytest.approx(-j, rel=1e-12) and len(rewards) == 20


def test_leadership_static_choice_is_unfair_and_refuses_bad_leaders(plants):
    env = LeadershipEnv("S2", horizon_s=20.0, comm_only=False, plants=plants)
    obs, rewards, infos = _episode(env, lambda o, i: 3, seed=1)
    assert infos[-1]["jain"] == pytest.approx(0.25) and list(obs[-1][:4]) == [0, 0, 0, 1]
    assert np.all(env.packet_log().sender == 3)
    env.reset(seed=1)
    for bad in (4, -1, 1.5):
        with pytest.raises(ValueError, match=r"robot index in \[0, 3\]"):
            env.step(bad)
    loop = ReferenceLoop(prepare(RunConfig()))
    loop.advance(10_500_000_000)
    with pytest.raises(ValueError, match="epoch 1 has begun"):
        loop.set_leader(1, 2)
    loop.set_leader(2, 2)
    assert loop.ep.leaders[2] == 2


# ---- the worked example -------------------------------------------------------------------------
def test_the_learning_example_runs_in_its_quick_form(tmp_path):
    out = tmp_path / "fig"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "learn_sampling.py"), "--quick", "--out",
         str(out)], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "tuned - FF+PI (S1)" in proc.stdout and "(paired)" in proc.stdout
    assert out.with_suffix(".png").stat().st_size > 0 and out.with_suffix(".pdf").exists()
