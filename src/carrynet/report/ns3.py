"""The ns-3 validation study (``carrynet study ns3``) in the report: one finding per comparison
(scenario x profile: the parametric model against its ns-3 counterpart, phase by phase), read
from the summary's per-phase metrics (``<metric>@<phase>``) and the stored packet logs.

A phase *holds* when ns-3's loss is within :data:`LOSS_TOL` of the parametric model's and its
mean delay within :data:`MEAN_DELAY_RTOL` (the calibration's tolerances,
``docs/ns3-validation.md``); otherwise the finding says which breaks and by how much, with the
part of the parametric mean delay that is the paper's queue term ``D_q`` at the model's mean
period (TDMA), and how often ns-3's followers lose a packet together (the parametric model: a
packet is lost by every follower or by none).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from carrynet.report.ns3_receivers import independence_findings, independence_table
from carrynet.store.reader import StoreReader, config_get

SCENARIOS = ("S0", "S1", "S2", "Baseline")
PROFILES = ("nominal", "harsh")
#: The comparisons: the ns-3 cell ``<label>/ns3`` against the parametric ``<ref>/parametric``
#: (``edge-ns3`` shares nominal's windows; carrynet.experiments.studies.NS3_EXTRA_PROFILES).
COMPARISONS = (("nominal", "nominal"), ("harsh", "harsh"), ("edge", "nominal"))
LOSS_TOL = 0.02
MEAN_DELAY_RTOL = 0.10
#: Packet status codes of the stored packet logs (``carrynet.net.packets``).
RECEIVED = ("delivered", "late")
RHO_CAP = 0.95


def queue_delay_s(frame_s: float, period_s: float, queue_model: str) -> float:
    """The paper's ``D_q`` at a period (docs/model.md §1), restated here because the report
    may not import the model: ``rho T_f / (1 - rho)``, ``rho = min(0.95, T_f / T_s)``; half
    of it for ``md1``; 0 for ``none`` (tested against ``carrynet.net.channel``)."""
    if queue_model == "none":
        return 0.0
    rho = min(RHO_CAP, frame_s / period_s)
    d = rho * frame_s / (1.0 - rho)
    return d if queue_model == "paper" else 0.5 * d


def phase_names(s: pd.DataFrame, experiment: str) -> list[str]:
    """The phases of the per-phase metrics of ``experiment``, in mission order."""
    r = s[(s["experiment"] == experiment) & s["metric"].str.startswith("mean_ts_s@")]
    return list(dict.fromkeys(m.split("@", 1)[1] for m in r["metric"]))


def _mean(s: pd.DataFrame, experiment: str, cell: str, metric: str) -> float:
    r = s[(s["experiment"] == experiment) & (s["cell"] == cell) & (s["metric"] == metric)]
    return float(r["mean"].iloc[0]) if not r.empty else math.nan


def _fmt(values: list[float], scale: float = 1.0, digits: int = 3) -> str:
    return "/".join("-" if math.isnan(v) else f"{v * scale:.{digits}g}" for v in values)


def queue_term_s(store: StoreReader, experiment: str, cell: str, period_s: float) -> float:
    """The paper's ``D_q`` of ``cell``'s parametric configuration at ``period_s`` (nan when its
    MAC is not TDMA or the configuration is not stored)."""
    runs = store.select(experiment, cell=cell)
    cfg = store.config(str(runs["run_id"].iloc[0])) if not runs.empty else None
    if cfg is None or config_get(cfg, "name", "mac") != "tdma" or not math.isfinite(period_s):
        return math.nan
    n = int(config_get(cfg, "n_robots"))
    frame_s = n * float(config_get(cfg, "slot_s")) + float(config_get(cfg, "guard_s"))
    return queue_delay_s(frame_s, period_s, str(config_get(cfg, "queue_model")))


def joint_losses(pk: pd.DataFrame) -> tuple[int, int]:
    """``(joint, lost)`` of one packet log with per-robot columns ``r{i}_status``: the lost
    (packet, follower) pairs, and those of them whose packet every follower lost; ``(0, 0)``
    without per-robot columns."""
    cols = [c for c in pk.columns if c.startswith("r") and c.endswith("_status")]
    if not cols:
        return 0, 0
    st = pk[cols].astype(str).to_numpy()
    follower = st != "sender"
    n_lost = (follower & ~np.isin(st, RECEIVED)).sum(axis=1)
    all_lost = n_lost == follower.sum(axis=1)
    return int(n_lost[all_lost].sum()), int(n_lost.sum())


def joint_loss_share(store: StoreReader, experiment: str, cell: str) -> tuple[float, int]:
    """Of the (packet, follower) pairs ns-3 lost in ``cell`` (all seeds), the share whose packet
    every follower lost, and the number of lost pairs; ``(nan, 0)`` without per-receiver logs."""
    lost_pairs = joint = 0
    for rid in store.select(experiment, cell=cell)["run_id"]:
        pk = store.packets(str(rid))
        if pk is not None:
            j, n = joint_losses(pk)
            joint, lost_pairs = joint + j, lost_pairs + n
    return (joint / lost_pairs if lost_pairs else math.nan), lost_pairs


def comparison(store: StoreReader, sc: str, profile: str, ref_profile: str | None = None
               ) -> str | None:  # fmt: skip
    """The finding of ``sc`` under ``profile``: ns-3 (cell ``<profile>/ns3``) against the
    parametric model (``<ref_profile>/parametric``, default the same profile) per phase."""
    s = store.summary
    exp = f"ns3_{sc}"
    ref_profile = ref_profile or profile
    ref, ns3 = f"{ref_profile}/parametric", f"{profile}/ns3"
    phases = phase_names(s, exp)
    if not phases or math.isnan(_mean(s, exp, ns3, f"loss_rate@{phases[0]}")):
        return None
    get = {c: {m: [_mean(s, exp, c, f"{m}@{p}") for p in phases]
               for m in ("loss_rate", "mean_delay_s", "p95_delay_s", "mean_ts_s", "J_combined")}
           for c in (ref, ns3)}  # fmt: skip
    holds, breaks = [], []
    for k, p in enumerate(phases):
        dl = get[ns3]["loss_rate"][k] - get[ref]["loss_rate"][k]
        rel = get[ns3]["mean_delay_s"][k] / get[ref]["mean_delay_s"][k] - 1.0
        what = []
        if not abs(dl) <= LOSS_TOL:
            what.append(f"loss {dl:+.3f}")
        if not abs(rel) <= MEAN_DELAY_RTOL:
            what.append(f"mean delay {rel:+.0%}")
        (breaks if what else holds).append(f"{p} ({', '.join(what)})" if what else p)
    against = "" if ref_profile == profile else f" ({ref_profile})"
    text = (
        f"{sc}, {profile}, ns-3 against the parametric model{against} ({'/'.join(phases)}): loss "
        f"{_fmt(get[ns3]['loss_rate'])} against {_fmt(get[ref]['loss_rate'])}, mean delay "
        f"{_fmt(get[ns3]['mean_delay_s'], 1e3)} against {_fmt(get[ref]['mean_delay_s'], 1e3)} "
        f"ms, p95 {_fmt(get[ns3]['p95_delay_s'], 1e3)} against "
        f"{_fmt(get[ref]['p95_delay_s'], 1e3)} ms, mean T_s {_fmt(get[ns3]['mean_ts_s'], 1e3)} "
        f"against {_fmt(get[ref]['mean_ts_s'], 1e3)} ms, J_combined "
        f"{_fmt(get[ns3]['J_combined'])} against {_fmt(get[ref]['J_combined'])}; "
    )
    text += f"the model holds in {', '.join(holds) or 'no phase'}"
    text += f" and breaks in {'; '.join(breaks)}" if breaks else ""
    dq = [queue_term_s(store, exp, ref, t) for t in get[ref]["mean_ts_s"]]
    if breaks and not all(math.isnan(v) for v in dq):
        text += f", where the paper's queue term D_q alone is {_fmt(dq, 1e3)} ms of its delay"
    share, n_lost = joint_loss_share(store, exp, ns3)
    if n_lost:
        text += (f"; of ns-3's {n_lost} lost (packet, follower) pairs {share:.0%} were lost by "
                 "every follower (the parametric model: all)")  # fmt: skip
    return text + "."


def ns3_findings(store: StoreReader) -> list[tuple[str, str]]:
    """``("ns3", sentence)`` for each scenario and comparison of the study in the store, then
    one per ns-3 profile on the independence of receivers (:mod:`carrynet.report.ns3_receivers`)."""
    s = store.summary
    out = []
    for sc in SCENARIOS:
        if not (s["experiment"] == f"ns3_{sc}").any():
            continue
        for profile, ref in COMPARISONS:
            text = comparison(store, sc, profile, ref)
            if text:
                out.append(("ns3", text))
    if out:
        out += independence_findings(independence_table(store))
    return out
