"""The verdict rule on hand-made stores whose answers are known: the summary (mean and 95 %
interval) is written by hand, the per-seed runs too where a reduction needs them."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from carrynet.report.claims import (
    CONSISTENT,
    DIFFERS,
    MISSING,
    REPRODUCED,
    Claim,
    evaluate,
    load_claims,
)
from carrynet.store.reader import StoreReader

CELL = {"experiment": "main", "scenario": "S2", "profile": "nominal", "n_robots": 4}


def _store(tmp_path, stats: dict[str, tuple], runs: list[dict] | None = None) -> StoreReader:
    """A store whose summary has, for cell S2/nominal of main, ``metric -> (mean, lo, hi, n)``
    (and for main S0/nominal when the metric is given as ``("S0", metric)``)."""
    rows = []
    for key, (mean, lo, hi, n) in stats.items():
        scenario, metric = key if isinstance(key, tuple) else ("S2", key)
        rows.append(
            {**CELL, "cell": f"{scenario}/nominal", "scenario": scenario, "param": None,
             "param_value": math.nan, "metric": metric, "n": n, "mean": mean, "std": math.nan,
             "ci95_lo": lo, "ci95_hi": hi}
        )  # fmt: skip
    pd.DataFrame(rows).to_parquet(tmp_path / "summary.parquet")
    runs = runs or [{**CELL, "cell": "S2/nominal", "seed": 0, "run_id": "r", "status": "ok"}]
    pd.DataFrame(runs).assign(comm_only=True).to_parquet(tmp_path / "runs.parquet")
    return StoreReader(tmp_path)


def _claim(kind="value", metric="jain", **kw) -> Claim:
    return Claim(id="c", section="§V", text="", kind=kind, metric=metric, **kw)


def test_value_claim_overlap_of_intervals(tmp_path):
    # printed "0.25" stands for [0.245, 0.255]
    store = _store(tmp_path, {"jain": (0.26, 0.2549, 0.30, 3), "gini": (0.26, 0.2551, 0.30, 3)})
    ok = evaluate(_claim(paper="0.25"), store)
    assert ok["verdict"] == REPRODUCED and ok["n_seeds"] == 3
    assert (ok["carrynet"], ok["ci95_lo"], ok["ci95_hi"]) == (0.26, 0.2549, 0.30)
    bad = evaluate(_claim(metric="gini", paper="0.25"), store)
    # mean 0.26 against the printed middle 0.25: +4 %
    assert bad["verdict"] == DIFFERS and bad["reason"].startswith("carrynet is higher than")
    assert "(+4%)" in bad["reason"]
    # more printed digits, a narrower interval: "0.250" is [0.2495, 0.2505]
    assert evaluate(_claim(paper="0.250"), store)["verdict"] == DIFFERS


def test_one_seed_uses_the_point_value(tmp_path):
    nan = math.nan
    store = _store(tmp_path, {"jain": (0.2549, nan, nan, 1), "gini": (0.2551, nan, nan, 1)})
    assert evaluate(_claim(paper="0.25"), store)["verdict"] == REPRODUCED
    assert evaluate(_claim(metric="gini", paper="0.25"), store)["verdict"] == DIFFERS


def test_scale_and_derived_success_rate(tmp_path):
    store = _store(tmp_path, {"loss_rate": (0.133, 0.12, 0.14, 2)})
    pct = evaluate(_claim(metric="loss_rate", paper="13.3", scale=100.0), store)
    assert pct["verdict"] == REPRODUCED and pct["carrynet"] == pytest.approx(13.3)
    # success = 1 - loss: mean 0.867, interval [1 - 0.14, 1 - 0.12] = [0.86, 0.88]
    succ = evaluate(_claim(metric="success_rate", paper="0.90"), store)
    assert succ["carrynet"] == pytest.approx(0.867)
    assert (succ["ci95_lo"], succ["ci95_hi"]) == pytest.approx((0.86, 0.88))
    assert succ["verdict"] == DIFFERS  # [0.895, 0.905] misses [0.86, 0.88]


def test_range_and_bound_claims(tmp_path):
    store = _store(tmp_path, {"J_combined": (0.165, 0.160, 0.170, 3), "cov": (0.05, 0.02, 0.08, 3)})
    rng = {"kind": "range", "paper_lo": "0.158", "paper_hi": "0.163"}
    assert evaluate(_claim(metric="J_combined", **rng), store)["verdict"] == REPRODUCED
    high = {"kind": "range", "paper_lo": "0.171", "paper_hi": "0.18"}
    assert evaluate(_claim(metric="J_combined", **high), store)["verdict"] == DIFFERS
    # a bound needs the whole interval inside: [0.02, 0.08] is in [0, 0.1] but not in [0, 0.07]
    assert evaluate(_claim("bound", "cov", paper_lo="0", paper_hi="0.1"), store)["verdict"] == (
        REPRODUCED
    )
    assert evaluate(_claim("bound", "cov", paper_lo="0", paper_hi="0.07"), store)["verdict"] == (
        DIFFERS
    )


def test_reduction_is_the_paired_bootstrap_of_the_runs(tmp_path):
    # loss in S2 is half that of S0 on every seed: the reduction is 50 % with zero width
    runs = [
        {**CELL, "scenario": sc, "cell": f"{sc}/nominal", "seed": s, "run_id": f"{sc}{s}",
         "status": "ok", "loss_rate": v}
        for sc, vals in (("S0", (0.2, 0.3, 0.4)), ("S2", (0.1, 0.15, 0.2)))
        for s, v in enumerate(vals)
    ]  # fmt: skip
    store = _store(tmp_path, {"loss_rate": (0.15, 0.1, 0.2, 3)}, runs)
    red = {"kind": "reduction", "metric": "loss_rate", "scale": 100.0, "ref": {"scenario": "S0"}}
    row = evaluate(_claim(paper="50", **red), store)
    assert row["verdict"] == REPRODUCED and row["n_seeds"] == 3
    assert (row["carrynet"], row["ci95_lo"], row["ci95_hi"]) == pytest.approx((50, 50, 50))
    assert evaluate(_claim(paper="40", **red), store)["verdict"] == DIFFERS


def test_missing_cells_and_plant_metrics(tmp_path):
    store = _store(tmp_path, {"jain": (0.25, 0.25, 0.25, 2)})
    other = evaluate(_claim(paper="0.25", experiment="sens_kp", param_value=1.2), store)
    assert other["verdict"] == MISSING and other["reason"] == "not in store: sens_kp / S2 / nominal"
    plant = evaluate(_claim(metric="V_ss_mean", paper="0.06"), store)
    assert plant["verdict"] == MISSING and plant["reason"] == "not available: comm-only run"
    assert math.isnan(plant["carrynet"]) and plant["n_seeds"] == 0


def test_known_jcombined_reason_is_stated(tmp_path):
    # the paper's J_combined of S0 cannot be reached from its own formulas: carrynet's ~0.06
    # differs, and the claim's stored reason is given first
    claim = next(c for c in load_claims() if c.id == "jcomb_S0")
    assert claim.reason
    sel = claim.cell()
    store = _store(tmp_path, {(sel["scenario"], claim.metric): (0.06, 0.058, 0.062, 3)})
    row = evaluate(claim, store)
    assert row["verdict"] == DIFFERS
    assert row["reason"].startswith(claim.reason + "; carrynet is lower than the paper")


def _seeded(tmp_path, metric: str, values: list[float], scenario: str = "S2", extra=()):
    """A store whose runs hold ``values`` per seed (and ``extra`` rows) and whose summary is
    their mean and t-interval, as the study writes it."""
    from carrynet.store.stats import mean_ci

    runs = [{**CELL, "scenario": scenario, "cell": f"{scenario}/nominal", "seed": k,
             "run_id": f"{scenario}{k}", "status": "ok", metric: v}
            for k, v in enumerate(values)] + list(extra)  # fmt: skip
    ci = mean_ci(values)
    return _store(tmp_path, {metric: (ci.mean, ci.lo, ci.hi, ci.n)}, runs)


def test_prediction_interval_by_hand():
    from carrynet.store.stats import prediction_interval

    # values 0.16, 0.17, 0.18: mean 0.17, sd 0.01, t_{0.975,2} = 4.302653; half-width
    # 4.302653 * 0.01 * sqrt(1 + 1/3) = 0.0496828
    lo, hi = prediction_interval(0.17, 0.01, 3)
    assert (lo, hi) == (pytest.approx(0.17 - 0.0496828, abs=1e-7), pytest.approx(0.2196828))
    assert all(math.isnan(v) for v in prediction_interval(0.17, 0.01, 1))


def test_three_verdicts_on_known_data(tmp_path):
    # 10 seeds: 0.160, 0.162, ..., 0.178; mean 0.169, sd = 0.0060553 (step 0.002, n = 10);
    # CI half-width t_{.975,9} 2.262157 * 0.0060553 / sqrt 10 = 0.0043316 -> [0.16467, 0.17333];
    # PI half-width 2.262157 * 0.0060553 * sqrt(1.1) = 0.0143666 -> [0.15463, 0.18337]
    values = [0.160 + 0.002 * k for k in range(10)]
    store = _seeded(tmp_path, "loss_rate", values)
    reproduced = evaluate(_claim(metric="loss_rate", paper="0.17"), store)  # [0.165, 0.175]
    assert reproduced["verdict"] == REPRODUCED
    one_run = evaluate(_claim(metric="loss_rate", paper="0.18"), store)  # [0.175, 0.185]
    assert one_run["verdict"] == CONSISTENT
    assert one_run["pi95_lo"] == pytest.approx(0.169 - 0.0143666, abs=1e-6)
    assert one_run["reason"].startswith("within run-to-run spread")
    differs = evaluate(_claim(metric="loss_rate", paper="0.19"), store)  # [0.185, 0.195]
    assert differs["verdict"] == DIFFERS


def test_a_bound_claim_has_no_one_run_tier(tmp_path):
    # [0, 0.004] is not inside [-0.001, 0.001]; no prediction interval is asked of a bound
    store = _seeded(tmp_path, "V_peak_slope", [0.0, 0.002, 0.004])
    row = evaluate(_claim("bound", "V_peak_slope", paper_lo="-0.001", paper_hi="0.001"), store)
    assert row["verdict"] == DIFFERS and math.isnan(row["pi95_lo"])


def test_reasons_are_specific_or_say_the_cause_is_unknown(tmp_path):
    # the same 10 seeds as above: mean 0.169, PI [0.15463, 0.18337]
    values = [0.160 + 0.002 * k for k in range(10)]
    store = _seeded(tmp_path, "loss_rate", values)
    # differs, no known cause: "cause unknown", never a generic excuse
    bare = evaluate(_claim(metric="loss_rate", paper="0.19"), store)
    assert bare["reason"] == (
        "carrynet is lower than the paper (-11%); cause unknown (beyond the run-to-run spread: "
        "no difference of model or reading is known to explain it)"
    )  # (0.169 - 0.19) / 0.19 = -11 %
    known = evaluate(_claim(metric="loss_rate", paper="0.19", reason="the model says so"), store)
    assert known["reason"] == "the model says so; carrynet is lower than the paper (-11%)"
    # consistent with one run: run-to-run spread, and a known cause still said
    one = evaluate(_claim(metric="loss_rate", paper="0.18", reason="the model says so"), store)
    assert one["reason"] == (
        "within run-to-run spread: one seed of carrynet could print the paper's value (the mean "
        "over seeds is -6% off); a known difference remains: the model says so"
    )  # (0.169 - 0.18) / 0.18 = -6.1 %
