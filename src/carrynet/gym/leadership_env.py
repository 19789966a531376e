"""``carrynet/Leadership-v0``: the agent picks the leader of each rotation epoch.

One step is one epoch of ``leadership.t_rot_s`` (10 s): the action (``Discrete(N)``) is the
leader of the epoch that starts now, set in the reference loop's schedule before the network
enters it; the scenario's own sampling policy runs as usual. The reward is minus the increment
of ``J_lead = w_unfairness (1 - Jain(airtime)) + w_loss loss_rate`` over the epoch, so the
rewards of an episode sum to ``-J_lead`` of the run's ``jain`` and ``loss_rate``
(:func:`carrynet.metrics.comm_metrics`). Same driver, ledger and seeding as
``carrynet/SamplingPeriod-v0`` (``docs/gym.md``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from carrynet.cosim import PlantDiverged, Plants
from carrynet.gym.base import CarrynetEnv
from carrynet.gym.ledger import Ledger
from carrynet.gym.options import (
    LEADERSHIP_WEIGHTS,
    check_flag,
    check_weights,
    check_window,
    resolve_config,
)
from carrynet.metrics import jain
from carrynet.net.leadership import is_dynamic
from carrynet.net.mac.tdma import to_ns


class LeadershipEnv(CarrynetEnv):
    """The leader of each rotation epoch.

    Options: ``scenario`` (default ``"S2"``; its leader schedule is replaced by the agent's),
    ``profile``, ``n_robots``, ``comm_only``, ``horizon_s``, ``reward_weights``
    (``unfairness, loss, diverged``), ``loss_window_s``, ``overrides``, ``plants``,
    ``reference`` (as for ``SamplingPeriod-v0``).

    Observation (float64): each robot's share of the airtime so far ``(N,)``, the previous
    epoch's leader one-hot ``(N,)`` (zeros at the start), ``D_hat`` (s, 0 before the first
    arrival), the recent loss rate, ``T_s`` in force (s), the share of epochs done.
    """

    def __init__(self, scenario: str = "S2", *, profile: str | None = None,
                 n_robots: int | None = None, comm_only: bool = True,
                 horizon_s: float | None = None, reward_weights: dict | None = None,
                 loss_window_s: float = 1.0, overrides: dict | None = None,
                 plants: Plants | None = None, render_mode: None = None,
                 reference: bool = False) -> None:  # fmt: skip
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not one of None")
        check_flag("comm_only", comm_only)
        check_window(loss_window_s)
        cfg = resolve_config(scenario, profile=profile, n_robots=n_robots, horizon_s=horizon_s,
                             overrides=overrides, sampling_policy=None)  # fmt: skip
        if comm_only and getattr(cfg.sampling.part.impl, "reads_plant", False):
            raise ValueError(f"{cfg.sampling.part.label} reads the plant: use comm_only=False")
        if is_dynamic(cfg.leadership.part):
            raise ValueError(f"{cfg.leadership.part.label} decides during the run: this "
                             "environment chooses the leaders (use a schedule policy)")  # fmt: skip
        check_flag("reference", reference)
        super().__init__(cfg, bool(comm_only), plants, reference)
        self.weights = check_weights(reward_weights, LEADERSHIP_WEIGHTS, bool(comm_only))
        self.n_epochs = max(1, math.ceil(cfg.horizon_s / cfg.leadership.t_rot_s - 1e-12))
        self._trot_ns = to_ns(cfg.leadership.t_rot_s)
        self._window_ns = to_ns(float(loss_window_s))
        n, s = cfg.n_robots, cfg.sampling
        self.action_space = spaces.Discrete(n)
        lo = np.zeros(2 * n + 4)
        hi = np.concatenate((np.ones(2 * n), [np.inf, 1.0, max(s.t_max_s, s.t_fixed_s), 1.0]))
        lo[2 * n + 2] = min(s.t_min_s, s.t_fixed_s)
        self.observation_space = spaces.Box(lo, hi, dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start seed ``seed`` at ``t = 0``, before the first epoch's leader is chosen."""
        run = self._start(seed)
        self.ledger = Ledger(run.cfg, run.ep.initial_period_s, run.ep.capacity)
        self.epoch, self.leader, self._prev, self._jain = 0, -1, 0.0, 1.0
        self.t_ns = 0
        return self._observe(np.zeros(run.cfg.n_robots)), self._info()

    def step(self, action: Any):
        """Make ``action`` the leader of the current epoch and run through it."""
        run = self._check_running()
        a = np.asarray(action)
        n = run.cfg.n_robots
        if a.shape != () or a.dtype.kind not in "iu" or not 0 <= int(a) < n:
            raise ValueError(f"action={action!r}: expected a robot index in [0, {n - 1}]")
        run.loop.set_leader(self.epoch, int(a))
        self.leader, self.epoch = int(a), self.epoch + 1
        last, exc = self.epoch >= self.n_epochs, None
        try:
            if last:
                run.finish()
            else:
                run.until(self.epoch * self._trot_ns)
            self.t_ns = to_ns(run.cfg.horizon_s) if last else self.epoch * self._trot_ns
        except PlantDiverged as err:
            exc, last, self.t_ns = err, True, self.reached_ns()
        self.ledger.update(run.loop, self.t_ns)
        air = self._airtime()
        self._jain = jain(air)
        w = self.weights
        now = w["unfairness"] * (1.0 - self._jain) + w["loss"] * self.ledger.loss_rate()
        reward = -(now - self._prev) - (w["diverged"] if exc is not None else 0.0)
        self._prev = now
        info = self._info()
        if last:
            self.end_info(info, exc)
        return self._observe(air), float(reward), last, False, info

    def _airtime(self) -> np.ndarray:
        """Each robot's airtime so far ``(N,)`` s, charged by the run's MAC (as the metrics)."""
        cfg = self.run.cfg
        log = self.packet_log()
        w0, w1 = cfg.window_s
        sel = (log.gen_time_s >= w0) & (log.gen_time_s < w1)
        return np.asarray(cfg.mac.part.impl.airtime_s(cfg.mac.params, cfg, log, sel), float)

    def _observe(self, air: np.ndarray) -> np.ndarray:
        n, loop = self.run.cfg.n_robots, self.run.loop
        total = float(np.sum(air))
        share = air / total if total > 0 else np.zeros(n)
        onehot = np.zeros(n)
        if self.leader >= 0:
            onehot[self.leader] = 1.0
        dhat = 0.0 if math.isnan(loop.dhat) else loop.dhat
        tail = [dhat, self.ledger.recent_loss(self.t_ns, self._window_ns), loop.period_s,
                self.epoch / self.n_epochs]  # fmt: skip
        return np.concatenate((share, onehot, tail)).astype(np.float64)

    def _info(self) -> dict[str, Any]:
        return {
            "t_s": self.t_ns * 1e-9,
            "epoch": self.epoch,
            "leader": self.leader,
            "jain": self._jain,
            "loss_rate": self.ledger.loss_rate(),
            "run_seed": self.run_seed,
        }
