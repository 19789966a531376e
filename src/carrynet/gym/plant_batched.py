"""The batched form of ``SamplingPeriod-v0`` with the plant: many environments stepped together
in one process, one thread per core taking the environments one by one, each step of each
environment one compiled call that holds no GIL (:func:`carrynet.gym.plant_kernel.env_step`:
the decision, the closed loop's windows with their MuJoCo steps, the reward and the
observation).

    envs = gymnasium.make_vec("carrynet/SamplingPeriod-v0", num_envs=8, comm_only=False,
                              vectorization_mode="vector_entry_point")

Each environment is a :class:`~carrynet.gym.sampling_env.SamplingPeriodEnv` whose plant runs
in the compiled closed loop; its reset, and a step that ends its episode (the horizon, a plant
divergence), run in Python through the environment itself, the state handed over both ways
(:meth:`PlantVecEnv._load`, :meth:`PlantVecEnv._store`). The results are merged as
``gymnasium.vector.SyncVectorEnv`` merges them (next-step autoreset, its info arrays and
masks), so both give the same observations, rewards, terminations and infos for the same seeds
and actions, bit for bit (tested). MuJoCo's warnings of a batch step are given to the
environments whose ``MjData`` counted one.
"""

from __future__ import annotations

import os
import weakref
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, iterate

from carrynet import closedloop
from carrynet.closedloop import AT_TICK, CompiledClosedLoop
from carrynet.cosim import PlantDiverged, Plants
from carrynet.gym import plant_kernel as pk
from carrynet.gym.ledger import metric_constants
from carrynet.gym.options import period_of, vector_seeds
from carrynet.gym.sampling_env import SamplingPeriodEnv
from carrynet.net.episode import prepare
from carrynet.net.mac.tdma import to_ns
from carrynet.physics import callback
from carrynet.physics.episode import captured_mujoco_warnings

#: what an environment's next step runs: the compiled step, or its own ``step`` (an episode
#: whose plant diverged before the first decision)
FAST, PYTHON = 0, 1
#: ``parts`` columns after the increments: the reward, the raw ``D_hat`` (nan before any)
REWARD, DHAT_RAW = pk.N_PARTS, pk.N_PARTS + 1


class NotBatchable(ValueError):
    """The options run a plant that the batched form cannot step (:func:`plant_batchable`)."""


def plant_batchable(cfg: Any, plants: Plants) -> bool:
    """True when the plant of ``cfg`` runs in the compiled closed loop (what the batched form
    steps): the parametric channel, every network part compiled, ``plant.coupling =
    "callback"``, and at most 64 robots (:data:`~carrynet.gym.plant_kernel.MAX_TERMS`)."""
    if cfg.network.simulator != "parametric" or 2 * cfg.n_robots > pk.MAX_TERMS:
        return False
    return closedloop.supported(prepare(cfg), plants.get(cfg))


def _params(env: SamplingPeriodEnv) -> pk.PlantGymParams:
    cfg, w = env.opts.cfg, env.opts.weights
    w_d, w_rate, alpha, beta, window, w0, w1 = metric_constants(cfg)
    rw = env.part_weights
    return pk.PlantGymParams(
        d_star_s=cfg.metrics.d_star_s, frame_s=cfg.frame_s, w_d=w_d, w_rate=w_rate,
        alpha=alpha, beta=beta, window_s=window, w0=w0, w1=w1, rw_d=rw[0], rw_rate=rw[1],
        rw_loss=rw[2], rw_delay=rw[3], rw_imb=w["J_imb"], rw_v=w["V"],
        d_max_ns=to_ns(cfg.channel.d_max_s), loss_window_ns=env.loss_window_ns,
        segment_ns=env.segment_ns, observe_phase=int(env.opts.observe_phase),
        err_cap_m=10.0 * cfg.plant.max_formation_error_m, horizon_s=cfg.horizon_s,
    )  # fmt: skip


def _detach_all(envs: list[SamplingPeriodEnv]) -> None:
    """Detach every environment's loop (at :meth:`PlantVecEnv.close`, or at exit)."""
    for env in envs:
        closed = env.run.closed if env.run is not None else None
        if isinstance(closed, CompiledClosedLoop):
            closed.detach()


def _warning_count(data) -> int:
    return sum(int(data.warning[i].number) for i in range(len(data.warning)))


class PlantVecEnv(VectorEnv):
    """``num_envs`` environments ``SamplingPeriodEnv(scenario, comm_only=False, **options)``
    stepped by ``threads`` threads (default: the cores, at most ``num_envs``); ``reset`` and
    ``step`` as ``SyncVectorEnv`` of them. ``plants``: a :class:`carrynet.Plants` to share.
    An invalid action raises ``ValueError``; :meth:`close` ends the episodes and the threads.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, scenario: str = "S1", *, threads: int | None = None,
                 plants: Plants | None = None, **options: Any) -> None:  # fmt: skip
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is out of range: allowed [1, inf)")
        if threads is None:
            threads = min(num_envs, os.cpu_count() or 1)
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads={threads!r} is out of range: allowed [1, inf)")
        if options.get("comm_only", True) is not False:
            raise ValueError("PlantVecEnv runs the plant: comm_only must be False")
        if options.get("reference", False):
            raise ValueError("PlantVecEnv steps the compiled closed loop: reference=True is not")
        self._plants = plants if plants is not None else Plants(1)
        probe = SamplingPeriodEnv(scenario, plants=self._plants, **options)
        if not plant_batchable(probe.opts.cfg, self._plants):
            raise NotBatchable(
                "the batched form with the plant needs the compiled closed loop (the "
                "parametric channel, compiled parts, plant.coupling='callback'): use "
                "ParallelVecEnv"
            )
        self.envs = [probe] + [SamplingPeriodEnv(scenario, plants=self._plants, **options)
                               for _ in range(num_envs - 1)]  # fmt: skip
        self.num_envs = num_envs
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._gp = _params(probe)
        n, d = num_envs, probe.observation_space.shape[0]
        self._lf, self._li = np.zeros((n, pk.N_LF)), np.zeros((n, pk.N_LI), np.int64)
        self._obs = np.zeros((n, d))
        self._parts = np.zeros((n, pk.N_PARTS + 2))
        self._args: list[tuple | None] = [None] * n
        self._mode = np.full(n, PYTHON)
        self._warned = np.zeros(n, np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._started = False
        self._threads = min(threads, n)
        self._pool = ThreadPoolExecutor(self._threads - 1) if self._threads > 1 else None
        self._closed = False
        # an environment left open at exit is detached before MuJoCo's module goes
        self._detach_at_exit = weakref.finalize(self, _detach_all, self.envs)

    # ---- state handed between an environment and the arrays -----------------------------------
    def _load(self, i: int) -> None:
        """After environment ``i``'s reset: its state into row ``i``, its loop attached."""
        env = self.envs[i]
        lf, li, led, pt = self._lf[i], self._li[i], env.ledger, env.plant_terms
        lf[[pk.AREA_D, pk.AREA_R, pk.SUM_D, pk.LAST_D, pk.LAST_R, pk.DHAT, pk.PERIOD]] = (
            led.area_d, led.area_r, led.sum_delay_s, led.last_d, led.last_r, led.dhat_s,
            led.period_s,
        )  # fmt: skip
        lf[pk.PREV : pk.PREV + 4] = env._prev
        lf[pk.PPREV : pk.PPREV + 2] = env._prev_plant
        lf[pk.SUM_IMB], lf[pk.SUM_V] = pt.sum_imb, pt.sum_v
        li[[pk.N_TOT, pk.N_LOST, pk.N_DEL, pk.ROWS, pk.POINTS]] = (
            led.n_total, led.n_lost, led.n_delay, led.rows, led.points,
        )  # fmt: skip
        li[[pk.READ, pk.T_NS, pk.N_WINDOW]] = pt.read, env.t_ns, pt.n_window
        closed = env.run.closed
        if env.pending_error is not None or not isinstance(closed, CompiledClosedLoop):
            self._mode[i], self._args[i] = PYTHON, None
            return
        tr = closed.run.trace_arrays
        self._args[i] = (self._gp, *closed.attach(), lf, li, led.gen_ns, led.lost, tr[4],
                         tr[5], tr[6], self._obs[i], self._parts[i])  # fmt: skip
        self._warned[i] = _warning_count(closed.run.data)
        self._mode[i] = FAST

    def _store(self, i: int) -> None:
        """Row ``i`` back into environment ``i`` (before its own code runs on)."""
        env = self.envs[i]
        lf, li, led, pt = self._lf[i].tolist(), self._li[i].tolist(), env.ledger, env.plant_terms
        (led.area_d, led.area_r, led.sum_delay_s, led.last_d, led.last_r, led.dhat_s,
         led.period_s) = (lf[pk.AREA_D], lf[pk.AREA_R], lf[pk.SUM_D], lf[pk.LAST_D],
                          lf[pk.LAST_R], lf[pk.DHAT], lf[pk.PERIOD])  # fmt: skip
        env._prev = tuple(lf[pk.PREV : pk.PREV + 4])
        env._prev_plant = tuple(lf[pk.PPREV : pk.PPREV + 2])
        pt.sum_imb, pt.sum_v = lf[pk.SUM_IMB], lf[pk.SUM_V]
        led.n_total, led.n_lost, led.n_delay, led.rows, led.points = (
            li[pk.N_TOT], li[pk.N_LOST], li[pk.N_DEL], li[pk.ROWS], li[pk.POINTS],
        )  # fmt: skip
        pt.read, env.t_ns = li[pk.READ], li[pk.T_NS]

    def _detach(self, i: int) -> None:
        env = self.envs[i]
        if self._mode[i] == FAST and env.run is not None:
            env.run.closed.detach()
        self._mode[i], self._args[i] = PYTHON, None

    def _reset_one(self, i: int, seed: int | None, options: dict | None = None):
        self._detach(i)
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self._load(i)
        return obs, info

    # ---- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):  # fmt: skip
        """Reset every environment (seed ``seed + i``, or ``seed[i]``)."""
        self._check_open()
        seeds = vector_seeds(seed, self.num_envs)
        infos: dict[str, Any] = {}
        for i, s in enumerate(seeds):
            obs, info = self._reset_one(i, s, options)
            self._obs[i] = obs
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        self._started = True
        return self._obs.copy(), infos

    def step(self, actions: Any):
        """One step of every environment (an environment that ended at the previous step is
        reset instead: reward 0, its action ignored)."""
        self._check_open()
        if not self._started:
            raise RuntimeError("PlantVecEnv.step before reset(): call reset() first")
        n = self.num_envs
        acts = list(iterate(self.action_space, actions))
        periods, clipped = np.zeros(n), np.zeros(n, dtype=bool)
        plain: dict[int, tuple] = {}
        fast: list[int] = []
        for i in range(n):
            if self._autoreset[i]:
                obs, info = self._reset_one(i, None)
                plain[i] = (obs, 0.0, False, False, info)
            elif self._mode[i] == PYTHON:
                plain[i] = self.envs[i].step(acts[i])
            else:
                periods[i], clipped[i] = period_of(acts[i], self.envs[i].opts)
                fast.append(i)
        codes, warnings = self._run_fast(fast, periods)
        for i in fast:
            if codes[i] != AT_TICK:
                plain[i] = self._finish(i, int(codes[i]), float(periods[i]), bool(clipped[i]),
                                        warnings.get(i, []))  # fmt: skip
        ok = np.array([i for i in fast if codes[i] == AT_TICK], dtype=np.int64)
        rewards = np.zeros(n)
        terms, truncs = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        infos = self._fast_infos(ok, periods, clipped)
        rewards[ok] = self._parts[ok, REWARD]
        for i in sorted(plain):
            obs, rewards[i], terms[i], truncs[i], info = plain[i]
            self._obs[i] = obs
            infos = self._add_info(infos, info, i)
        self._autoreset = terms | truncs
        return self._obs.copy(), rewards, terms, truncs, infos

    def _run_fast(self, fast: list[int], periods: np.ndarray) -> tuple[list[int], dict]:
        """The compiled steps of the environments ``fast``, over the threads; their codes and
        the MuJoCo warnings of each environment that had one."""
        codes = [AT_TICK] * self.num_envs
        args, step, p = self._args, pk.env_step, periods.tolist()
        queue = iter(fast)  # each thread takes the next environment (a thread the machine
        # holds back takes fewer); ``next`` runs under the GIL, so each is taken once

        def run() -> None:  # the GIL is held only between the calls
            for i in queue:
                codes[i] = step(p[i], *args[i])

        n_pool = min(self._threads, len(fast)) - 1
        with callback.installed(), captured_mujoco_warnings() as messages:
            futures = [self._pool.submit(run) for _ in range(n_pool)] if self._pool else []
            try:
                run()
            finally:
                for f in futures:
                    f.result()
        warnings: dict[int, list[str]] = {}
        if messages:
            for i in fast:
                count = _warning_count(self.envs[i].run.closed.run.data)
                if count != self._warned[i]:
                    self._warned[i] = count
                    warnings[i] = list(messages)
        return codes, warnings

    def _finish(self, i: int, code: int, period: float, clipped: bool, warnings: list[str]):
        """The rest of environment ``i``'s step whose windows ended otherwise than at the
        next decision: what ``SamplingPeriodEnv.step`` does after its ``until_tick``."""
        env = self.envs[i]
        self._store(i)
        self._mode[i], self._args[i] = PYTHON, None
        run = env.run
        exc = None
        try:
            run.closed.settle(code, warnings)
            run.finish()  # no tick left before the horizon
            t_end = to_ns(run.cfg.horizon_s)
        except PlantDiverged as err:
            exc, t_end = err, env.reached_ns()
        env.t_ns = t_end
        env.ledger.update(run.loop, t_end)
        reward, parts = env.reward_terms(exc is not None)
        info = env.step_info(action_clipped=clipped, **parts)
        env.end_info(info, exc)
        return env.observe(), reward, True, False, info

    def _fast_infos(self, ok: np.ndarray, periods: np.ndarray, clipped: np.ndarray) -> dict:
        """The infos of the environments ``ok`` (compiled steps), as ``_add_info`` merges
        them."""
        infos: dict[str, Any] = {}
        if ok.size == 0:
            return infos
        n = self.num_envs
        mask = np.zeros(n, dtype=bool)
        mask[ok] = True
        seeds = np.zeros(n, dtype=int)
        seeds[ok] = [self.envs[i].run_seed for i in ok.tolist()]
        columns = {
            "t_s": self._li[ok, pk.T_NS] * 1e-9,
            "dhat_s": self._parts[ok, DHAT_RAW],
            "period_s": self._lf[ok, pk.PERIOD],
            "run_seed": seeds[ok],
            "action_clipped": clipped[ok],
        }
        names = ("dJ_D", "dJ_rate", "dC_loss", "dC_delay", "dJ_imb", "dV")
        for c, name in enumerate(names):
            columns[name] = self._parts[ok, c]
        for key, values in columns.items():
            array = np.zeros(n, dtype=values.dtype)
            array[ok] = values
            infos[key], infos[f"_{key}"] = array, mask.copy()
        return infos

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed: make a new one (gymnasium.make_vec)")

    def close_extras(self, **kwargs: Any) -> None:
        if self._closed:
            return
        self._closed = True
        self._detach_at_exit()
        for i in range(self.num_envs):
            self._mode[i], self._args[i] = PYTHON, None
            self.envs[i].close()
        if self._pool is not None:
            self._pool.shutdown()
