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
NUMBER = r"-?\d+(?:\.\d+)?(?:e[-+]\d+)?"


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


def _parse(cell: str) -> tuple[float, float, float]:
    m = re.fullmatch(rf"({NUMBER}) \[({NUMBER}), ({NUMBER})\]", cell)
    assert m, cell
    return float(m[1]), float(m[2]), float(m[3])


@pytest.mark.parametrize("profile", ["nominal", "harsh"])
def test_main_table_in_report_md_is_the_summary(reproduced, summary, profile):
    md = (reproduced / "report.md").read_text()
    rows = markdown_table(md, f"### Main results, {profile} profile: mean [95 % CI] over seeds")
    main = summary[(summary["experiment"] == "main") & (summary["profile"] == profile)]
    assert [r["metric"] for r in rows] == [m for m in MAIN_METRICS if m in set(main["metric"])]
    for r in rows:
        assert list(r)[1:] == ["S0", "S1", "S2", "Baseline"]
        for sc in ("S0", "S1", "S2", "Baseline"):
            x = main[(main["metric"] == r["metric"]) & (main["scenario"] == sc)].iloc[0]
            got = _parse(r[sc])
            want = (x["mean"], x["ci95_lo"], x["ci95_hi"])
            for g, w in zip(got, want, strict=True):  # 3 significant digits as printed
                assert g == pytest.approx(w, rel=5e-3, abs=1e-12), (r["metric"], sc, got, want)
            assert got[1] <= got[0] <= got[2]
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
