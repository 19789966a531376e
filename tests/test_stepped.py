"""The one compiled event loop (:mod:`carrynet.net.stepped`): the open loop, the closed loop
and the gym batch run its steps. Here: one row of batched arrays is the single loop, a
restarted loop replays its episode, and a full pending buffer is an error, not a silent
overwrite. (Compiled against the plain loop: ``tests/test_network.py``,
``tests/test_closedloop.py``; the gym batch against the single environment:
``tests/test_gym.py``.)"""

from __future__ import annotations

import numpy as np
import pytest

from carrynet.errors import SimulationError
from carrynet.gym import SamplingPeriodVecEnv, batched
from carrynet.net import stepped
from carrynet.net.episode import prepare
from carrynet.net.network import _NO_VIEW, run_compiled
from carrynet.net.reference import run_reference
from carrynet.net.stepped_run import SteppedLoop
from carrynet.scenarios import scenario_config

LOG_FIELDS = ("gen_time_s", "sender", "tx_time_s", "delay_s", "status", "ts_time_s", "ts_s",
              "dhat_time_s", "dhat_s", "leaders")  # fmt: skip
#: Per-episode fields of LoopArrays (stacked along a batch axis); the rest are shared.
SHARED = {"phase_start", "jit_lo", "jit_hi", "exp_mean", "p_erase", "mac_consts",
          "loss_consts", "samp_consts", "lead_consts", "args", "out", "fns"}  # fmt: skip


def _same(a, b) -> None:
    for f in LOG_FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        assert x.shape == y.shape and x.tobytes() == y.tobytes(), f


def _cfg(name: str = "S2", seed: int = 3, **ov):
    return scenario_config(name, seed=seed, overrides={"mission.n_segments": 2, **ov})


def test_the_open_loop_runs_the_steps_and_equals_the_plain_loop():
    # per_robot handover: every step runs (ticks, arrivals of robots not leading, swaps)
    ep = prepare(_cfg(**{"leadership.handover": "per_robot"}))
    assert ep.compiled
    _same(run_compiled(ep), run_reference(ep))


def test_a_row_of_batched_arrays_is_the_single_loop():
    # two episodes (seeds 3 and 4) stacked into batched arrays and run row by row give the
    # logs of their own single loops
    loops = [SteppedLoop(prepare(_cfg(seed=s)), closed=False) for s in (3, 4)]
    a0, a1 = loops[0].a, loops[1].a
    stack = {
        f: (getattr(a0, f) if f in SHARED else np.stack([getattr(a0, f), getattr(a1, f)]))
        for f in a0._fields
    }
    stack["fns"] = a0.fns  # the same parts: the same cfuncs
    big = stepped.LoopArrays(**stack)
    for b in (1, 0):  # out of order: the rows are independent
        stepped.finish(loops[0].kp, stepped.row(big, b), _NO_VIEW)
    for b, loop in enumerate(loops):
        stepped.finish(loop.kp, loop.a, _NO_VIEW)
        assert big.ist[b].tolist() == loop.a.ist.tolist()
        n = int(loop.a.ist[stepped.N_PK])
        assert n >= 166  # 20 s of packets, each period at most t_max_s = 0.12 s: 20 / 0.12 = 166.7
        for f in ("gen_ns", "sender", "delay_s", "status"):
            assert big._asdict()[f][b, :n].tobytes() == getattr(loop.a, f)[:n].tobytes(), f
    # the rows are views: a write through row(big, 1) lands in big
    stepped.row(big, 1).ist[stepped.N_PK] = -5
    assert big.ist[1, stepped.N_PK] == -5


def test_start_restarts_the_episode():
    # the same draws (bernoulli loss and a schedule: no part state to reload) replay the log
    loop = SteppedLoop(prepare(_cfg()), closed=False)
    stepped.finish(loop.kp, loop.a, _NO_VIEW)
    first = loop.log()
    stepped.start(loop.kp, loop.a)
    assert int(loop.a.ist[stepped.N_PK]) == 0 and np.isnan(loop.dhat)
    stepped.finish(loop.kp, loop.a, _NO_VIEW)
    _same(loop.log(), first)


def test_a_full_pending_buffer_is_an_error():
    # no room for a packet in flight: the first packet sent (generated at t = 0, TDMA drops
    # none) stops the loop with the error, and nothing is written past the arrays
    loop = SteppedLoop(prepare(_cfg("S0")), closed=False)
    loop.a = loop.a._replace(pend_t=np.zeros(0), pend_d=np.zeros(0),
                             pend_j=np.zeros(0, np.int64))  # fmt: skip
    stepped.finish(loop.kp, loop.a, _NO_VIEW)
    assert loop.a.ist[stepped.ERR] == stepped.ERR_PENDING
    assert loop.n_packets == 0
    with pytest.raises(SimulationError, match=r"'tdma'.*more than 0 packets in flight at t=0"):
        loop.check()


def test_the_gym_batch_refuses_to_overflow_its_pending_buffer(monkeypatch):
    monkeypatch.setattr(batched, "PENDING", 0)
    env = SamplingPeriodVecEnv(2, horizon_s=10.0)
    with pytest.raises(ValueError, match="too many packets in flight"):
        env.reset(seed=1)
