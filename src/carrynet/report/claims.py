"""The paper's quantitative claims (``claims.toml``) checked against a result store.

Verdict rule (:data:`VERDICT_RULE`): a printed number stands for an interval of half a unit in
its last printed digit (0.25 means [0.245, 0.255]). A claim is *reproduced* when that interval
overlaps carrynet's 95 % interval of the mean over seeds (the t-interval of
``summary.parquet`` for a value; paired bootstrap over seeds, 4000 resamples with a fixed
seed, for a reduction or change, :func:`carrynet.store.stats.paired_bootstrap`); with a single
seed, when the carrynet value itself lies in the printed interval. A ``range`` claim is
reproduced when carrynet's interval overlaps the stated range; a ``bound`` claim when the
whole interval lies inside the bound. A value, reduction or change claim that is not
reproduced is *consistent with one run* when the printed interval overlaps carrynet's 95 %
prediction interval for a single seed (:func:`carrynet.store.stats.prediction_interval` over
the per-seed values): one seed of carrynet could have printed the paper's number, which is one
run. Otherwise it *differs*. Nothing is tuned to match.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from decimal import Decimal
from importlib import resources
from typing import Any

import numpy as np
import pandas as pd

from carrynet.store.reader import StoreReader
from carrynet.store.stats import paired_bootstrap, prediction_interval

VERDICT_RULE = (
    "A printed number stands for the interval of half a unit in its last digit (0.25 means "
    "[0.245, 0.255]). Reproduced: that interval overlaps carrynet's 95 % interval of the mean "
    "over seeds (Student-t for values; paired bootstrap over seeds, 4000 resamples, for "
    "relative reductions/changes). Range claims: carrynet's interval overlaps the stated range. "
    "Bound claims: carrynet's whole interval lies inside the bound. With one seed the point "
    "value is used. Consistent with one run: not reproduced, but the printed interval overlaps "
    "carrynet's 95 % prediction interval for one seed (mean +- t sd sqrt(1 + 1/n) of the "
    "per-seed values), so one seed of carrynet could have printed it, as the paper's single run "
    "did. Otherwise: differs."
)
REPRODUCED, CONSISTENT, DIFFERS, MISSING = (
    "reproduced", "consistent with one run", "differs", "not available",
)  # fmt: skip
VERDICTS = (REPRODUCED, CONSISTENT, DIFFERS, MISSING)
#: What is said of a difference without a known cause (``reason`` in ``claims.toml``).
UNKNOWN_CAUSE = "no difference of model or reading is known to explain it"
#: Summary metrics that exist only when the plant ran.
PLANT_METRICS = ("J_imb_mean", "J_imb_peak_mean", "V_ss_mean", "V_ss_max", "V_peak_slope")
#: Claim metrics that are not in the store but follow from one that is: ``success_rate`` is
#: ``1 - loss_rate`` (a decreasing map: the interval's ends swap).
_DERIVED = {"success_rate": "loss_rate"}


@dataclass(frozen=True)
class Claim:
    """One quantitative statement of the paper, mapped to a metric and cell of the store."""

    id: str
    section: str
    text: str
    kind: str
    metric: str
    unit: str = ""
    scale: float = 1.0
    paper: str | None = None
    paper_lo: str | None = None
    paper_hi: str | None = None
    experiment: str = "main"
    scenario: str = "S2"
    profile: str = "nominal"
    n_robots: int = 4
    param_value: float | None = None
    ref: dict[str, Any] = field(default_factory=dict)
    note: str | None = None
    reason: str | None = None
    #: id of a known cause shared with other claims (``[cause.<id>]`` in ``claims.toml``)
    cause: str | None = None

    def cell(self, **override: Any) -> dict[str, Any]:
        sel = {
            "experiment": self.experiment,
            "scenario": self.scenario,
            "profile": self.profile,
            "n_robots": self.n_robots,
            "param_value": self.param_value,
        }
        sel.update(override)
        return sel

    def paper_interval(self) -> tuple[float, float]:
        """The printed value(s) widened by half a unit of the last printed digit."""
        if self.kind in ("range", "bound"):
            lo, hi = Decimal(self.paper_lo), Decimal(self.paper_hi)
            if self.kind == "bound":
                return float(lo), float(hi)
            return float(lo) - _half_ulp(self.paper_lo), float(hi) + _half_ulp(self.paper_hi)
        v = float(Decimal(self.paper))
        h = _half_ulp(self.paper)
        return v - h, v + h

    @property
    def paper_display(self) -> str:
        if self.kind in ("range", "bound"):
            return f"{self.paper_lo} to {self.paper_hi}"
        return self.paper


def _half_ulp(printed: str) -> float:
    exp = Decimal(printed).as_tuple().exponent
    return 0.5 * 10.0 ** int(exp) if isinstance(exp, int) else 0.0


@dataclass(frozen=True)
class Cause:
    """A known difference of model or reading that explains several claims at once."""

    id: str
    title: str
    text: str


def _claims_data() -> dict[str, Any]:
    text = resources.files("carrynet.report").joinpath("claims.toml").read_text()
    return tomllib.loads(text)


def load_causes() -> dict[str, Cause]:
    """The shared causes of ``claims.toml`` by id (``[cause.<id>]``: title, text)."""
    return {k: Cause(k, **v) for k, v in _claims_data().get("cause", {}).items()}


def load_claims() -> list[Claim]:
    """All claims shipped with carrynet (package data ``carrynet/report/claims.toml``); a
    claim that names a shared cause gets the cause's text as its reason."""
    data = _claims_data()
    causes = data.get("cause", {})
    out = []
    for c in data["claim"]:
        if c.get("cause"):
            c = {**c, "reason": causes[c["cause"]]["text"]}
        out.append(Claim(**c))
    return out


def _cell_mask(df: pd.DataFrame, sel: dict[str, Any]) -> np.ndarray:
    """Rows of ``df`` (runs or summary) in the claim's cell."""
    mask = np.ones(len(df), dtype=bool)
    for k in ("experiment", "scenario", "profile", "n_robots"):
        if k not in df:
            return np.zeros(len(df), dtype=bool)
        mask &= (df[k] == sel[k]).to_numpy()
    if sel.get("param_value") is not None:
        mask &= np.isclose(df["param_value"].to_numpy(dtype=float), float(sel["param_value"]))
    return mask


def _samples(store: StoreReader, sel: dict[str, Any], metric: str) -> dict[int, float]:
    """Per-seed values of ``metric`` (or a derived metric) in the cell: seed -> value, finite
    values only."""
    df = store.runs[_cell_mask(store.runs, sel)]
    base = _DERIVED.get(metric, metric)
    if df.empty or base not in df:
        return {}
    vals = df[base].to_numpy(dtype=np.float64)
    if metric in _DERIVED:
        vals = 1.0 - vals
    keep = np.isfinite(vals)
    return dict(zip(df["seed"].to_numpy()[keep].tolist(), vals[keep].tolist(), strict=True))


def _summary_value(
    store: StoreReader, sel: dict[str, Any], metric: str
) -> tuple[float, float, float, int] | None:
    """``(mean, ci95_lo, ci95_hi, n)`` of ``metric`` in the cell from ``summary.parquet``
    (None when the cell has no finite value)."""
    s = store.summary
    base = _DERIVED.get(metric, metric)
    rows = s[_cell_mask(s, sel) & (s["metric"] == base).to_numpy()]
    rows = rows[rows["n"] > 0]
    if rows.empty:
        return None
    r = rows.iloc[0]
    m, lo, hi = float(r["mean"]), float(r["ci95_lo"]), float(r["ci95_hi"])
    if metric in _DERIVED:
        m, lo, hi = 1.0 - m, 1.0 - hi, 1.0 - lo
    return m, lo, hi, int(r["n"])


def _overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    return a0 <= b1 and b0 <= a1


def evaluate(claim: Claim, store: StoreReader) -> dict[str, Any]:
    """One row of the claims table: paper value, carrynet value and interval, verdict."""
    row: dict[str, Any] = {
        "id": claim.id,
        "section": claim.section,
        "claim": claim.text,
        "paper": claim.paper_display,
        "unit": claim.unit,
        "carrynet": math.nan,
        "ci95_lo": math.nan,
        "ci95_hi": math.nan,
        "n_seeds": 0,
        "pi95_lo": math.nan,
        "pi95_hi": math.nan,
        "verdict": MISSING,
        "reason": "",
        "cause": claim.cause or "",
    }
    found = _carrynet_value(claim, store)
    if found is None:
        row["reason"] = _missing_reason(claim, store)
        return row
    m, lo, hi, n = found
    s = claim.scale
    m, lo, hi = m * s, lo * s, hi * s
    row.update(carrynet=m, ci95_lo=lo, ci95_hi=hi, n_seeds=n)
    p0, p1 = claim.paper_interval()
    has_ci = math.isfinite(lo) and math.isfinite(hi)
    c0, c1 = (lo, hi) if has_ci else (m, m)
    inside = p0 <= c0 and c1 <= p1
    ok = inside if claim.kind == "bound" else _overlap(p0, p1, c0, c1)
    q0, q1 = (math.nan, math.nan) if ok else _one_run_interval(claim, store)
    row.update(pi95_lo=q0 * s, pi95_hi=q1 * s)
    one_run = not ok and math.isfinite(q0) and _overlap(p0, p1, q0 * s, q1 * s)
    row["verdict"] = REPRODUCED if ok else CONSISTENT if one_run else DIFFERS
    if one_run:
        row["reason"] = _consistent_reason(claim, m, p0, p1)
    elif not ok:
        row["reason"] = _differs_reason(claim, m, p0, p1)
    elif claim.note:
        row["reason"] = f"note: {claim.note}"
    return row


def _one_run_interval(claim: Claim, store: StoreReader) -> tuple[float, float]:
    """carrynet's 95 % prediction interval for one seed (unscaled): of the per-seed values for
    a value claim, of the per-seed ratios ``1 - a/b`` or ``a/b - 1`` (paired by seed) for a
    reduction or change; nan for a range or bound claim, or fewer than two seeds."""
    if claim.kind in ("range", "bound"):
        return math.nan, math.nan
    a = _samples(store, claim.cell(), claim.metric)
    if claim.kind in ("reduction", "change"):
        b = _samples(store, claim.cell(**claim.ref), claim.metric)
        seeds = sorted(set(a) & set(b))
        sign = -1.0 if claim.kind == "reduction" else 1.0
        x = np.array([sign * (a[k] / b[k] - 1.0) for k in seeds if b[k] != 0])
    else:
        x = np.array(list(a.values()), dtype=np.float64)
    if x.size < 2:
        return math.nan, math.nan
    return prediction_interval(float(x.mean()), float(x.std(ddof=1)), int(x.size))


def _consistent_reason(claim: Claim, m: float, p0: float, p1: float) -> str:
    mid = 0.5 * (p0 + p1)
    rel = f" (the mean over seeds is {(m - mid) / abs(mid):+.0%} off)" if mid != 0 else ""
    parts = [f"within run-to-run spread: one seed of carrynet could print the paper's value{rel}"]
    if claim.reason:
        parts.append(f"a known difference remains: {claim.reason.removeprefix('known: ')}")
    if claim.note:
        parts.append(f"note: {claim.note}")
    return "; ".join(parts)


def _carrynet_value(claim: Claim, store: StoreReader) -> tuple[float, float, float, int] | None:
    """carrynet's value of the claim with its 95 % interval and number of seeds (unscaled), or
    None when the store lacks it: from the summary for a value, range or bound; the paired
    bootstrap of the per-seed values for a reduction or change."""
    if claim.kind not in ("reduction", "change"):
        return _summary_value(store, claim.cell(), claim.metric)
    a = _samples(store, claim.cell(), claim.metric)
    b = _samples(store, claim.cell(**claim.ref), claim.metric)
    if not a or not b:
        return None
    if claim.kind == "reduction":
        m, lo, hi = paired_bootstrap(a, b, lambda x, y: 1.0 - x / y)
    else:
        m, lo, hi = paired_bootstrap(a, b, lambda x, y: x / y - 1.0)
    return m, lo, hi, min(len(a), len(b))


def _missing_reason(claim: Claim, store: StoreReader) -> str:
    if claim.metric in PLANT_METRICS and not store.has_plant:
        return "not available: comm-only run"
    return f"not in store: {claim.experiment} / {claim.scenario} / {claim.profile}"


def _differs_reason(claim: Claim, m: float, p0: float, p1: float) -> str:
    parts = []
    if claim.reason:
        parts.append(claim.reason)
    mid = 0.5 * (p0 + p1)
    side = "higher" if m > p1 else "lower"
    rel = f" ({(m - mid) / abs(mid):+.0%})" if mid != 0 else ""
    parts.append(f"carrynet is {side} than the paper{rel}")
    if not claim.reason:
        parts.append(f"cause unknown (beyond the run-to-run spread: {UNKNOWN_CAUSE})")
    if claim.note:
        parts.append(f"note: {claim.note}")
    return "; ".join(parts)


def claims_table(store: StoreReader, claims: list[Claim] | None = None) -> pd.DataFrame:
    """One row per stored claim."""
    claims = load_claims() if claims is None else claims
    return pd.DataFrame([evaluate(c, store) for c in claims])
