"""The report from a reduced synthetic store: every file, every figure, the claims table,
and no simulation while reporting."""

from __future__ import annotations

import shutil

import carrynet.network
import pandas as pd
import pytest
from PIL import Image

import carrynet.api
from carrynet.report import figures
from carrynet.report.build import build_report
from carrynet.report.claims import VERDICT_RULE, load_claims
from carrynet.report.store import Store
from carrynet.report.tables import TABLES


def _no_sim(*a, **k):
    raise AssertionError("the report must not simulate")


@pytest.fixture
def no_simulator(monkeypatch):
    monkeypatch.setattr(carrynet.api, "run_config", _no_sim)
    monkeypatch.setattr(carrynet.api, "run", _no_sim)
    monkeypatch.setattr(carrynet.api, "simulate_network", _no_sim)
    monkeypatch.setattr(carrynet.network, "simulate_network", _no_sim)


@pytest.fixture(scope="module")
def built(store_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("built") / "store"
    shutil.copytree(store_dir, root)
    mp = pytest.MonkeyPatch()
    mp.setattr(carrynet.api, "run_config", _no_sim)
    mp.setattr(carrynet.network, "simulate_network", _no_sim)
    try:
        html = build_report(root)
    finally:
        mp.undo()
    return root, html


def test_every_file(built):
    root, html = built
    assert html == root / "report.html" and html.stat().st_size > 0
    assert (root / "report.md").stat().st_size > 0
    for spec in figures.FIGURES:
        for ext in ("png", "pdf"):
            assert (root / "report" / "figures" / f"{spec.name}.{ext}").stat().st_size > 0
    for name, _, _ in TABLES:
        for ext in ("md", "csv"):
            assert (root / "report" / "tables" / f"{name}.{ext}").stat().st_size > 0


def test_every_figure_is_an_image_of_the_expected_size(built, no_simulator):
    root, _ = built
    store = Store(root)
    for spec in figures.FIGURES:
        fig = figures.render(spec, store)
        w, h = (round(v) for v in fig.get_size_inches() * fig.dpi)
        with Image.open(root / "report" / "figures" / f"{spec.name}.png") as im:
            assert im.size == (w, h), spec.name
            assert im.convert("L").getextrema()[0] < 128, f"{spec.name} looks blank"


def test_claims_table_one_row_per_claim(built):
    root, _ = built
    claims = load_claims()
    df = pd.read_csv(root / "report" / "tables" / "claims.csv")
    assert len(df) == len(claims) == len({c.id for c in claims})
    assert list(df["id"]) == [c.id for c in claims]
    assert set(df["verdict"]) <= {"reproduced", "differs", "not available"}
    assert VERDICT_RULE.split(".")[0] in html_text(root)
    # every claim says where the paper states it
    assert all(c.section.startswith(("§V", "conclusion")) for c in claims)


def html_text(root):
    return (root / "report.html").read_text()


def test_html_embeds_every_image(built):
    root, _ = built
    text = html_text(root)
    n_img = text.count('src="data:image/png;base64,')
    assert n_img == len(figures.FIGURES)


def test_known_jcombined_reason_is_stated(built):
    root, _ = built
    df = pd.read_csv(root / "report" / "tables" / "claims.csv").set_index("id")
    row = df.loc["jcomb_S0"]
    if row["verdict"] == "differs":
        assert "DESIGN §1.7" in row["reason"]


def test_comm_only_store(comm_store_dir, tmp_path, no_simulator):
    root = tmp_path / "store"
    shutil.copytree(comm_store_dir, root)
    build_report(root)
    text = (root / "report.html").read_text()
    assert "not available: comm-only run" in text
    for name in ("force_imb", "imb_boxplot", "stability", "payload_path"):
        assert not (root / "report" / "figures" / f"{name}.png").exists()
    for name in ("ts_time", "delay", "comm_cost_time", "fairness", "harsh", "sensitivity"):
        assert (root / "report" / "figures" / f"{name}.png").exists()
    df = pd.read_csv(root / "report" / "tables" / "claims.csv").set_index("id")
    assert df.loc["vss_mean_S0", "verdict"] == "not available"
    assert "comm-only" in df.loc["vss_mean_S0", "reason"]


def test_verdict_rule_on_a_hand_made_claim(store_dir):
    from carrynet.report.claims import Claim, evaluate

    store = Store(store_dir)
    # Jain of a static leader is exactly 1/N = 0.25 in every seed: printed "0.25" reproduces,
    # "0.30" does not (its interval [0.295, 0.305] misses [0.25, 0.25]).
    ok = evaluate(
        Claim(
            id="a", section="§V", text="", kind="value", metric="jain", paper="0.25", scenario="S0"
        ),
        store,
    )
    bad = evaluate(
        Claim(
            id="b", section="§V", text="", kind="value", metric="jain", paper="0.30", scenario="S0"
        ),
        store,
    )
    assert ok["verdict"] == "reproduced" and bad["verdict"] == "differs"
    assert abs(ok["carrynet"] - 0.25) < 1e-12
