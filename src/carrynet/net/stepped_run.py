"""One episode of the compiled event loop of :mod:`carrynet.net.stepped`, from Python: its
arrays built from an :class:`~carrynet.net.episode.Episode`, the parts' cfuncs (their
addresses in the arrays), the packet log read back, a part's error raised, and the accessors
the gym environments use (as :class:`carrynet.net.reference.ReferenceLoop` offers them)."""

from __future__ import annotations

import numpy as np

from carrynet.config import HANDOVER_MODES
from carrynet.errors import SimulationError
from carrynet.net.compiled import (
    N_ARGS,
    N_OUT,
    NoConstants,
    closed_sampling_cfunc,
    leadership_cfunc,
    loss_cfunc,
    mac_cfunc,
    pack,
    sampling_cfunc,
)
from carrynet.net.episode import Episode
from carrynet.net.leadership import keep_leader
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import PacketLog
from carrynet.net.stepped import (
    DHAT,
    ERR,
    ERR_CAPACITY,
    ERR_LEADER,
    ERR_PENDING,
    ERR_PERIOD,
    ERR_T,
    ERR_V,
    LAST_E,
    LEAD_NOW,
    N_DH,
    N_FSTATE,
    N_ISTATE,
    N_PK,
    N_TS,
    NEXT_TICK,
    PER_S,
    LoopArrays,
    LoopParams,
    start,
)


def _owner(obj: object, name: str) -> type:
    """The class in ``obj``'s MRO that defines ``name``."""
    return next(c for c in type(obj).__mro__ if name in c.__dict__)


def closed_form_of(impl: object) -> bool:
    """True when the sampling policy ``impl`` has a ``compiled_closed`` pair that is its own:
    defined in the class that defines its ``tick`` and ``send_now`` or below it (a subclass
    that overrides ``tick`` or ``send_now`` without its own pair runs in the plain loop)."""
    if getattr(impl, "compiled_closed", None) is None:
        return False
    owner = _owner(impl, "compiled_closed")
    return all(issubclass(owner, _owner(impl, m)) for m in ("tick", "send_now"))


def has_compiled_form(ep: Episode) -> bool:
    """True when every part of ``ep`` can run here: compiled MAC, loss model and (dynamic)
    leadership policy, and a sampling policy with its own ``compiled_closed`` pair."""
    return (
        ep.mac.part.compiled
        and ep.loss.part.compiled
        and (ep.leadership is None or ep.leadership.part.compiled)
        and closed_form_of(ep.sampling.impl)
    )


class SteppedLoop:
    """One episode in the compiled loop: :attr:`kp` and :attr:`a` to pass to :func:`advance`
    and :func:`finish` (``a.fns``: the parts' cfunc addresses; :attr:`fns` keeps the cfuncs
    alive); :meth:`log` reads the packet log, :meth:`check` raises a part's error.

    ``closed=True``: the sampling policy's ``compiled_closed`` pair, which sees the plant view
    (:func:`has_compiled_form`); ``closed=False``: its open-loop ``compiled`` tick, for an
    episode that needs no plant (``ep.compiled``: no view read, no "send now")."""

    def __init__(self, ep: Episode, *, closed: bool = True) -> None:
        if not (has_compiled_form(ep) if closed else ep.compiled):
            raise ValueError("SteppedLoop: every part needs a compiled form")
        self.ep = ep
        cfg, cap, n = ep.cfg, ep.capacity, ep.cfg.n_robots
        tick_s = ep.tick_s
        tick_ns = to_ns(tick_s) if tick_s else 0
        horizon_ns = to_ns(cfg.horizon_s)
        period0 = ep.initial_period_s
        win0_s, win1_s = cfg.window_s
        samp = ep.sampling.impl
        self.kp = LoopParams(
            horizon_ns=horizon_ns, frame_ns=to_ns(cfg.frame_s), slot_ns=to_ns(cfg.frame.slot_s),
            trot_ns=ep.epoch_ns, n_robots=n, frame_s=cfg.frame_s, slot_s=cfg.frame.slot_s,
            d_max_s=cfg.channel.d_max_s, alpha_l=cfg.sampling.alpha_l, period0_s=period0,
            period0_ns=to_ns(period0), tick_ns=tick_ns,
            handover=HANDOVER_MODES.index(cfg.leadership.handover),
            lead_dynamic=int(ep.leadership is not None), win0_ns=to_ns(win0_s),
            win1_ns=to_ns(win1_s), triggers=int(bool(getattr(samp, "triggers", False))),
            lead0=cfg.leadership.static_leader,
        )  # fmt: skip
        n_ticks = horizon_ns // tick_ns + 2 if tick_ns else 1
        n_epochs = ep.leaders.shape[0]
        ist, fst = np.zeros(N_ISTATE, np.int64), np.zeros(N_FSTATE)
        n_ts = 2 + n_ticks + cap + n_epochs
        ts_t, ts_v = np.zeros(n_ts), np.zeros(n_ts)
        state = ep.sampling.state.copy()
        ph, dr = ep.phases, ep.draws
        if ep.leadership is not None:
            lead_c, lead_s = pack(ep.leadership.consts), ep.leadership.state.copy()
            lead_fn = leadership_cfunc(type(ep.leadership.impl).compiled,
                                       type(ep.leadership.consts))  # fmt: skip
        else:  # a schedule policy: never called
            lead_c, lead_s = pack(NoConstants()), np.zeros(1)
            lead_fn = leadership_cfunc(keep_leader, NoConstants)
        self.a = LoopArrays(
            ist=ist, fst=fst, gen_ns=np.zeros(cap, np.int64), sender=np.zeros(cap, np.int64),
            tx_s=np.zeros(cap), delay_s=np.zeros(cap), status=np.zeros(cap, np.int8),
            pend_t=np.zeros(cap), pend_d=np.zeros(cap), pend_j=np.zeros(cap, np.int64),
            ts_t=ts_t, ts_v=ts_v, dh_t=np.zeros(cap + n_epochs + 1),
            dh_v=np.zeros(cap + n_epochs + 1), samp_state=state, st_init=state.copy(),
            st_all=np.tile(state, (n, 1)), per_all=np.full(n, period0),
            dh_all=np.full(n, np.nan), air=np.zeros(n), leaders=ep.leaders.copy(),
            phase_start=ph.start_s, jit_lo=ph.jitter_lo_s, jit_hi=ph.jitter_hi_s,
            exp_mean=ph.exp_mean_s, p_erase=ph.p_erase, exp_std=dr.exp_std,
            jitter_u=dr.jitter_u, erase_u=dr.erase_u, mac_consts=pack(ep.mac.consts),
            mac_draws=ep.mac.draws, loss_consts=pack(ep.loss.consts), loss_draws=ep.loss.draws,
            loss_state=ep.loss.state.copy(), samp_consts=pack(ep.sampling.consts),
            lead_consts=lead_c, lead_state=lead_s, args=np.zeros(N_ARGS), out=np.zeros(N_OUT),
            fns=np.zeros(4, np.int64),
        )  # fmt: skip
        if closed:
            samp_fn = closed_sampling_cfunc(*type(samp).compiled_closed, type(ep.sampling.consts))
        else:
            samp_fn = sampling_cfunc(type(samp).compiled, type(ep.sampling.consts))
        # the cfuncs, kept alive while their addresses are in use
        self.fns = (
            mac_cfunc(type(ep.mac.impl).compiled, type(ep.mac.consts)),
            loss_cfunc(type(ep.loss.impl).compiled, type(ep.loss.consts)),
            samp_fn,
            lead_fn,
        )
        self.a.fns[:] = [f.address for f in self.fns]
        start(self.kp, self.a)

    @property
    def n_packets(self) -> int:
        return int(self.a.ist[N_PK])

    @property
    def dhat(self) -> float:
        return float(self.a.fst[DHAT])

    @property
    def period_s(self) -> float:
        return float(self.a.fst[PER_S])

    def check(self) -> None:
        """Raise the ``SimulationError`` of a part that broke its contract, if one did."""
        code, ep = int(self.a.ist[ERR]), self.ep
        value, t_s = float(self.a.fst[ERR_V]), float(self.a.fst[ERR_T])
        if code == ERR_CAPACITY:
            raise SimulationError(
                f"{ep.sampling.part.label} sent more packets than its min_period_s allows"
            )
        if code == ERR_PERIOD:
            raise SimulationError(
                f"{ep.sampling.part.label} returned the period {value!r} s at t={t_s:.3f} s"
            )
        if code == ERR_PENDING:  # the pending arrays hold every packet here: a broken MAC
            raise SimulationError(
                f"{ep.mac.part.label}: more than {int(value)} packets in flight at t={t_s:.3f} s"
            )
        if code == ERR_LEADER:
            raise SimulationError(
                f"{ep.leadership.part.label}: it returned a leader out of range ({int(value)!r})"
            )

    @property
    def sampling_state(self) -> np.ndarray:
        """The live sampling state ``(S,)`` (writable: a caller may set it before a tick)."""
        return self.a.samp_state

    @property
    def next_tick_ns(self) -> int | None:
        return int(self.a.ist[NEXT_TICK]) if self.kp.tick_ns > 0 else None

    def rows_from(self, start: int) -> list[tuple[int, int, float, float, int]]:
        """The packet rows ``(gen_ns, sender, tx_s, delay_s, status)`` from ``start`` on."""
        a, n = self.a, int(self.a.ist[N_PK])
        cols = (a.gen_ns, a.sender, a.tx_s, a.delay_s, a.status)
        return list(zip(*(c[start:n].tolist() for c in cols), strict=True))

    def dhat_from(self, start: int) -> tuple[list[float], list[float]]:
        """The ``D_hat`` series points ``(times, values)`` from ``start`` on."""
        n = int(self.a.ist[N_DH])
        return self.a.dh_t[start:n].tolist(), self.a.dh_v[start:n].tolist()

    def set_leader(self, epoch: int, robot: int) -> None:
        """The plain loop's ``set_leader``: ``robot`` leads rotation epoch ``epoch``."""
        if self.kp.lead_dynamic:
            raise ValueError(f"{self.ep.leadership.part.label} decides during the run")
        leaders, n = self.a.leaders, self.kp.n_robots
        last = len(leaders) - 1
        if not 0 <= epoch <= last:
            raise ValueError(f"epoch={epoch} is out of range: allowed [0, {last}]")
        if not 0 <= robot < n:
            raise ValueError(f"robot={robot} is out of range: allowed [0, {n - 1}]")
        k = int(self.a.ist[N_PK])
        if k and min(int(self.a.gen_ns[k - 1]) // self.kp.trot_ns, last) >= epoch:
            raise ValueError(f"epoch {epoch} has begun: its packets already have a leader")
        leaders[epoch] = robot

    def leaders_so_far(self) -> np.ndarray:
        """The leaders, a dynamic policy's undecided frames held by its current leader."""
        out = self.a.leaders.copy()
        if self.kp.lead_dynamic:
            out[self.a.ist[LAST_E] + 1 :] = self.a.ist[LEAD_NOW]
        return out

    def log(self) -> PacketLog:
        """The packets generated so far and the ``T_s`` and ``D_hat`` series."""
        a, ep = self.a, self.ep
        n, n_ts, n_dh = int(a.ist[N_PK]), int(a.ist[N_TS]), int(a.ist[N_DH])
        return PacketLog(
            gen_time_s=a.gen_ns[:n] * 1e-9, sender=a.sender[:n].copy(),
            tx_time_s=a.tx_s[:n].copy(), delay_s=a.delay_s[:n].copy(),
            status=a.status[:n].copy(), ts_time_s=a.ts_t[:n_ts].copy(),
            ts_s=a.ts_v[:n_ts].copy(), dhat_time_s=a.dh_t[:n_dh].copy(),
            dhat_s=a.dh_v[:n_dh].copy(), leaders=self.leaders_so_far(), t_rot_s=ep.epoch_s,
            horizon_s=ep.cfg.horizon_s,
        )  # fmt: skip
