"""``SamplingPeriod-v0`` for many environments at once, communication only: a
``gymnasium.vector.VectorEnv`` whose step is one compiled call over the batch
(:mod:`carrynet.gym.kernel`, on the steps of the one compiled event loop,
:mod:`carrynet.net.stepped`).

    envs = gymnasium.make_vec("carrynet/SamplingPeriod-v0", num_envs=64,
                              vectorization_mode="vector_entry_point", scenario="S1")

It gives what ``gymnasium.vector.SyncVectorEnv`` of :class:`SamplingPeriodEnv` gives for the
same seeds and actions (observations, rewards, terminations, next-step autoreset; tested),
about 40x faster (``python bench/gym.py``). Every part (MAC, loss model) must have a compiled
form.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from carrynet.gym import kernel
from carrynet.gym.base import MAX_SEED
from carrynet.gym.ledger import PARTS, metric_constants
from carrynet.gym.options import SamplingOptions, align_periods_s, sampling_options, vector_seeds
from carrynet.gym.sampling_env import action_space, observation_space
from carrynet.net.compiled import N_ARGS, N_OUT, loss_cfunc, mac_cfunc, pack
from carrynet.net.episode import Episode, prepare
from carrynet.net.mac.tdma import to_ns
from carrynet.net.stepped import DHAT, N_FSTATE, N_ISTATE, LoopArrays, LoopParams

#: Pending arrivals one environment can hold (a packet stays pending for its delay).
PENDING = 256


def batch_params(opts: SamplingOptions, ep: Episode) -> tuple[LoopParams, kernel.GymParams]:
    """The batch's fixed numbers from the options and one episode of them: the event loop's
    (no tick: a decision sets the period; one shared controller state; a leader schedule)
    and the decisions' and objective's."""
    cfg = opts.cfg
    w_d, w_rate, alpha, beta, window, w0, w1 = metric_constants(cfg)
    rw = opts.weights
    period0 = ep.initial_period_s
    kp = LoopParams(
        horizon_ns=to_ns(cfg.horizon_s), frame_ns=to_ns(cfg.frame_s),
        slot_ns=to_ns(cfg.frame.slot_s), trot_ns=to_ns(cfg.leadership.t_rot_s),
        n_robots=cfg.n_robots, frame_s=cfg.frame_s, slot_s=cfg.frame.slot_s,
        d_max_s=cfg.channel.d_max_s, alpha_l=cfg.sampling.alpha_l, period0_s=period0,
        period0_ns=to_ns(period0), tick_ns=0, handover=0, lead_dynamic=0,
        win0_ns=to_ns(cfg.window_s[0]), win1_ns=to_ns(cfg.window_s[1]), triggers=0,
        lead0=cfg.leadership.static_leader,
    )  # fmt: skip
    gp = kernel.GymParams(
        tick_ns=opts.tick_ns, d_max_ns=to_ns(cfg.channel.d_max_s),
        loss_window_ns=to_ns(opts.loss_window_s), segment_ns=to_ns(cfg.mission.segment_s),
        observe_phase=int(opts.observe_phase), d_star_s=cfg.metrics.d_star_s, w_d=w_d,
        w_rate=w_rate, alpha=alpha, beta=beta, window_s=window, w0=w0, w1=w1,
        rw_d=rw[PARTS[0]], rw_rate=rw[PARTS[1]], rw_loss=rw[PARTS[2]], rw_delay=rw[PARTS[3]],
    )  # fmt: skip
    return kp, gp


def batch_arrays(
    opts: SamplingOptions, ep: Episode, n: int, fns: np.ndarray
) -> tuple[LoopArrays, kernel.LedgerArrays]:
    """Empty per-environment arrays for ``n`` environments shaped like ``ep``'s: the event
    loop's (:class:`~carrynet.net.stepped.LoopArrays` with a leading axis ``n``; the phase
    table, the parts' constants and cfunc addresses ``fns (4,)`` shared) and the ledger's."""
    cfg, s = opts.cfg, opts.cfg.sampling
    shortest = min(s.t_fixed_s, float(opts.periods_s[0]))
    ring = math.ceil((cfg.channel.d_max_s + opts.loss_window_s) / shortest) + 8
    # D_hat points of one decision: the arrivals of the packets pending at its start and of
    # those it generates (at most its length over the shortest period of the capacity, + 2)
    cap, nr = ep.capacity, cfg.n_robots
    points = PENDING + math.ceil(opts.tick_ns * 1e-9 * cap / cfg.horizon_s) + 8
    ph, st = ep.phases, ep.sampling.state

    def like(x: np.ndarray, dtype: Any = np.float64) -> np.ndarray:
        return np.zeros((n,) + x.shape, dtype=dtype)

    def rows(*shape: int, dtype: Any = np.float64) -> np.ndarray:
        return np.zeros((n,) + shape, dtype=dtype)

    loop = LoopArrays(
        ist=rows(N_ISTATE, dtype=np.int64), fst=rows(N_FSTATE),
        gen_ns=rows(cap, dtype=np.int64), sender=rows(cap, dtype=np.int64), tx_s=rows(cap),
        delay_s=rows(cap), status=rows(cap, dtype=np.int8), pend_t=rows(PENDING),
        pend_d=rows(PENDING), pend_j=rows(PENDING, dtype=np.int64), ts_t=rows(2),
        ts_v=rows(2), dh_t=rows(points), dh_v=rows(points), samp_state=like(st),
        st_init=like(st), st_all=rows(nr, st.shape[0]), per_all=rows(nr), dh_all=rows(nr),
        air=rows(nr), leaders=like(ep.leaders, np.int64), phase_start=ph.start_s,
        jit_lo=ph.jitter_lo_s, jit_hi=ph.jitter_hi_s, exp_mean=ph.exp_mean_s,
        p_erase=ph.p_erase, exp_std=like(ep.draws.exp_std), jitter_u=like(ep.draws.jitter_u),
        erase_u=like(ep.draws.erase_u), mac_consts=pack(ep.mac.consts),
        mac_draws=like(ep.mac.draws), loss_consts=pack(ep.loss.consts),
        loss_draws=like(ep.loss.draws), loss_state=like(ep.loss.state),
        samp_consts=np.zeros(1), lead_consts=np.zeros(1), lead_state=rows(1),
        args=np.zeros(N_ARGS), out=np.zeros(N_OUT), fns=fns,
    )  # fmt: skip
    ledger = kernel.LedgerArrays(
        lst=rows(kernel.N_LSTATE, dtype=np.int64),
        lfs=rows(kernel.N_LFSTATE),
        ring_gen=rows(ring, dtype=np.int64),
        ring_lost=rows(ring, dtype=np.int64),
    )
    return loop, ledger


class SamplingPeriodVecEnv(VectorEnv):
    """``num_envs`` environments of ``carrynet/SamplingPeriod-v0`` (communication only), the
    options of :class:`~carrynet.gym.sampling_env.SamplingPeriodEnv`. ``reset(seed=s)`` runs
    seeds ``s, s+1, ...`` (a list gives each its own); next-step autoreset draws each next
    run seed from that environment's generator, as the single environment does. Info:
    ``t_s``, ``dhat_s``, ``period_s``, ``run_seed`` (and their ``_`` masks)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario: str = "S1", **options: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is out of range: allowed [1, inf)")
        if options.get("comm_only", True) is not True:
            raise ValueError("comm_only=False: the batched form is communication only; use "
                             "carrynet.gym.ParallelVecEnv (what make_vec gives)")  # fmt: skip
        if options.pop("render_mode", None) is not None:
            raise ValueError("render_mode: the batched form does not render (allowed: None)")
        self.opts = opts = sampling_options(scenario, **options)
        self.num_envs = num_envs
        self.single_observation_space = observation_space(opts)
        self.single_action_space = action_space(opts)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        ep = prepare(opts.cfg)
        self._parts(ep)
        self._kp, self._gp = batch_params(opts, ep)
        self._a, self._g = batch_arrays(opts, ep, num_envs, self._fns)
        self._view = np.zeros(1)  # no tick of the loop reads it
        n = num_envs
        self._obs = np.zeros((n,) + self.single_observation_space.shape)
        self._rewards, self._done = np.zeros(n), np.zeros(n, dtype=bool)
        self._needs_reset = np.zeros(n, dtype=bool)
        self._t_ns = np.zeros(n, np.int64)
        self._periods = np.zeros(n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self.run_seeds = np.zeros(n, np.int64)

    def _parts(self, ep: Episode) -> None:
        if ep.cfg.network.simulator != "parametric":  # its kernel is the parametric channel
            raise ValueError(f"network.simulator={ep.cfg.network.simulator!r}: the batched "
                             "form runs the parametric channel; use SyncVectorEnv")  # fmt: skip
        for run in (ep.mac, ep.loss):
            if not run.part.compiled:
                raise ValueError(f"{run.part.label} has no compiled form: the batched form "
                                 "needs one; use gymnasium.vector.SyncVectorEnv")  # fmt: skip
        if ep.leadership is not None:  # its kernel reads a leader schedule drawn in advance
            raise ValueError(f"{ep.leadership.part.label} decides during the run: the batched "
                             "form needs a schedule; use SyncVectorEnv")  # fmt: skip
        handover = ep.cfg.leadership.handover
        if handover != "shared":  # its kernel keeps one controller state for the whole team
            raise ValueError(f"leadership.handover={handover!r}: the batched form keeps one "
                             "shared controller state; use SyncVectorEnv")  # fmt: skip
        # the cfuncs, kept alive while the loop holds their addresses; the loop never ticks
        # and follows a schedule, so it calls no sampling or leadership part (address 0)
        self._cfuncs = (mac_cfunc(type(ep.mac.impl).compiled, type(ep.mac.consts)),
                        loss_cfunc(type(ep.loss.impl).compiled, type(ep.loss.consts)))  # fmt: skip
        self._fns = np.array([f.address for f in self._cfuncs] + [0, 0], np.int64)

    # ---- episodes -----------------------------------------------------------------------------
    def _load(self, b: int, seed: int | None) -> None:
        """Environment ``b``'s next run: its seed and its draws."""
        if seed is not None:
            self._rngs[b] = seeding.np_random(seed)[0]
            run_seed = seed
        else:
            if self._rngs[b] is None:
                self._rngs[b] = seeding.np_random(None)[0]
            run_seed = int(self._rngs[b].integers(0, MAX_SEED))
        ep = prepare(self.opts.cfg.replace(seed=int(run_seed)))
        a = self._a
        a.exp_std[b], a.jitter_u[b], a.erase_u[b] = (ep.draws.exp_std, ep.draws.jitter_u,
                                                     ep.draws.erase_u)  # fmt: skip
        a.mac_draws[b], a.loss_draws[b] = ep.mac.draws, ep.loss.draws
        a.loss_state[b], a.leaders[b] = ep.loss.state, ep.leaders
        self.run_seeds[b] = run_seed

    def _reset_rows(self, rows: np.ndarray, seeds: list[int | None]) -> None:
        for b, s in zip(rows, seeds, strict=True):
            self._load(int(b), s)
        kernel.reset_envs(self._kp, self._gp, rows, self._a, self._g, self._view, self._obs)
        self._periods[rows] = self._kp.period0_s
        self._t_ns[rows] = self._gp.tick_ns
        self._needs_reset[rows] = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Start every environment (seed ``seed + i``, or ``seed[i]``)."""
        n = self.num_envs
        seeds = vector_seeds(seed, n)
        self._reset_rows(np.arange(n), seeds)
        return self._obs.copy(), self._info(np.ones(n, dtype=bool))

    def step(self, actions: Any):
        """One decision of every environment; those that ended at the previous step are
        reset instead (reward 0, their action ignored). Raises after :meth:`close`."""
        if getattr(self, "closed", False):
            raise RuntimeError("the environment is closed: make a new one")
        periods = self._periods_of(actions)
        resets = np.flatnonzero(self._needs_reset)
        live = np.flatnonzero(~self._needs_reset)
        self._rewards[:] = 0.0
        self._done[:] = False
        if resets.size:
            self._reset_rows(resets, [None] * resets.size)
        if live.size:
            self._periods[live] = periods[live]
            self._t_ns[live] = kernel.step_envs(self._kp, self._gp, live, self._periods,
                                                self._a, self._g, self._view, self._obs,
                                                self._rewards, self._done)  # fmt: skip
        self._needs_reset[:] = self._done
        trunc = np.zeros(self.num_envs, dtype=bool)
        info = self._info(np.ones(self.num_envs, dtype=bool))
        return self._obs.copy(), self._rewards.copy(), self._done.copy(), trunc, info

    def _periods_of(self, actions: Any) -> np.ndarray:
        """``(B,)`` periods (s) by the single environment's rule (:func:`period_of`)."""
        n, opts = self.num_envs, self.opts
        if opts.action_type == "discrete":
            a = np.asarray(actions)
            k = opts.periods_s.shape[0]
            if a.shape != (n,) or a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= k:
                raise ValueError(f"actions: expected {n} integers in [0, {k - 1}], shape ({n},)")
            return opts.periods_s[a]
        a = np.asarray(actions)
        a = a.astype(np.float64) if a.dtype.kind in "iuf" else np.full(n + 1, np.nan)
        if a.shape not in ((n,), (n, 1)) or not np.isfinite(a).all():
            raise ValueError(f"actions: expected {n} finite periods (s), shape ({n}, 1)")
        s = opts.cfg.sampling
        return align_periods_s(a.reshape(n), opts.cfg.frame.slot_s, s.t_min_s, s.t_max_s)

    def _info(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        dhat = self._a.fst[:, DHAT].copy()
        info = {"t_s": self._t_ns * 1e-9, "dhat_s": dhat, "period_s": self._periods.copy(),
                "run_seed": self.run_seeds.copy()}  # fmt: skip
        for k in list(info):
            info[f"_{k}"] = mask.copy()
        return info
