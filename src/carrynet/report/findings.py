"""The finding of each study beyond the paper in one or two sentences, with its 95 % interval,
read from the store's summary (paired differences against each experiment's reference cell)."""

from __future__ import annotations

import math

import pandas as pd

from carrynet.report.ns3 import ns3_findings
from carrynet.store.reader import StoreReader


def _row(s: pd.DataFrame, experiment: str, cell: str, metric: str) -> pd.Series | None:
    r = s[(s["experiment"] == experiment) & (s["cell"] == cell) & (s["metric"] == metric)]
    return None if r.empty else r.iloc[0]


def _ci(r: pd.Series, key: str = "", scale: float = 1.0, digits: int = 3) -> str:
    pre = f"{key}_" if key else ""
    m, lo, hi = (float(r[f"{pre}{k}"]) * scale for k in ("mean", "ci95_lo", "ci95_hi"))
    if math.isnan(lo):
        return f"{m:.{digits}g}"
    return f"{m:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"


def _burst(s: pd.DataFrame) -> str | None:
    parts = []
    for sc in ("S0", "S1", "S2"):
        loss = _row(s, f"burst_{sc}", "burst=10", "loss_rate")
        dhat = _row(s, f"burst_{sc}", "burst=10", "mean_dhat_s")
        if loss is None or dhat is None:
            continue
        parts.append(f"{sc}: loss {_ci(loss, 'diff')}, mean D̂ {_ci(dhat, 'diff', 1e3)} ms")
    if not parts:
        return None
    return (
        "Bursts of 10 packets against independent loss at the same mean loss change (paired "
        "difference, 95 % interval) " + "; ".join(parts) + "."
    )


def _handover(s: pd.DataFrame) -> str | None:
    worst = "mac.params.handover_frames=5,leadership.t_rot_s=2.5"
    loss, jain = _row(s, "handover", worst, "loss_rate"), _row(s, "handover", worst, "jain")
    if loss is None or jain is None:
        return None
    return (
        f"A handover that costs 5 frames changes S2's loss at T_rot = 2.5 s by {_ci(loss, 'diff')} "
        f"against free handover, at a Jain index of {_ci(jain)}: fast rotation buys fairness "
        "with loss once slots must be negotiated."
    )


def _clock(s: pd.DataFrame) -> str | None:
    r = s[(s["experiment"] == "clock") & (s["metric"] == "loss_rate")].sort_values("param_value")
    if len(r) < 2:
        return None
    first, last = r.iloc[0], r.iloc[-1]
    return (
        f"S0's loss goes from {_ci(first)} with perfect clocks to {_ci(last)} at a clock offset "
        f"of sigma = {float(last['param_value']) * 1e3:g} ms (paired difference "
        f"{_ci(last, 'diff')})."
    )


def _oracle(s: pd.DataFrame) -> str | None:
    out = []
    for profile in ("nominal", "harsh"):
        rows = {
            n: _row(s, "oracle", f"{n}/{profile}", "J_combined") for n in ("S0", "S1", "oracle")
        }
        if any(v is None for v in rows.values()):
            continue
        s0, s1, orc = (float(rows[n]["mean"]) for n in ("S0", "S1", "oracle"))
        share = (s0 - s1) / (s0 - orc) if s0 != orc else math.nan
        out.append(
            f"{profile}: J_combined S0 {_ci(rows['S0'])}, FF+PI {_ci(rows['S1'])}, oracle "
            f"{_ci(rows['oracle'])}; FF+PI achieves {share:.0%} of the oracle's improvement"
        )
    return ("; ".join(out) + ".") if out else None


def _fairness(s: pd.DataFrame) -> str | None:
    f = s[(s["experiment"] == "fairness") & (s["metric"] == "jain")]
    out = []
    for profile in ("nominal", "harsh"):
        sub = f[f["cell"].str.contains(f"/{profile}/", regex=False)]
        if sub.empty:
            continue
        n = int(sub["param_value"].max())
        parts = []
        for policy in ("random", "round_robin", "airtime_deficit"):
            cell = f"{policy}/{profile}/N={n}"
            j, st = _row(s, "fairness", cell, "jain"), _row(s, "fairness", cell, "leader_stints")
            if j is not None and st is not None:
                parts.append(f"{policy} {_ci(j)} ({float(st['mean']):.3g} stints)")
        if parts:
            out.append(f"{profile} N={n}: " + ", ".join(parts))
    if not out:
        return None
    return "Jain index (leadership stints) at the largest team, " + "; ".join(out) + "."


def _t_rot(s: pd.DataFrame) -> str | None:
    r = s[(s["experiment"] == "t_rot") & (s["metric"] == "jain")].sort_values("param_value")
    if len(r) < 2:
        return None
    first, last = r.iloc[0], r.iloc[-1]
    return (
        f"S2's Jain index goes from {_ci(first)} at T_rot = {float(first['param_value']):g} s to "
        f"{_ci(last)} at {float(last['param_value']):g} s ({int(r['n'].max())} seeds); the "
        "figure shows the paper's single run at each T_rot against the central 95 % of "
        "carrynet's single runs."
    )


def _handover_state(s: pd.DataFrame) -> str | None:
    s1_pk = _row(s, "handover_state", "S1", "packets_attempted")
    if s1_pk is None:
        return None
    parts = []
    for mode in ("shared", "per_robot", "reset"):
        loss = _row(s, "handover_state", f"S2/{mode}", "loss_rate")
        pk = _row(s, "handover_state", f"S2/{mode}", "packets_attempted")
        if loss is None or pk is None:
            continue
        parts.append(f"{mode}: loss {_ci(loss, 'diff', 100, 2)} points, packets "
                     f"{_ci(pk, 'diff', 100 / float(s1_pk['mean']), 2)} %")  # fmt: skip
    if not parts:
        return None
    return (
        "S2 against S1 (paired difference, 95 % interval; the paper: loss +2.2 points, 15 % "
        "fewer packets) with the controller state at a change of leader " + "; ".join(parts) + "."
    )


def _event(s: pd.DataFrame) -> str | None:
    r = {m: _row(s, "event", "event", m) for m in EVENT_METRICS}
    s1_pk = _row(s, "event", "S1", "packets_attempted")
    if s1_pk is None or any(v is None for v in r.values()):
        return None
    pct = 100 / float(s1_pk["mean"])
    return (
        "Event-triggered sampling against FF+PI (S1; paired difference, 95 % interval): "
        f"packets {_ci(r['packets_attempted'], 'diff', pct, 2)} %, time until every robot "
        f"applies a new direction {_ci(r['switch_lag_s'], 'diff', 1e3, 2)} ms, J_imb area "
        f"after a switch {_ci(r['J_imb_switch_area'], 'diff', 1.0, 2)} N^2 s, mean J_imb "
        f"{_ci(r['J_imb_mean'], 'diff', 1.0, 2)} N^2, V_ss {_ci(r['V_ss_mean'], 'diff', 1.0, 2)}, "
        f"loss {_ci(r['loss_rate'], 'diff', 100, 2)} points, J_combined "
        f"{_ci(r['J_combined'], 'diff', 1.0, 2)}."
    )


def _deadline(s: pd.DataFrame) -> str | None:
    """The cells in which every packet of some run missed the deadline (large N)."""
    r = s[(s["metric"] == "every_packet_late") & (s["mean"] > 0)]
    if r.empty:
        return None
    cells = []
    for _, row in r.iterrows():
        n = row.get("n_robots")
        at = f"N = {int(n)}, " if n is not None and not pd.isna(n) else ""
        share = f"{float(row['mean']):.0%} of its runs"
        cells.append(f"{row['experiment']}/{row['cell']} ({at}{share})")
    return (
        f"Every packet missed the deadline in {len(cells)} cell(s): " + ", ".join(cells) + "; "
        "their loss is 100 % by construction, because the TDMA frame and its queueing wait "
        'exceed D_max (docs/experiments.md, "Large N").'
    )


#: The event study's metrics in its finding.
EVENT_METRICS = ("packets_attempted", "switch_lag_s", "J_imb_switch_area", "J_imb_mean",
                 "V_ss_mean", "loss_rate", "J_combined")  # fmt: skip

FINDINGS = (
    ("deadline", _deadline),
    ("burst", _burst),
    ("handover", _handover),
    ("clock", _clock),
    ("oracle", _oracle),
    ("handover_state", _handover_state),
    ("event", _event),
    ("fairness", _fairness),
    ("t_rot", _t_rot),
)


def findings(store: StoreReader) -> list[tuple[str, str]]:
    """``(study, sentence)`` for every study present in the store."""
    s = store.summary
    out = []
    for name, fn in FINDINGS:
        text = fn(s)
        if text:
            out.append((name, text))
    return out + ns3_findings(store)  # one per comparison, reading the packet logs too
