"""The paper's quantitative claims (``claims.toml``) checked against a result store.

Verdict rule (:data:`VERDICT_RULE`): a printed number stands for an interval of half a unit in
its last printed digit (0.25 means [0.245, 0.255]). A claim is *reproduced* when that interval
overlaps carrynet's 95 % interval of the mean over seeds (t-interval for a value; paired
bootstrap over seeds, 4000 resamples with a fixed seed, for a reduction or change); with a
single seed, when the carrynet value itself lies in the printed interval. A ``range`` claim
is reproduced when carrynet's interval overlaps the stated range; a ``bound`` claim when the
whole interval lies inside the bound. Nothing is tuned to match.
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

from carrynet.report.store import PLANT_METRICS, Store, mean_ci

VERDICT_RULE = (
    "A printed number stands for the interval of half a unit in its last digit (0.25 means "
    "[0.245, 0.255]). Reproduced: that interval overlaps carrynet's 95 % interval of the mean "
    "over seeds (Student-t for values; paired bootstrap over seeds, 4000 resamples, for "
    "relative reductions/changes). Range claims: carrynet's interval overlaps the stated range. "
    "Bound claims: carrynet's whole interval lies inside the bound. With one seed the point "
    "value is used. Otherwise: differs."
)
REPRODUCED, DIFFERS, MISSING = "reproduced", "differs", "not available"
_BOOT = 4000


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


def load_claims() -> list[Claim]:
    """All claims shipped with carrynet (package data ``carrynet/report/claims.toml``)."""
    text = resources.files("carrynet.report").joinpath("claims.toml").read_text()
    return [Claim(**c) for c in tomllib.loads(text)["claim"]]


def _samples(store: Store, sel: dict[str, Any], metric: str) -> pd.Series:
    """Per-seed values of ``metric`` (or a derived metric) in the cell, indexed by seed."""
    df = store.select(
        sel["experiment"],
        scenario=sel["scenario"],
        profile=sel["profile"],
        n_robots=sel["n_robots"],
    )
    if sel.get("param_value") is not None and not df.empty:
        df = df[np.isclose(df["param_value"].astype(float), float(sel["param_value"]))]
    if df.empty:
        return pd.Series(dtype=float)
    if metric == "success_rate":
        vals = 1.0 - df["loss_rate"]
    elif metric in df:
        vals = df[metric]
    else:
        return pd.Series(dtype=float)
    s = pd.Series(vals.to_numpy(dtype=np.float64), index=df["seed"].to_numpy())
    return s[np.isfinite(s.to_numpy())]


def _bootstrap(a: pd.Series, b: pd.Series, fn) -> tuple[float, float, float]:
    """Point value and 95 % percentile interval of ``fn(mean a, mean b)``; paired by seed when
    the seeds coincide, otherwise resampled independently."""
    point = fn(a.mean(), b.mean())
    rng = np.random.default_rng(20240601)
    common = a.index.intersection(b.index)
    if len(common) >= 2 and len(common) == len(a) == len(b):
        av, bv = a.loc[common].to_numpy(), b.loc[common].to_numpy()
        idx = rng.integers(0, len(common), size=(_BOOT, len(common)))
        stats = fn(av[idx].mean(axis=1), bv[idx].mean(axis=1))
    elif len(a) >= 2 and len(b) >= 2:
        ia = rng.integers(0, len(a), size=(_BOOT, len(a)))
        ib = rng.integers(0, len(b), size=(_BOOT, len(b)))
        stats = fn(a.to_numpy()[ia].mean(axis=1), b.to_numpy()[ib].mean(axis=1))
    else:
        return float(point), math.nan, math.nan
    lo, hi = np.nanpercentile(stats, [2.5, 97.5])
    return float(point), float(lo), float(hi)


def _overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    return a0 <= b1 and b0 <= a1


def evaluate(claim: Claim, store: Store) -> dict[str, Any]:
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
        "verdict": MISSING,
        "reason": "",
    }
    a = _samples(store, claim.cell(), claim.metric)
    if claim.kind in ("reduction", "change"):
        b = _samples(store, claim.cell(**claim.ref), claim.metric)
        if a.empty or b.empty:
            row["reason"] = _missing_reason(claim, store)
            return row
        if claim.kind == "reduction":
            m, lo, hi = _bootstrap(a, b, lambda x, y: 1.0 - x / y)
        else:
            m, lo, hi = _bootstrap(a, b, lambda x, y: x / y - 1.0)
        n = min(len(a), len(b))
    else:
        if a.empty:
            row["reason"] = _missing_reason(claim, store)
            return row
        m, lo, hi = mean_ci(a.to_numpy())
        n = len(a)
    s = claim.scale
    m, lo, hi = m * s, lo * s, hi * s
    row.update(carrynet=m, ci95_lo=lo, ci95_hi=hi, n_seeds=n)
    p0, p1 = claim.paper_interval()
    has_ci = math.isfinite(lo) and math.isfinite(hi)
    c0, c1 = (lo, hi) if has_ci else (m, m)
    inside = p0 <= c0 and c1 <= p1
    ok = inside if claim.kind == "bound" else _overlap(p0, p1, c0, c1)
    row["verdict"] = REPRODUCED if ok else DIFFERS
    if not ok:
        row["reason"] = _differs_reason(claim, m, p0, p1)
    elif claim.note:
        row["reason"] = f"note: {claim.note}"
    return row


def _missing_reason(claim: Claim, store: Store) -> str:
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
        parts.append(
            "the paper reports one run of its own implementation; carrynet follows "
            "DESIGN.md's reading of the model"
        )
    if claim.note:
        parts.append(f"note: {claim.note}")
    return "; ".join(parts)


def claims_table(store: Store, claims: list[Claim] | None = None) -> pd.DataFrame:
    """One row per stored claim."""
    claims = load_claims() if claims is None else claims
    return pd.DataFrame([evaluate(c, store) for c in claims])
