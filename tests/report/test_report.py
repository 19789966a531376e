"""The report from a synthetic store (plant for the nominal main cells): every file is what it
says, the HTML embeds the very PNGs, the comm-only path, errors, and no simulation."""

from __future__ import annotations

import base64
import re
import shutil

import pandas as pd
import pytest
from tests.report.files import assert_pdf, html_image_sizes, markdown_table, png_size

import carrynet.api
from carrynet.cli import main
from carrynet.errors import ConfigError
from carrynet.report import figures, style
from carrynet.report.build import build_report
from carrynet.report.claims import VERDICT_RULE, VERDICTS, load_claims
from carrynet.report.tables import TABLES

FIGURE_SIZES = {
    tuple(round(v * style.DPI) for v in size) for size in (style.COLUMN_IN, style.WIDE_IN)
} | {(576, 528)}  # the payload path: 4.8 x 4.4 in


def _no_sim(*a, **k):
    raise AssertionError("the report must not simulate")


@pytest.fixture
def no_simulator(monkeypatch):
    monkeypatch.setattr(carrynet.api, "run_config", _no_sim)
    monkeypatch.setattr(carrynet.api, "run", _no_sim)


@pytest.fixture(scope="module")
def built(store_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("built") / "store"
    shutil.copytree(store_dir, root)
    mp = pytest.MonkeyPatch()
    mp.setattr(carrynet.api, "run_config", _no_sim)
    try:
        html = build_report(root)
    finally:
        mp.undo()
    return root, html


def test_every_figure_is_a_png_and_a_pdf_of_its_size(built):
    root, html = built
    assert html == root / "report.html"
    sizes = html_image_sizes(html.read_text())
    assert set(sizes) == {spec.name for spec in figures.FIGURES}
    for spec in figures.FIGURES:
        png = root / "report" / "figures" / f"{spec.name}.png"
        assert png_size(png) == sizes[spec.name], spec.name
        assert sizes[spec.name] in FIGURE_SIZES, (spec.name, sizes[spec.name])
        assert_pdf(root / "report" / "figures" / f"{spec.name}.pdf")


def test_every_table_as_markdown_and_csv_with_the_same_content(built):
    root, _ = built
    report_md = (root / "report.md").read_text()
    for name, title, _ in TABLES:
        csv = pd.read_csv(root / "report" / "tables" / f"{name}.csv", keep_default_na=False)
        md_text = (root / "report" / "tables" / f"{name}.md").read_text()
        md = markdown_table("heading\n" + md_text, "heading")
        assert len(md) == len(csv) > 0, name
        assert list(md[0]) == list(csv.columns), name
        if name != "claims":  # the claims table is in report.md under its own heading
            assert f"### {title}" in report_md and md_text in report_md


def test_html_embeds_the_very_pngs(built):
    root, html = built
    text = html.read_text()
    embedded = re.findall(
        r'<figure id="fig-([\w-]+)"><img [^>]*src="data:image/png;base64,([^"]+)"', text
    )
    assert len(embedded) == len(figures.FIGURES)
    for name, data in embedded:
        assert base64.b64decode(data) == (root / "report" / "figures" / f"{name}.png").read_bytes()
    assert VERDICT_RULE.split(".")[0] in text


def test_claims_table_one_row_per_claim(built):
    root, _ = built
    claims = load_claims()
    df = pd.read_csv(root / "report" / "tables" / "claims.csv")
    assert len(df) == len(claims) == len({c.id for c in claims}) == 85
    assert list(df["id"]) == [c.id for c in claims]
    assert set(df["verdict"]) <= set(VERDICTS)
    # the plant ran for main/nominal: its stability claims have values
    assert df.set_index("id").loc["vss_mean_S0", "verdict"] != "not available"
    # every claim says where the paper states it
    assert all(c.section.startswith(("§V", "conclusion")) for c in claims)


def test_comm_only_store(comm_store_dir, tmp_path, no_simulator):
    root = tmp_path / "store"
    shutil.copytree(comm_store_dir, root)
    build_report(root)
    text = (root / "report.html").read_text()
    assert "not available: comm-only run" in text
    for name in ("force_imb", "imb_boxplot", "stability", "payload_path"):
        assert not (root / "report" / "figures" / f"{name}.png").exists()
        assert f'id="fig-{name}"><figcaption>' in text  # said, not drawn
    for name in ("ts_time", "delay", "comm_cost_time", "fairness", "harsh", "sensitivity"):
        png_size(root / "report" / "figures" / f"{name}.png")
    df = pd.read_csv(root / "report" / "tables" / "claims.csv").set_index("id")
    assert df.loc["vss_mean_S0", "verdict"] == "not available"
    assert "comm-only" in df.loc["vss_mean_S0", "reason"]


def test_a_store_without_summary_is_refused_in_one_line(store_dir, tmp_path, capsys):
    root = tmp_path / "store"
    shutil.copytree(store_dir, root)
    (root / "summary.parquet").unlink()
    with pytest.raises(ConfigError, match="no summary.parquet"):
        build_report(root)
    assert not (root / "report.html").exists() and not (root / "report").exists()
    assert main(["report", str(root)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no summary.parquet" in err[0]
    assert main(["report", str(tmp_path / "nothing")]) == 2
