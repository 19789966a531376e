"""The communication layer's entry point: a configuration in, the packet log out.

:func:`simulate_network` prepares the episode (:mod:`carrynet.net.episode`) and runs it in the
compiled kernel (:mod:`carrynet.net.kernel`) when the registry records a compiled form for
every part, otherwise in the plain reference loop (:mod:`carrynet.net.reference`).
"""

from __future__ import annotations

import numpy as np

from carrynet.config import HANDOVER_MODES, RunConfig
from carrynet.errors import SimulationError
from carrynet.net import kernel
from carrynet.net.compiled import (
    NoConstants,
    leadership_cfunc,
    loss_cfunc,
    mac_cfunc,
    pack,
    sampling_cfunc,
)
from carrynet.net.episode import Episode, PartRun, prepare
from carrynet.net.leadership import keep_leader
from carrynet.net.mac.tdma import to_ns
from carrynet.net.packets import PacketLog
from carrynet.net.reference import run_reference


def _part_args(run: PartRun, wrap) -> tuple:
    """``(function pointer, packed constants, draws, state copy)`` of one part."""
    fn = wrap(type(run.impl).compiled, type(run.consts))
    return fn, pack(run.consts), run.draws, run.state.copy()


def run_compiled(ep: Episode) -> PacketLog:
    """One episode in the compiled kernel (every part of ``ep`` must have a compiled form)."""
    cfg = ep.cfg
    tick_s = ep.tick_s
    period0 = ep.initial_period_s
    win0_s, win1_s = cfg.window_s
    kp = kernel.KernelParams(
        horizon_ns=to_ns(cfg.horizon_s),
        frame_ns=to_ns(cfg.frame_s),
        slot_ns=to_ns(cfg.frame.slot_s),
        trot_ns=ep.epoch_ns,
        n_robots=cfg.n_robots,
        frame_s=cfg.frame_s,
        d_max_s=cfg.channel.d_max_s,
        alpha_l=cfg.sampling.alpha_l,
        period0_s=period0,
        period0_ns=to_ns(period0),
        tick_ns=to_ns(tick_s) if tick_s else 0,
        lead_dynamic=int(ep.leadership is not None),
        lead0=cfg.leadership.static_leader,
        win0_ns=to_ns(win0_s),
        win1_ns=to_ns(win1_s),
        slot_s=cfg.frame.slot_s,
        handover=HANDOVER_MODES.index(cfg.leadership.handover),
    )
    ph, dr = ep.phases, ep.draws
    mac_fn, mac_c, mac_d, _ = _part_args(ep.mac, mac_cfunc)  # a MAC keeps no state
    samp_fn, samp_c, _, samp_s = _part_args(ep.sampling, sampling_cfunc)  # nor draws
    if ep.leadership is not None:
        lead_fn, lead_c, _, lead_s = _part_args(ep.leadership, leadership_cfunc)
    else:  # a schedule policy: the kernel reads ``leaders`` and never calls this
        lead_fn = leadership_cfunc(keep_leader, NoConstants)
        lead_c, lead_s = pack(NoConstants()), np.zeros(1)
    leaders = ep.leaders.copy() if ep.leadership is not None else ep.leaders
    try:
        (n, gen_ns, sender, tx_s, delay_s, status, n_ts, ts_t, ts_v, n_dh, dh_t, dh_v) = (
            kernel.run_episode(
                kp,
                *(ph.start_s, ph.jitter_lo_s, ph.jitter_hi_s, ph.exp_mean_s, ph.p_erase),
                *(leaders, dr.exp_std, dr.jitter_u, dr.erase_u),
                *(mac_fn, mac_c, mac_d),
                *_part_args(ep.loss, loss_cfunc),
                *(samp_fn, samp_c, samp_s),
                *(lead_fn, lead_c, lead_s),
            )
        )
    except ValueError as exc:  # raised inside the kernel: a part broke its contract
        raise SimulationError(f"{ep.sampling.part.label}: {exc}") from None
    except IndexError as exc:  # the dynamic leadership policy named no robot
        raise SimulationError(f"{ep.leadership.part.label}: {exc}") from None
    return PacketLog(
        gen_time_s=gen_ns[:n] * 1e-9,
        sender=sender[:n],
        tx_time_s=tx_s[:n],
        delay_s=delay_s[:n],
        status=status[:n],
        ts_time_s=ts_t[:n_ts],
        ts_s=ts_v[:n_ts],
        dhat_time_s=dh_t[:n_dh],
        dhat_s=dh_v[:n_dh],
        leaders=leaders,
        t_rot_s=ep.epoch_s,
        horizon_s=cfg.horizon_s,
    )


def simulate_network(cfg: RunConfig, *, force_reference: bool = False) -> PacketLog:
    """Run the communication layer of ``cfg`` alone (no plant): the packet log. A policy
    that reads the plant needs the co-simulation (:mod:`carrynet.cosim`) instead, and so does
    ns-3 (``network.simulator = "ns3"``: the robots' positions drive it)."""
    if cfg.network.simulator != "parametric":
        raise SimulationError(
            f"network.simulator={cfg.network.simulator!r} runs through carrynet.cosim.cosimulate "
            "(or carrynet.run), which gives it the robots' positions"
        )
    return run_open_loop(prepare(cfg), force_reference=force_reference)


def run_open_loop(ep: Episode, *, force_reference: bool = False) -> PacketLog:
    """The packet log of a prepared episode whose parts do not read the plant: compiled when
    every part has a compiled form (and not ``force_reference``), else the plain loop."""
    if ep.reads_plant:
        raise SimulationError(
            f"{ep.sampling.part.label} reads the plant: run it with the plant (not comm-only)"
        )
    if force_reference or not ep.compiled:
        return run_reference(ep)
    return run_compiled(ep)
