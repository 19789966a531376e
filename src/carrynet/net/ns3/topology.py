"""One ns-3 episode's topology from a configuration: the helper's ``Episode`` built with the
run's 802.11 options, node positions, seeds and interferer load schedule (docs/ns3.md,
"Mapping").

Node layout: robots ``0..N-1`` (positions from the plant, updated during the run), then the
interfering nodes at ``network.ns3.interferer_positions_m`` or, without positions, evenly on a
circle of ``interferer_radius_m`` around the team's start (interferer ``k`` at angle
``2 pi k / M``, ``M`` the most interferers any phase activates).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.mac.tdma import to_ns
from carrynet.rng import stream


def interferer_positions_m(cfg: RunConfig, centre_m: np.ndarray) -> np.ndarray:
    """``(M, 2)`` positions of the interfering nodes (m)."""
    o = cfg.network.ns3
    m = max((p.interferers for p in cfg.ns3_phases), default=0)
    if o.interferer_positions_m:
        pos = np.array(o.interferer_positions_m, dtype=np.float64).reshape(-1, 2)
        if pos.shape[0] < m:
            raise ConfigError(
                f"network.ns3.interferer_positions_m has {pos.shape[0]} positions but a phase "
                f"activates {m} interferers"
            )
        return pos
    ang = 2.0 * math.pi * np.arange(m) / max(m, 1)
    r = o.interferer_radius_m
    return centre_m[None, :] + r * np.column_stack((np.cos(ang), np.sin(ang)))


def ns3_seeds(seed: int) -> tuple[int, int]:
    """ns-3's ``RngSeedManager`` seed and run, drawn from the run's stream ``ns3``."""
    s, r = stream(seed, "ns3").integers(1, 2**31 - 1, size=2)
    return int(s), int(r)


def interferer_schedule(cfg: RunConfig, n_interferers: int) -> list[tuple[int, int, float]]:
    """``(interferer, t_ns, rate_bps)`` of every load change: at each phase start the first
    ``interferers`` nodes offer ``load_mbps / interferers`` each, the others stop."""
    out = []
    for ph in cfg.ns3_phases:
        per = ph.load_mbps * 1e6 / ph.interferers if ph.interferers else 0.0
        for k in range(n_interferers):
            out.append((k, to_ns(ph.start_s), per if k < ph.interferers else 0.0))
    return out


def build(cppyy: Any, cfg: RunConfig, robot_pos_m: np.ndarray, capacity: int) -> Any:
    """A built ``carrynet_ns3::Episode`` (nothing simulated yet). robot_pos_m: ``(N, 2)``."""
    o = cfg.network.ns3
    vec = cppyy.gbl.std.vector["double"]
    inter = interferer_positions_m(cfg, robot_pos_m.mean(axis=0))
    seed, run = ns3_seeds(cfg.seed)
    nak = o.nakagami_m if o.fading == "nakagami" else 0.0
    ep = cppyy.gbl.carrynet_ns3.Episode()
    ep.Build(
        o.standard.replace(".", ""), o.wifi_mode, o.channel_settings, o.tx_power_dbm,
        o.interferer_tx_power_dbm, o.loss_exponent, o.reference_distance_m,
        o.reference_loss_db, nak, o.payload_bytes, o.interferer_payload_bytes, cfg.n_robots,
        vec(robot_pos_m.ravel().tolist()), vec(inter.ravel().tolist()), seed, run, capacity,
    )  # fmt: skip
    for k, t_ns, rate in interferer_schedule(cfg, inter.shape[0]):
        ep.ScheduleInterfererRate(k, t_ns, rate)
    return ep
