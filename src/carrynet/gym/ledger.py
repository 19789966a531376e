"""The running objective of an episode: ``J_combined`` so far, kept as it grows, so that the
reward of a step is minus its increment and the rewards of an episode sum to
``-J_combined`` of :func:`carrynet.metrics.comm_metrics` on the episode's packet log.

``J(t)`` is the metric of the run cut at ``t`` (docs/gym.md, "Reward"):

- ``J_D(t) = w_D / |W| * integral over [0, t) of max(0, D_hat - D*)^2`` and
  ``J_rate(t) = w_rate / |W| * integral over [0, t) of T_f / T_s``, restricted to the
  evaluation window ``W`` (these two add up over time);
- ``C_loss(t) = alpha * lost / generated`` and ``C_delay(t) = beta * mean delay``, over the
  packets generated in ``W`` before ``t`` (ratios, so their increments telescope).

The scalar functions are the one specification: the single environment calls them as they
are, the batched one compiled (``*_nb``), so both give the same numbers.

Over a loop with per-receiver outcomes (ns-3: ``loop.rx_status``, docs/ns3.md, "Gym over
ns-3") ``C_loss`` and ``C_delay`` are over (packet, follower) pairs, as the metrics define them
for such logs: at ``t``, the pairs whose fate is known (arrived, or past the packet's deadline
``d_max``), and every pair at the horizon, so that the rewards still sum to ``-J_combined``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from carrynet.config import RunConfig
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import DELIVERED, DROPPED, SENDER

#: Names of the parts of ``J``, in the order of :func:`objective`.
PARTS = ("J_D", "J_rate", "C_loss", "C_delay")


def overlap_s(t_from: float, t_to: float, w0: float, w1: float) -> float:
    """Length of ``[t_from, t_to) ∩ [w0, w1)`` (s)."""
    a = min(max(t_from, w0), w1)
    b = min(max(t_to, w0), w1)
    return b - a if b > a else 0.0


def violation_area(area: float, width_s: float, dhat_s: float, d_star_s: float) -> float:
    """``area`` plus ``max(0, D_hat - D*)^2`` times ``width_s`` (a piece's part of the
    window, :func:`overlap_s`); no violation while ``D_hat`` is nan (before the first
    arrival)."""
    if dhat_s != dhat_s:
        return area
    e = dhat_s - d_star_s
    if e <= 0.0:
        return area
    return area + e * e * width_s


def rate_area(area: float, width_s: float, frame_s: float, period_s: float) -> float:
    """``area`` plus ``T_f / T_s`` times ``width_s``."""
    return area + frame_s / period_s * width_s


def packet_counts(gen_s: float, status: int, w0: float, w1: float) -> tuple[int, int, int]:
    """``(counted, lost, has_delay)`` of one packet: in the window by generation time; lost
    unless delivered; a delay unless dropped (never sent)."""
    if gen_s < w0 or gen_s >= w1:
        return 0, 0, 0
    return 1, int(status != DELIVERED), int(status != DROPPED)


def objective(area_d: float, area_r: float, n_total: int, n_lost: int, sum_delay_s: float,
              n_delay: int, w_d: float, w_rate: float, alpha: float, beta: float,
              window_s: float) -> tuple[float, float, float, float]:  # fmt: skip
    """``(J_D, J_rate, C_loss, C_delay)`` so far; a ratio without packets counts 0."""
    c_loss = alpha * (n_lost / n_total) if n_total > 0 else 0.0
    c_delay = beta * (sum_delay_s / n_delay) if n_delay > 0 else 0.0
    return w_d * (area_d / window_s), w_rate * (area_r / window_s), c_loss, c_delay


def reward_of(prev: tuple, now: tuple, weights: tuple) -> float:
    """``-sum_c weight_c (now_c - prev_c)`` over the four parts."""
    return -(
        weights[0] * (now[0] - prev[0])
        + weights[1] * (now[1] - prev[1])
        + weights[2] * (now[2] - prev[2])
        + weights[3] * (now[3] - prev[3])
    )


def recent_loss(ring_gen_ns, ring_lost, count: int, lo_ns: int, hi_ns: int) -> float:
    """Share lost among the packets generated in ``[lo_ns, hi_ns)`` (0 when none), from the
    ring buffers ``(R,)`` of generation times and lost flags of the last ``count`` packets
    (packet ``j`` at ``j % R``), scanned from the newest."""
    size = ring_gen_ns.shape[0]
    n = 0
    lost = 0
    j = count - 1
    while j >= 0 and j > count - 1 - size:
        g = ring_gen_ns[j % size]
        if g < lo_ns:
            break
        if g < hi_ns:
            n += 1
            lost += ring_lost[j % size]
        j -= 1
    return lost / n if n > 0 else 0.0


overlap_s_nb = njit(cache=True)(overlap_s)
violation_area_nb = njit(cache=True)(violation_area)
rate_area_nb = njit(cache=True)(rate_area)
packet_counts_nb = njit(cache=True)(packet_counts)
objective_nb = njit(cache=True)(objective)
recent_loss_nb = njit(cache=True)(recent_loss)


def metric_constants(cfg: RunConfig) -> tuple[float, float, float, float, float, float, float]:
    """``(w_D, w_rate, alpha, beta, |W|, w0, w1)`` of ``cfg``'s metrics."""
    m = cfg.metrics
    w0, w1 = cfg.window_s
    return m.w_d, m.w_rate, m.alpha, m.beta, w1 - w0, w0, w1


class Ledger:
    """The running objective of one episode in the single environment, fed from the event
    loop's packet rows and ``D_hat`` series (:meth:`update`; the plain loop or the compiled
    one)."""

    def __init__(self, cfg: RunConfig, period0_s: float, capacity: int) -> None:
        self.cfg = cfg
        self.consts = metric_constants(cfg)
        self.d_star_s, self.frame_s = cfg.metrics.d_star_s, cfg.frame_s
        self.area_d = self.area_r = self.sum_delay_s = 0.0
        self.n_total = self.n_lost = self.n_delay = 0
        self.last_d = self.last_r = 0.0  # ends of the D_hat and T_s pieces integrated so far
        self.dhat_s = float("nan")
        self.period_s = period0_s
        self.gen_ns = np.zeros(capacity, np.int64)
        self.lost = np.zeros(capacity, np.int8)
        self.rows = self.points = 0  # packet rows and D_hat points read so far
        self._rx_loop = None  # a loop with per-receiver outcomes (ns-3), once seen

    def update(self, loop, t_end_ns: int) -> None:
        """Read the packets and ``D_hat`` points ``loop`` added, and integrate to
        ``t_end_ns`` with the period in force (:attr:`period_s`)."""
        _, _, _, _, _, w0, w1 = self.consts
        for t_ns, _lead, _tx, d, status in loop.rows_from(self.rows):
            c, lost, has_d = packet_counts(t_ns * 1e-9, status, w0, w1)
            self.n_total += c
            self.n_lost += lost
            if has_d:
                self.sum_delay_s += d
                self.n_delay += 1
            self.gen_ns[self.rows] = t_ns
            self.lost[self.rows] = int(status != DELIVERED)
            self.rows += 1
        if getattr(loop, "rx_status", None) is not None:
            self._rx_loop = loop
            self._receiver_counts(t_end_ns)
        dh_t, dh_v = loop.dhat_from(self.points)
        for t_s, v in zip(dh_t, dh_v, strict=True):
            width = overlap_s(self.last_d, t_s, w0, w1)
            self.area_d = violation_area(self.area_d, width, self.dhat_s, self.d_star_s)
            self.last_d, self.dhat_s = t_s, v
            self.points += 1
        self.integrate(t_end_ns * 1e-9)

    def _known_pairs(self, t_ns: int, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(status, delay_s)`` ``(P, N)`` of the packets read so far, and the mask of the
        (packet, follower) pairs of the ``sel`` ``(P,)`` packets whose fate is known at
        ``t_ns`` (arrived, or past the deadline; all at the horizon)."""
        loop, n = self._rx_loop, self.rows
        st, dl = loop.rx_status[:n], loop.rx_delay[:n]
        pairs = (st != SENDER) & sel[:, None]
        if t_ns < to_ns(self.cfg.horizon_s):
            due = self.gen_ns[:n] + to_ns(self.cfg.channel.d_max_s) <= t_ns
            pairs &= due[:, None] | np.isfinite(dl)
        return st, dl, pairs

    def _receiver_counts(self, t_ns: int) -> None:
        """The loss and delay counts over the known (packet, follower) pairs of the window."""
        _, _, _, _, _, w0, w1 = self.consts
        g = self.gen_ns[: self.rows] * 1e-9
        st, dl, pairs = self._known_pairs(t_ns, (g >= w0) & (g < w1))
        got = pairs & np.isfinite(dl)
        self.n_total = int(pairs.sum())
        self.n_lost = int((pairs & (st != DELIVERED)).sum())
        self.sum_delay_s, self.n_delay = float(dl[got].sum()), int(got.sum())

    def integrate(self, t_s: float) -> None:
        """Close the pieces of ``D_hat`` and ``T_s`` at ``t_s``."""
        _, _, _, _, _, w0, w1 = self.consts
        width_d, width_r = overlap_s(self.last_d, t_s, w0, w1), overlap_s(self.last_r, t_s, w0, w1)
        self.area_d = violation_area(self.area_d, width_d, self.dhat_s, self.d_star_s)
        self.area_r = rate_area(self.area_r, width_r, self.frame_s, self.period_s)
        self.last_d = self.last_r = t_s

    def objective(self) -> tuple[float, float, float, float]:
        """``(J_D, J_rate, C_loss, C_delay)`` so far."""
        w_d, w_rate, alpha, beta, window, _, _ = self.consts
        return objective(self.area_d, self.area_r, self.n_total, self.n_lost, self.sum_delay_s,
                         self.n_delay, w_d, w_rate, alpha, beta, window)  # fmt: skip

    def loss_rate(self) -> float:
        """Lost over generated, so far (0 before any packet)."""
        return self.n_lost / self.n_total if self.n_total else 0.0

    def recent_loss(self, t_ns: int, window_ns: int) -> float:
        """Share lost among the packets whose deadline fell in ``(t - window, t]``: generated
        in ``[t - D_max - window, t - D_max)``, so every one's fate is known at ``t``."""
        hi = t_ns - to_ns(self.cfg.channel.d_max_s)
        if self._rx_loop is not None:  # per (packet, follower) pair
            g = self.gen_ns[: self.rows]
            st, _, pairs = self._known_pairs(t_ns, (g >= hi - window_ns) & (g < hi))
            n = int(pairs.sum())
            return int((pairs & (st != DELIVERED)).sum()) / n if n else 0.0
        return recent_loss(self.gen_ns, self.lost, self.rows, hi - window_ns, hi)
