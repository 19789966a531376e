"""Sampling policies: how often the leader broadcasts, §III-D and [A8].

The network owns the delay estimate ``D_hat`` (an EWMA of the delay of every packet that
arrived, late ones included, [A6]; weight ``sampling.alpha_l``) and hands it to the policy. A
policy is an object registered with :func:`register_sampling` (``sampling.policy``) that
declares a frozen ``Params`` dataclass (``[sampling.params]``) and implements
:class:`SamplingPolicy`: every ``tick_s`` (``None``: never) the network calls
``tick(t_s, dhat_s, state, consts)``, and the period it returns applies from the next sample
on. ``state`` is the policy's float64 array for the run (``initial_state``), ``consts`` the
NamedTuple of numbers it built from its parameters (``constants``).

A policy whose ``compiled`` is an ``@njit`` function of the ``tick`` signature runs in the
compiled kernel; with ``compiled = None`` it runs in the plain reference loop through its
Python ``tick``. A policy with ``reads_plant = True`` also receives ``plant`` (a
:class:`~carrynet.cosim.PlantView`), and the co-simulation then runs closed-loop. A policy with
``triggers = True`` (event-triggered sampling, :mod:`carrynet.net.event`) is asked after every
tick ``send_now(t_s, last_sent_s, state, consts[, plant])``: True generates the next packet at
the tick instead of at ``last_sent_s + T_s``; such a policy runs in the plain loop. By default
no policy triggers, and the loops schedule packets by the period alone.

Built-ins: ``fixed`` (S0, Baseline) and ``delay_aware``, the FF+PI controller of [A8] (and, in
their own modules, ``oracle`` and ``event_triggered``). The
scalar functions below are the one specification that both loops execute.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.channel import QUEUE_MODELS
from carrynet.net.compiled import NoConstants, python_form
from carrynet.net.lazyjit import njit
from carrynet.params import NoParams, Params, param
from carrynet.parts import Part, registry


def ewma(dhat_s: float, delay_s: float, alpha_l: float) -> float:
    """``D_hat <- alpha_L D_hat + (1 - alpha_L) D_k``; the first sample initialises (nan in)."""
    if math.isnan(dhat_s):
        return delay_s
    return alpha_l * dhat_s + (1.0 - alpha_l) * delay_s


def feedforward_period_s(
    frame_s: float, target_s: float, b_floor_s: float, eps_s: float, queue_model: int
) -> float:
    """``T_ff = T_f / rho*`` where ``rho*`` inverts the queueing law at
    ``W_q* = max(eps, L* - B_floor)``: paper ``rho* = W/(T_f + W)``, M/D/1 ``2W/(T_f + 2W)``;
    with no queue term (``none``) the controller keeps the paper's law, its own model of the
    network (as under ns-3, whose queue is not a formula)."""
    wq = max(eps_s, target_s - b_floor_s)
    rho = 2.0 * wq / (frame_s + 2.0 * wq) if queue_model == 1 else wq / (frame_s + wq)
    return frame_s / rho


def align_period_s(period_s: float, slot_s: float, t_min_s: float, t_max_s: float) -> float:
    """Clamp to ``[T_min, T_max]``, then round up to a whole number of slots, staying inside
    the bounds (so 0.022 -> 0.024 and 0.12 -> 0.12 with 4 ms slots) [A11]."""
    p = min(max(period_s, t_min_s), t_max_s)
    k = math.ceil(p / slot_s - 1e-9)
    if k * slot_s > t_max_s + 1e-12:
        k -= 1
    k = max(k, 1)
    return k * slot_s


class FfpiConsts(NamedTuple):
    """Everything one FF+PI update reads ([A8]): ``T_ff``, the update interval ``dt_u = K
    T_f``, the target ``L*``, the deadband, the gains, the filter weights, the period bounds
    and the slot the period is rounded to (all s, gains dimensionless)."""

    t_ff_s: float
    dt_u_s: float
    target_s: float
    deadband_s: float
    kp: float
    ki: float
    gamma: float
    beta_up: float
    beta_down: float
    t_min_s: float
    t_max_s: float
    slot_s: float


def ffpi_update(filt_s: float, integ: float, dhat_s: float, c: FfpiConsts) -> tuple[float, float]:
    """One controller update ([A8] steps 2a-2d). Returns the new unrounded filter state and
    integral; the applied period is ``align_period_s(filter state)``.

    ``e = D_hat - L*`` (0 inside the deadband), ``I <- I + e dt_u`` clamped so that
    ``T_ff + (1-gamma) K_i I`` stays in ``[T_min, T_max]``;
    ``T_c = T_ff + (1-gamma)(K_p e + K_i I)``;
    ``T <- beta T_prev + (1-beta) T_c`` with ``beta_up`` when ``T_c > T_prev``, else ``beta_down``.
    """
    e = dhat_s - c.target_s
    if abs(e) < c.deadband_s:
        e = 0.0
    integ = integ + e * c.dt_u_s
    gain = (1.0 - c.gamma) * c.ki
    if gain > 0.0:
        lo = (c.t_min_s - c.t_ff_s) / gain
        hi = (c.t_max_s - c.t_ff_s) / gain
        integ = min(max(integ, lo), hi)
    t_c = c.t_ff_s + (1.0 - c.gamma) * (c.kp * e + c.ki * integ)
    beta = c.beta_up if t_c > filt_s else c.beta_down
    return beta * filt_s + (1.0 - beta) * t_c, integ


ewma_nb = njit(cache=True)(ewma)
align_period_s_nb = njit(cache=True)(align_period_s)
ffpi_update_nb = njit(cache=True)(ffpi_update)


@runtime_checkable
class SamplingPolicy(Protocol):
    """What the network asks of a sampling policy (times in s)."""

    Params: ClassVar[type[Params]]
    #: ``@njit tick(t_s, dhat_s, state, consts) -> period_s`` for the kernel, or None.
    compiled: ClassVar[Callable[..., float] | None]
    #: True: ``tick`` also receives ``plant=`` and the co-simulation runs closed-loop.
    reads_plant: ClassVar[bool]
    #: True: ``send_now`` is asked after every tick (plain loop only).
    triggers: ClassVar[bool]

    def tick_s(self, params: Params, cfg: RunConfig) -> float | None:
        """Interval between ``tick`` calls, or None for a policy that never changes."""
        ...

    def initial_period_s(self, params: Params, cfg: RunConfig) -> float: ...

    def min_period_s(self, params: Params, cfg: RunConfig) -> float:
        """The shortest period the policy can return (sizes the packet buffers)."""
        ...

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple: ...

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray: ...

    def tick(self, t_s: float, dhat_s: float, state: np.ndarray, consts: NamedTuple,
             plant: Any = None) -> float: ...  # fmt: skip

    def send_now(self, t_s: float, last_sent_s: float, state: np.ndarray, consts: NamedTuple,
                 plant: Any = None) -> bool:  # fmt: skip
        """After the tick at ``t_s`` (a policy with ``triggers``): True to generate the next
        packet now; ``last_sent_s`` is the generation time of the last packet (-inf: none)."""
        ...


class SamplingBase:
    """Defaults: no parameters or constants, never ticks, starts at ``sampling.t_fixed_s``,
    can go down to ``sampling.t_min_s``, a one-element state; Python ``tick`` taken from the
    compiled function."""

    Params: ClassVar[type[Params]] = NoParams
    compiled: ClassVar[Callable[..., float] | None] = None
    reads_plant: ClassVar[bool] = False
    triggers: ClassVar[bool] = False

    def tick_s(self, params: Params, cfg: RunConfig) -> float | None:
        return None

    def initial_period_s(self, params: Params, cfg: RunConfig) -> float:
        return cfg.sampling.t_fixed_s

    def min_period_s(self, params: Params, cfg: RunConfig) -> float:
        return min(cfg.sampling.t_fixed_s, cfg.sampling.t_min_s)

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple:
        return NoConstants()

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray:
        return np.array([self.initial_period_s(params, cfg)])

    def tick(self, t_s, dhat_s, state, consts, plant=None) -> float:
        if self.compiled is None:
            raise NotImplementedError(f"{type(self).__name__} must implement tick")
        return float(python_form(type(self).compiled)(t_s, dhat_s, state, consts))

    def send_now(self, t_s, last_sent_s, state, consts, plant=None) -> bool:
        return False


@njit(cache=True)
def fixed_tick(t_s, dhat_s, state, c):
    """The period never changes: ``state[0]``."""
    return state[0]


class FixedPeriod(SamplingBase):
    """S0 and Baseline: ``T_s = T_fixed`` throughout (not slot-rounded)."""

    compiled = fixed_tick

    def min_period_s(self, params: Params, cfg: RunConfig) -> float:
        return cfg.sampling.t_fixed_s


@dataclass(frozen=True)
class FfpiParams(Params):
    """The FF+PI controller's gains and targets ([A8], Table ``tab:sim-params``)."""

    target_s: float = param(0.06, 0.0, None, lo_open=True, doc="L* = D*")
    b_floor_s: float = param(0.012, 0.0, None, doc="B_floor")
    eps_s: float = param(0.001, 0.0, None, lo_open=True, doc="floor of W_q*")
    kp: float = param(1.2, 0.0, None, doc="K_p,Ts")
    ki: float = param(0.18, 0.0, None, doc="K_i,Ts")
    gamma: float = param(0.25, 0.0, 1.0, doc="share of the feed-forward")
    deadband_s: float = param(0.005, 0.0, None, doc="delta")
    beta_up: float = param(0.30, 0.0, 1.0, doc="filter weight when T_c > T (sigma)")
    beta_down: float = param(0.85, 0.0, 1.0, doc="filter weight otherwise")


@njit(cache=True)
def ffpi_tick(t_s, dhat_s, state, c):
    """``state = [filter T (unrounded), integral I, applied period]``; no update before the
    first delay sample ([A8] step 4)."""
    if np.isnan(dhat_s):
        return state[2]
    filt_s, integ = ffpi_update_nb(state[0], state[1], dhat_s, c)
    period_s = align_period_s_nb(filt_s, c.slot_s, c.t_min_s, c.t_max_s)
    state[0] = filt_s
    state[1] = integ
    state[2] = period_s
    return period_s


class DelayAwareFFPI(SamplingBase):
    """S1 and S2: the feed-forward + PI controller with asymmetric filter and slot alignment."""

    Params = FfpiParams
    compiled = ffpi_tick

    def tick_s(self, params: FfpiParams, cfg: RunConfig) -> float:
        return cfg.sampling.k_frames * cfg.frame_s

    def min_period_s(self, params: FfpiParams, cfg: RunConfig) -> float:
        s = cfg.sampling
        return min(s.t_fixed_s, align_period_s(s.t_min_s, cfg.frame.slot_s, s.t_min_s, s.t_max_s))

    def check_config(self, params: FfpiParams, cfg: RunConfig) -> None:
        """Every period it applies lies in ``[T_min, T_max]``: the bounds hold a whole number
        of slots (its periods are slot multiples, [A11]; otherwise the rounding would leave
        them, 0.048 or 0.052 s for bounds 0.05..0.05 with 4 ms slots) and the first period
        ``T_fixed`` lies inside them. Refused in one line otherwise."""
        s, slot = cfg.sampling, cfg.frame.slot_s
        k = max(1, math.ceil(s.t_min_s / slot - 1e-9))
        if k * slot > s.t_max_s + 1e-12:
            # the neighbouring multiples; not 0 below one slot, since t_min_s must be > 0
            near = f"{k * slot:g}" + (f" or {(k - 1) * slot:g}" if k > 1 else "")
            raise ConfigError(
                f"sampling.t_min_s={s.t_min_s:g} .. sampling.t_max_s={s.t_max_s:g} holds no "
                f"multiple of frame.slot_s={slot:g} (sampling policy 'delay_aware' applies "
                f"whole slots): widen the bounds to include one, e.g. {near}"
            )
        if not s.t_min_s <= s.t_fixed_s <= s.t_max_s:
            raise ConfigError(
                f"sampling.t_fixed_s={s.t_fixed_s:g}, the first period of sampling policy "
                f"'delay_aware', is outside sampling.t_min_s={s.t_min_s:g} .. "
                f"sampling.t_max_s={s.t_max_s:g}"
            )

    def constants(self, params: FfpiParams, cfg: RunConfig) -> FfpiConsts:
        s, q = cfg.sampling, QUEUE_MODELS[cfg.channel.queue_model]
        t_ff = feedforward_period_s(cfg.frame_s, params.target_s, params.b_floor_s,
                                    params.eps_s, q)  # fmt: skip
        return FfpiConsts(
            t_ff_s=t_ff,
            dt_u_s=self.tick_s(params, cfg),
            target_s=params.target_s,
            deadband_s=params.deadband_s,
            kp=params.kp,
            ki=params.ki,
            gamma=params.gamma,
            beta_up=params.beta_up,
            beta_down=params.beta_down,
            t_min_s=s.t_min_s,
            t_max_s=s.t_max_s,
            slot_s=cfg.frame.slot_s,
        )

    def initial_state(self, params: FfpiParams, cfg: RunConfig) -> np.ndarray:
        t0 = cfg.sampling.t_fixed_s
        return np.array([t0, 0.0, t0])


def register_sampling(name: str, policy: Any, *, replace: bool = False) -> Part:
    """Make ``policy`` (an object with the :class:`SamplingPolicy` methods, usually derived
    from :class:`SamplingBase`) available as ``sampling.policy = name``; ``replace``: see
    :func:`carrynet.net.mac.register_mac`."""
    return registry("sampling").register(name, policy, replace=replace)


register_sampling("fixed", FixedPeriod())
register_sampling("delay_aware", DelayAwareFFPI())
