"""The report of a store written by ``carrynet.reproduce`` itself (every experiment, 2 seeds,
20 s, comm-only): the numbers in the report are those of ``summary.parquet``, every claim that
does not need the plant finds its cell (experiment names agree end to end), and the files are
valid."""

from __future__ import annotations

import math
import re

import pandas as pd
import pytest
from tests.report.files import assert_pdf, html_image_sizes, markdown_table, png_size

from carrynet.report import figures
from carrynet.report.claims import MISSING, PLANT_METRICS, VERDICTS, load_claims
from carrynet.report.figures.sweeps import SENSITIVITY_PANELS
from carrynet.report.tables import MAIN_METRICS, fmt_ci

PLANT_FIGURES = {"force_imb", "imb_boxplot", "stability", "payload_path"}


@pytest.fixture(scope="module")
def summary(reproduced) -> pd.DataFrame:
    return pd.read_parquet(reproduced / "summary.parquet")


@pytest.fixture(scope="module")
def claims(reproduced) -> pd.DataFrame:
    return pd.read_csv(reproduced / "report" / "tables" / "claims.csv", keep_default_na=False)


def test_claims_table_has_every_claim_with_a_verdict(claims):
    assert len(claims) == 85
    assert list(claims["id"]) == [c.id for c in load_claims()]
    assert set(claims["verdict"]) <= set(VERDICTS)
    by_id = {c.id: c for c in load_claims()}
    for row in claims.itertuples():
        if by_id[row.id].metric in PLANT_METRICS:
            assert row.verdict == MISSING and row.reason == "not available: comm-only run"
        else:  # the store has every experiment: each claim finds its cell
            assert row.verdict != MISSING, (row.id, row.reason)
            assert row.seeds == 2, row.id


def _cell(summary: pd.DataFrame, sel: dict, metric: str) -> pd.Series:
    s = summary[(summary["metric"] == metric) & (summary["experiment"] == sel["experiment"])]
    for k in ("scenario", "profile", "n_robots"):
        s = s[s[k] == sel[k]]
    if sel.get("param_value") is not None:
        s = s[(s["param_value"] - sel["param_value"]).abs() < 1e-9]
    assert len(s) == 1, (sel, metric)
    return s.iloc[0]


def test_value_claims_carry_the_summary_interval(summary, claims):
    shown = claims.set_index("id")["carrynet [95% CI]"]
    n = 0
    for c in load_claims():
        if c.kind == "value" and c.metric in set(summary["metric"]):
            r = _cell(summary, c.cell(), c.metric)
            k = c.scale
            expected = fmt_ci(r["mean"] * k, r["ci95_lo"] * k, r["ci95_hi"] * k)
            assert shown[c.id] == expected, c.id
            n += 1
    assert n >= 30


_NUM = r"[-+]?\d+(?:\.\d+)?(?:e-?\d+)?"


def _num(s: str) -> float:
    return float(s)  # fixed "0.0352" or engineering "10.2e-6"


def _parse(text: str) -> tuple[float, float]:
    """(value, half-width) of "m ± h" or "m" (no spread: half-width 0)."""
    m = re.fullmatch(rf"({_NUM})(?: ± ({_NUM}))?(?: \w+)?", text)
    assert m, text
    return _num(m[1]), _num(m[2]) if m[2] else 0.0


def _close(got: float, want: float, half: float) -> bool:
    # 3 significant figures of the larger of |value| and the half-width, as printed
    return abs(got - want) <= 5e-3 * max(abs(want), half) + 1e-12


@pytest.mark.parametrize("profile", ["nominal", "harsh"])
def test_main_table_in_report_md_is_the_summary(reproduced, summary, profile):
    from carrynet.report.numbers import info
    from carrynet.report.tables import MAIN_TITLE

    md = (reproduced / "report.md").read_text()
    rows = markdown_table(md, f"### {MAIN_TITLE.format(profile=profile)}")
    main = summary[(summary["experiment"] == "main") & (summary["profile"] == profile)]
    metrics = [m for m in MAIN_METRICS if m in set(main.loc[main["n"] > 0, "metric"])]
    assert [r["metric (unit)"] for r in rows] == [info(m).heading for m in metrics]
    for metric, r in zip(metrics, rows, strict=True):
        assert list(r)[1:] == ["S0", "S1", "S2", "Baseline"]
        k = info(metric).scale
        for sc in ("S0", "S1", "S2", "Baseline"):
            x = main[(main["metric"] == metric) & (main["scenario"] == sc)].iloc[0]
            lines = r[sc].split("<br>")
            v, h = _parse(lines[0])
            want_h = 0.5 * (x["ci95_hi"] - x["ci95_lo"]) * k
            assert _close(v, x["mean"] * k, want_h), (metric, sc, lines[0])
            assert _close(h, want_h, max(abs(x["mean"] * k), want_h)), (metric, sc, lines[0])
            diff = [ln for ln in lines if ln.startswith("Δ vs S0 ")]
            assert bool(diff) == (sc != "S0"), (metric, sc, lines)  # S0 is the reference
            if diff:
                d, dh = _parse(diff[0].removeprefix("Δ vs S0 "))
                want_dh = 0.5 * (x["diff_ci95_hi"] - x["diff_ci95_lo"]) * k
                ref = max(abs(x["diff_mean"] * k), want_dh, 1e-9 * abs(x["mean"] * k))
                assert abs(d - x["diff_mean"] * k) <= 5e-3 * ref + 1e-12, (metric, sc, diff)
    # the same cells differ between the profiles: the table is not one profile twice
    s0 = main[(main["metric"] == "loss_rate") & (main["scenario"] == "S0")]["mean"].iloc[0]
    other = summary[
        (summary["experiment"] == "main")
        & (summary["profile"] != profile)
        & (summary["metric"] == "loss_rate")
        & (summary["scenario"] == "S0")
    ]["mean"].iloc[0]
    assert not math.isclose(s0, other)


def test_figures_are_valid_files(reproduced):
    html = (reproduced / "report.html").read_text()
    sizes = html_image_sizes(html)
    fig_dir = reproduced / "report" / "figures"
    assert set(sizes) == {s.name for s in figures.FIGURES} - PLANT_FIGURES
    for name, size in sizes.items():
        assert png_size(fig_dir / f"{name}.png") == size, name
        assert_pdf(fig_dir / f"{name}.pdf")
    for name in PLANT_FIGURES:
        assert not (fig_dir / f"{name}.png").exists()


def test_sensitivity_panels_name_experiments_in_the_store(reproduced, summary):
    assert {e for e, _, _ in SENSITIVITY_PANELS} <= set(summary["experiment"])
    md = (reproduced / "report.md").read_text()
    assert "not in store" not in md and "no sensitivity experiments" not in md


def test_scenario_table_from_the_store(reproduced):
    df = pd.read_csv(reproduced / "report" / "tables" / "scenarios.csv")
    assert list(df["scenario"]) == ["S0", "S1", "S2", "Baseline"]
    assert df["description"].str.len().min() > 10
    assert list(df["MAC"]) == ["tdma", "tdma", "tdma", "csma"]
    assert df.set_index("scenario").loc["S2", "leadership"] == "random every 10.0 s"
