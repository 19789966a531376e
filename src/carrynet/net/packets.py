"""What every part of the communication layer shares: packet status codes, the packet log of
one run, the channel's raw random draws, and the per-packet context a MAC is called with.

This module imports nothing else of the network, so that the channel, the MACs, the policies,
the kernel, the reference loop, the metrics and the co-simulation can all import it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd

from carrynet.rng import stream

#: Packet status codes (``PacketLog.status``), in the order of :data:`STATUS_NAMES`.
DELIVERED, ERASED, LATE, DROPPED = 0, 1, 2, 3
STATUS_NAMES = ("delivered", "erased", "late", "dropped")
#: ``PacketLog.receiver_status`` of a packet's own sender (it is no receiver of it).
SENDER = -1


class TxContext(NamedTuple):
    """What a MAC's ``transmit`` knows about the packet it carries (all integers are exact).

    t_ns: generation time (ns); sender: 0-based robot; j: packet index (its row in the
    draws); period_s: the sampling period in force; n_robots: team size; slot_ns, frame_ns:
    the frame's slot and frame (ns); frame_s: ``T_f`` (s).
    """

    t_ns: int
    sender: int
    j: int
    period_s: float
    n_robots: int
    slot_ns: int
    frame_ns: int
    frame_s: float


@dataclass(frozen=True)
class ChannelDraws:
    """Raw random draws of one run, indexed by packet number ``j`` (common random numbers:
    packet ``j`` of every scenario run with the same seed sees the same draws).

    exp_std, jitter_u, erase_u: ``(P,)`` standard exponential, uniform, uniform (streams
    ``delay.exp``, ``delay.jitter``, ``erasure``). The MAC and the loss model draw their own.
    """

    exp_std: np.ndarray
    jitter_u: np.ndarray
    erase_u: np.ndarray

    @classmethod
    def draw(cls, seed: int, capacity: int) -> ChannelDraws:
        """The channel's draws for ``capacity`` packets from the run's named streams."""
        return cls(
            exp_std=stream(seed, "delay.exp").standard_exponential(capacity),
            jitter_u=stream(seed, "delay.jitter").random(capacity),
            erase_u=stream(seed, "erasure").random(capacity),
        )


@dataclass(frozen=True)
class PacketLog:
    """Everything the network did in one run.

    Per packet (shape ``(n_packets,)``): ``gen_time_s``, ``sender`` (0-based robot),
    ``tx_time_s`` (start of transmission; nan if dropped), ``delay_s`` (drawn end-to-end
    delay; nan if dropped), ``status`` (0 delivered, 1 erased, 2 late, 3 dropped).
    Series (step functions, value holds from its time on): ``ts_time_s, ts_s`` (the period in
    force), ``dhat_time_s, dhat_s`` (the network's EWMA delay estimate after each arrival).
    ``leaders``: leader of each rotation epoch of ``t_rot_s``.

    Per (packet, receiver) (shape ``(n_packets, n_robots)``, docs/model.md §5 "Per-receiver
    outcomes"): ``rx_status`` (the status codes above at each robot, :data:`SENDER` at the
    packet's sender) and ``rx_delay_s`` (generation to reception at that robot; nan where it
    never arrived). None for a model where every receiver shares the packet's one fate (the
    parametric channel): :meth:`receiver_status` and :meth:`receiver_delay_s` then fill every
    receiver with it.
    """

    gen_time_s: np.ndarray
    sender: np.ndarray
    tx_time_s: np.ndarray
    delay_s: np.ndarray
    status: np.ndarray
    ts_time_s: np.ndarray
    ts_s: np.ndarray
    dhat_time_s: np.ndarray
    dhat_s: np.ndarray
    leaders: np.ndarray
    t_rot_s: float
    horizon_s: float
    rx_status: np.ndarray | None = None
    rx_delay_s: np.ndarray | None = None

    @property
    def per_receiver(self) -> bool:
        """True when receivers have their own outcomes (``rx_status`` is set)."""
        return self.rx_status is not None

    def receiver_status(self, n_robots: int) -> np.ndarray:
        """``(n_packets, n_robots)`` int8: each robot's status of each packet (``SENDER`` at
        its sender); with shared fate every receiver holds the packet's ``status``."""
        if self.rx_status is not None:
            return self.rx_status
        out = np.repeat(self.status.astype(np.int8)[:, None], n_robots, axis=1)
        out[np.arange(self.n_packets), self.sender] = SENDER
        return out

    def receiver_delay_s(self, n_robots: int) -> np.ndarray:
        """``(n_packets, n_robots)``: each robot's delay of each packet (nan at its sender;
        with shared fate, the packet's ``delay_s`` at every receiver)."""
        if self.rx_delay_s is not None:
            return self.rx_delay_s
        out = np.repeat(self.delay_s[:, None], n_robots, axis=1)
        out[np.arange(self.n_packets), self.sender] = np.nan
        return out

    @property
    def n_packets(self) -> int:
        return int(self.gen_time_s.shape[0])

    @property
    def arrival_time_s(self) -> np.ndarray:
        """Arrival time of each packet (nan if dropped; erased ones would have arrived then)."""
        return self.gen_time_s + self.delay_s

    def leader_at(self, t_s: np.ndarray) -> np.ndarray:
        """Leader at each time: shape as ``t_s``."""
        idx = np.floor(np.asarray(t_s) / self.t_rot_s + 1e-12).astype(np.int64)
        return self.leaders[np.clip(idx, 0, self.leaders.shape[0] - 1)]

    def to_frame(self, n_robots: int | None = None) -> pd.DataFrame:
        """One row per packet, units in the column names; with per-receiver outcomes (or
        ``n_robots`` given) also ``r{i}_status`` and ``r{i}_delay_s`` of each robot ``i``
        (status ``sender`` at the packet's own sender)."""
        frame = pd.DataFrame(
            {
                "packet": np.arange(self.n_packets),
                "gen_time_s": self.gen_time_s,
                "sender": self.sender,
                "tx_time_s": self.tx_time_s,
                "delay_s": self.delay_s,
                "arrival_time_s": self.arrival_time_s,
                "status": pd.Categorical.from_codes(self.status.astype(np.int64), STATUS_NAMES),
            }
        )
        if n_robots is None and self.rx_status is None:
            return frame
        n = self.rx_status.shape[1] if self.rx_status is not None else int(n_robots)
        st, dl = self.receiver_status(n), self.receiver_delay_s(n)
        names = (*STATUS_NAMES, "sender")
        for i in range(n):
            codes = np.where(st[:, i] == SENDER, len(STATUS_NAMES), st[:, i]).astype(np.int64)
            frame[f"r{i}_status"] = pd.Categorical.from_codes(codes, names)
            frame[f"r{i}_delay_s"] = dl[:, i]
        return frame
