"""The report's opening: a short paragraph of what the paper's experiments show, generated from
the store with 95 % intervals, and the verdict counts grouped by root cause (each shared cause
of ``claims.toml`` once)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from carrynet.report import numbers
from carrynet.report.claims import CONSISTENT, DIFFERS, MISSING, REPRODUCED, load_causes
from carrynet.store.reader import StoreReader
from carrynet.store.stats import mean_ci

#: the row of a claim not reproduced without a shared cause
SPECIFIC = "a reason specific to the claim (in the claims table)"
UNKNOWN = "no known cause"


def _stat(store: StoreReader, metric: str, scenario: str) -> pd.Series | None:
    r = store.stat(metric, "main", scenario=scenario, profile="nominal")
    r = r[r["n"] > 0]
    return None if r.empty else r.iloc[0]


def _val(r: pd.Series, metric: str, diff: bool = False) -> str:
    if diff:
        return numbers.diff_text(metric, r).removesuffix(" points")
    m, lo, hi = numbers.scaled(metric, *(float(r[k]) for k in ("mean", "ci95_lo", "ci95_hi")))
    return numbers.fmt_ci(m, lo, hi)


def _paired(store: StoreReader, metric: str, a: str, b: str) -> str | None:
    """``a - b`` of ``metric`` paired by seed (main, nominal) with its 95 % t-interval."""
    runs = store.runs
    if metric not in runs:
        return None
    sel = runs[(runs["experiment"] == "main") & (runs["profile"] == "nominal")]
    va = sel[sel["scenario"] == a].set_index("seed")[metric]
    vb = sel[sel["scenario"] == b].set_index("seed")[metric]
    d = (va - vb).dropna().to_numpy(dtype=np.float64)
    if d.size == 0:
        return None
    ci = mean_ci(d)
    m, lo, hi = numbers.scaled(metric, ci.mean, ci.lo, ci.hi)
    return numbers.fmt_ci(m, lo, hi, signed=True)


def _sampling_sentence(store: StoreReader) -> str | None:
    s1 = {m: _stat(store, m, "S1") for m in ("J_combined", "packets_attempted", "loss_rate")}
    s0 = _stat(store, "loss_rate", "S0")
    if s0 is None or any(v is None or int(v["diff_n"]) == 0 for v in s1.values()):
        return None
    pk0 = float(s1["packets_attempted"]["mean"] - s1["packets_attempted"]["diff_mean"])
    pct = 100.0 * float(s1["packets_attempted"]["diff_mean"]) / pk0 if pk0 else math.nan
    return (
        f"Delay-aware sampling (S1, FF+PI) against the fixed period of S0 changes J_combined by "
        f"{_val(s1['J_combined'], 'J_combined', diff=True)} and the packets sent by "
        f"{pct:+.1f} % ({_val(s1['packets_attempted'], 'packets_attempted', diff=True)}); "
        f"its loss is {_val(s1['loss_rate'], 'loss_rate')} % against S0's "
        f"{_val(s0, 'loss_rate')} %."
    )


def _rotation_sentence(store: StoreReader) -> str | None:
    j1, j2 = _stat(store, "jain", "S1"), _stat(store, "jain", "S2")
    if j1 is None or j2 is None:
        return None
    loss = _paired(store, "loss_rate", "S2", "S1")
    tail = f"; its loss differs from S1's by {loss} points" if loss else ""
    return (
        f"Rotating the leader at random (S2) raises the Jain index of airtime from "
        f"{_val(j1, 'jain')} with a static leader (S1) to {_val(j2, 'jain')}{tail}."
    )


def _stability_sentence(store: StoreReader) -> str | None:
    if not store.has_plant:
        return None
    rows = [(sc, _stat(store, "V_ss_mean", sc)) for sc in ("S0", "S1", "S2")]
    rows = [(sc, r) for sc, r in rows if r is not None]
    if not rows:
        return None
    vals = ", ".join(f"{sc} {_val(r, 'V_ss_mean')}" for sc, r in rows)
    return f"The steady formation error V_ss,mean is {vals} ({numbers.V_UNIT})."


def cause_counts(claims: pd.DataFrame) -> pd.DataFrame:
    """Claims not reproduced, by cause: one row per shared cause (its title), then the claims
    with a reason of their own and those with none; columns ``differ``, ``consistent with one
    run`` and ``cause`` (the id; "" for the last two rows). Rows without claims are left out."""
    causes = load_causes()
    bad = claims[claims["verdict"].isin([DIFFERS, CONSISTENT])]
    rows = []

    def add(label: str, cid: str, sub: pd.DataFrame) -> None:
        if len(sub):
            rows.append({"cause": label, "differ": int((sub["verdict"] == DIFFERS).sum()),
                         "consistent with one run": int((sub["verdict"] == CONSISTENT).sum()),
                         "id": cid})  # fmt: skip

    for cid, c in causes.items():
        add(c.title, cid, bad[bad["cause"] == cid])
    rest = bad[~bad["cause"].isin(list(causes))]
    unknown = rest["reason"].str.contains("cause unknown", regex=False)
    add(SPECIFIC, "", rest[~unknown])
    add(UNKNOWN, "", rest[unknown])
    df = pd.DataFrame(rows, columns=["cause", "differ", "consistent with one run", "id"])
    return df.sort_values("differ", ascending=False, kind="stable").reset_index(drop=True)


def verdict_counts(claims: pd.DataFrame) -> str:
    v = claims["verdict"].value_counts()
    text = (
        f"{len(claims)} claims: {int(v.get(REPRODUCED, 0))} reproduced, "
        f"{int(v.get(CONSISTENT, 0))} consistent with one run, {int(v.get(DIFFERS, 0))} differ"
    )
    return text + (f", {int(v.get(MISSING, 0))} not available" if v.get(MISSING, 0) else "")


def _claims_sentence(claims: pd.DataFrame) -> str:
    v = claims["verdict"].value_counts()
    n_diff = int(v.get(DIFFERS, 0))
    text = (
        f"Of the paper's {len(claims)} quantitative claims, {int(v.get(REPRODUCED, 0))} are "
        f"reproduced, {int(v.get(CONSISTENT, 0))} are consistent with one run and {n_diff} "
        "differ"
    )
    if v.get(MISSING, 0):
        text += f" ({int(v.get(MISSING, 0))} are not available in this store)"
    by = cause_counts(claims)
    top = by[(by["id"] != "") & (by["differ"] > 0)].head(2)
    if n_diff and len(top):
        k = int(top["differ"].sum())
        parts = [f"{t.rstrip('.').lower()[:1]}{t.rstrip('.')[1:]} ({n})"
                 for t, n in zip(top["cause"], top["differ"], strict=True)]  # fmt: skip
        text += (
            f"; {k} of the {n_diff} differences share {len(top)} known "
            f"cause{'s' if len(top) > 1 else ''}: " + "; ".join(parts)
        )
    return text + "."


def headline_paragraph(store: StoreReader, claims: pd.DataFrame) -> str:
    """What the study shows, in a few sentences with 95 % intervals (main, nominal, N = 4)."""
    seeds = store.manifest.get("seeds") or sorted(store.runs["seed"].unique().tolist())
    lead = (
        f"{len(seeds)} seeds per cell; main experiment, nominal channel, four robots; ± is the "
        "95 % interval, Δ a paired difference on the same seeds."
    )
    parts = [lead]
    for fn in (_sampling_sentence, _rotation_sentence, _stability_sentence):
        sent = fn(store)
        if sent:
            parts.append(sent)
    parts.append(_claims_sentence(claims))
    return " ".join(parts)
