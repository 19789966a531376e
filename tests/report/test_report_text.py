"""The report's words and numbers: number formatting, the claims grouped by shared cause,
the main table's cells (units, the paired difference, the paper's value), the parameters
that differ, the layout chosen by store kind, and plain captions."""

from __future__ import annotations

import pandas as pd
import pytest

from carrynet.report import figures, tables
from carrynet.report.claims import CONSISTENT, DIFFERS, REPRODUCED, load_causes, load_claims
from carrynet.report.headline import SPECIFIC, UNKNOWN, cause_counts, headline_paragraph
from carrynet.report.layouts import FALLBACK_KIND, layout_for, store_kind
from carrynet.report.numbers import fmt_ci, fmt_num
from carrynet.report.page import caption
from carrynet.store.reader import StoreReader


def test_numbers_fixed_or_engineering():
    assert fmt_num(3333.33) == "3333"  # 4 digits before the point: no decimals
    assert fmt_num(0.035212) == "0.0352"  # 3 significant figures
    assert fmt_num(1.0234e-5) == "10.2e-6"  # below 1e-3: exponent a multiple of 3
    assert fmt_num(123456.0) == "123e3" and fmt_num(999999.0) == "1.00e6"
    assert fmt_num(0.0) == "0" and fmt_num(float("nan")) == "-"
    # a symmetric interval as mean ± half-width, to the mean's last digit
    assert fmt_ci(0.0352, 0.0349, 0.0355) == "0.0352 ± 0.0003"
    assert fmt_ci(10.2e-6, 10.0e-6, 10.4e-6) == "10.2e-6 ± 0.2e-6"
    # a half-width larger than the mean sets the precision of both
    assert fmt_ci(-0.00028, -0.00224, 0.00168, signed=True) == "-0.00028 ± 0.00196"
    assert fmt_ci(0.5, 0.4, 0.7) == "0.500 [0.400, 0.700]"  # asymmetric: the ends
    assert fmt_ci(3333.0, 3333.0, 3333.0) == "3333"  # no spread: the value alone
    assert fmt_ci(1.0, 0.9, 1.1, signed=True) == "+1.00 ± 0.10"


def _claims(rows):
    base = {"reason": "", "cause": ""}
    return pd.DataFrame([{**base, **r} for r in rows])


def test_claims_not_reproduced_are_counted_by_cause_each_once():
    causes = list(load_causes())
    assert {"jcombined_formula", "vss_rigid_grasp"} <= set(causes)
    df = _claims(
        [{"verdict": DIFFERS, "cause": "jcombined_formula"}] * 3
        + [{"verdict": CONSISTENT, "cause": "jcombined_formula"}]
        + [{"verdict": DIFFERS, "cause": "vss_rigid_grasp"}] * 2
        + [{"verdict": DIFFERS, "reason": "its own; carrynet is higher"}]
        + [{"verdict": DIFFERS, "reason": "carrynet is lower; cause unknown (beyond ...)"}] * 2
        + [{"verdict": REPRODUCED, "cause": "jcombined_formula"}]  # not counted
    )
    got = cause_counts(df).set_index("cause")
    titles = load_causes()
    j, v = titles["jcombined_formula"].title, titles["vss_rigid_grasp"].title
    assert got.loc[j, "differ"] == 3 and got.loc[j, "consistent with one run"] == 1
    assert got.loc[v, "differ"] == 2
    assert got.loc[SPECIFIC, "differ"] == 1 and got.loc[UNKNOWN, "differ"] == 2
    assert list(got.index)[0] == j  # the largest first
    assert int(got["differ"].sum()) == 8  # every claim that differs, once


def test_every_shared_cause_is_used_and_resolves_to_its_text():
    causes = load_causes()
    claims = load_claims()
    used = {c.cause for c in claims if c.cause}
    assert used == set(causes)
    for c in claims:
        if c.cause:
            assert c.reason == causes[c.cause].text
    # the two causes of most differences: 27 J_combined claims, 15 V_ss claims
    assert sum(c.cause == "jcombined_formula" for c in claims) == 27
    assert sum(c.cause == "vss_rigid_grasp" for c in claims) == 15


def test_short_reason_names_the_cause_by_its_title():
    c = load_causes()["jcombined_formula"]
    full = f"{c.text}; carrynet is lower than the paper (-64%)"
    assert tables.short_reason(full, "jcombined_formula") == (
        f"[{c.title}]; carrynet is lower than the paper (-64%)"
    )
    assert tables.short_reason("its own", "") == "its own"


def test_main_table_units_difference_and_paper(store_dir):
    df = tables.main_table(StoreReader(store_dir)).set_index("metric (unit)")
    assert "packet loss (%)" in df.index and "mean delay (ms)" in df.index
    loss_s0 = df.loc["packet loss (%)", "S0"]
    assert "paper 17.1" in loss_s0 and "Δ" not in loss_s0  # S0 is the reference
    loss_s1 = df.loc["packet loss (%)", "S1"].split("\n")
    assert loss_s1[1].startswith("Δ vs S0 ") and loss_s1[1].endswith(" points")
    assert loss_s1[2] == "paper 11.1"
    # the loss in %: the stored fraction times 100
    s = StoreReader(store_dir).stat("loss_rate", "main", scenario="S0", profile="nominal")
    assert loss_s0.startswith(fmt_num(100 * float(s.iloc[0]["mean"])))
    assert all("e+" not in str(v) for v in df.to_numpy().ravel())  # no 3.33e+03 notation


def test_parameters_absent_is_not_a_difference(store_dir):
    df = tables.parameters_table(StoreReader(store_dir)).set_index("parameter")
    absent = df[(df == tables.ABSENT).any(axis=1)]
    for key, row in absent.iterrows():
        present = {str(v) for v in row.drop("differs") if v != tables.ABSENT}
        assert (row["differs"] == "yes") == (len(present) > 1), key
    assert df.loc["sampling.policy", "differs"] == "yes"


def test_layout_by_store_kind():
    assert store_kind({}) == "reproduce"
    assert store_kind({"study": "sweep"}) == "sweep"
    assert store_kind({"study": "study:burst"}) == "study"
    assert store_kind({"study": "reading:x"}) == "reading"
    assert layout_for("reading") is layout_for(FALLBACK_KIND)  # no layout of its own
    assert layout_for("reproduce") is not layout_for("sweep")


def test_captions_are_plain_words():
    for spec in figures.FIGURES + figures.STUDY_FIGURES:
        cap = caption(spec)
        assert cap and "Fig." not in cap and not cap.startswith("("), spec.name


def test_headline_paragraph_states_intervals_and_causes(store_dir):
    from carrynet.report.claims import claims_table

    store = StoreReader(store_dir)
    text = headline_paragraph(store, claims_table(store))
    assert text.startswith("2 seeds per cell")
    assert "±" in text and "Δ" in text
    assert "of the paper's 85 quantitative claims" in text.lower()
    assert "J_combined cannot follow from its own formulas" in text


@pytest.fixture(scope="module")
def sweep_store(tmp_path_factory):
    import carrynet

    res = carrynet.sweep("S0", {"channel.p_loss": [0.02, 0.2], "sampling.t_fixed_s": [0.06, 0.12]},
                         seeds=2, comm_only=True, horizon_s=10,
                         out_dir=tmp_path_factory.mktemp("sweep") / "s", jobs=1)  # fmt: skip
    assert res.n_failed == 0
    return res.out_dir


def test_sweep_report_has_its_cells_differences_and_a_figure_per_parameter(sweep_store):
    from carrynet.report.build import build_report

    html = build_report(sweep_store).read_text()
    assert "not available" not in html  # no paper claims on a sweep
    assert html.index('id="headline"') < html.index('id="figures"')
    cells = pd.read_csv(sweep_store / "report" / "tables" / "cells_sweep.csv")
    assert len(cells) == 4 and {"channel.p_loss", "sampling.t_fixed_s"} <= set(cells.columns)
    loss = cells["packet loss (%)"]
    assert "Δ" not in loss[0] and all("Δ" in v for v in loss[1:])  # against the first cell
    # the paired difference of the last cell: the summary's, in points
    s = StoreReader(sweep_store).summary
    r = s[(s["metric"] == "loss_rate") & (s["cell"] == s["cell"].iloc[-1])].iloc[0]
    assert fmt_num(100 * float(r["diff_mean"])).lstrip("-") in loss.iloc[-1]
    for i in range(2):
        assert (sweep_store / "report" / "figures" / f"sweep_{i}.png").is_file()
    assert html.count("<figure") == 2
