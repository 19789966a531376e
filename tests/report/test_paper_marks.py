"""The paper's printed values on carrynet's figures: read from the claims, drawn as markers
labelled "paper (one run)"."""

from __future__ import annotations

import pytest

from carrynet.report.figures import fig_fairness, fig_scalability, fig_sensitivity
from carrynet.report.figures.paper import PAPER_LABEL, paper_points
from carrynet.store.reader import StoreReader


def test_points_come_from_the_claims():
    # scal_loss_N4/N8/N12 print 13.3, 20.6, 31.7 % (scale 100): in % on the figure
    got = paper_points(experiment="scalability", metric="loss_rate", x="n_robots", scale=100,
                       scenario="S2")  # fmt: skip
    assert got == [(4, pytest.approx(13.3), 0.0), (8, pytest.approx(20.6), 0.0),
                   (12, pytest.approx(31.7), 0.0)]  # fmt: skip
    # as a fraction (scale 1): 0.133 ...
    frac = paper_points(experiment="scalability", metric="loss_rate", x="n_robots", scenario="S2")
    assert frac[0][1] == pytest.approx(0.133)
    # the range claim "J_combined 0.158 to 0.163" at T_rot = 5: middle 0.1605, half 0.0025
    rng = paper_points(experiment="sens_t_rot", metric="J_combined", x="param_value")
    assert rng[0] == (5.0, pytest.approx(0.1605), pytest.approx(0.0025))
    assert paper_points(experiment="main", metric="cov", x="scenario") == []  # none printed


def _paper_lines(fig):
    """(axis index, x, y) of every marker labelled as the paper's."""
    out = []
    for k, ax in enumerate(fig.axes):
        for c in ax.containers:
            if PAPER_LABEL in str(c.get_label()):
                x, y = c.lines[0].get_data()
                out.append((k, list(x), list(y)))
    return out


def test_scalability_figure_marks_the_paper(comm_store_dir):
    fig = fig_scalability(StoreReader(comm_store_dir))
    marks = {k: (x, y) for k, x, y in _paper_lines(fig)}
    # panel 0 loss (%), 1 Jain, 2 Gini, 3 V_ss (no carrynet data comm-only; the paper's still)
    assert marks[0][0] == [4, 8, 12] and marks[0][1] == pytest.approx([13.3, 20.6, 31.7])
    assert marks[1][1] == pytest.approx([0.91, 0.85, 0.46])
    assert marks[2][1] == pytest.approx([0.16, 0.18, 0.48])
    assert marks[3][1] == pytest.approx([0.063, 0.050, 0.155])


def test_sensitivity_and_fairness_figures_mark_the_paper(comm_store_dir):
    store = StoreReader(comm_store_dir)
    sens = _paper_lines(fig_sensitivity(store))
    ys = sorted(round(v, 4) for _, _, y in sens for v in y)
    # 4 + 4 + 4 + 4 J_combined values (T_rot as the range middle 0.1605) and 4 Jain values
    assert len(ys) == 20 and 0.51 in ys and 0.184 in ys and 0.1605 in ys
    fair = _paper_lines(fig_fairness(store))
    # Jain and Gini of the four scenarios: 8 markers, S2's 0.91 and 0.16 among them
    assert len(fair) == 1 and len(fair[0][2]) == 8
    assert sorted(fair[0][2]) == pytest.approx([0.16, 0.25, 0.25, 0.25, 0.75, 0.75, 0.75, 0.91])


def _data_lines(fig):
    """(axis index, label, x, y) of every carrynet series (error bars not labelled as the
    paper's)."""
    out = []
    for k, ax in enumerate(fig.axes):
        for c in ax.containers:
            lab = str(c.get_label())
            if PAPER_LABEL in lab or not hasattr(c, "lines") or c.lines[0] is None:
                continue
            x, y = c.lines[0].get_data()
            out.append((k, lab, list(x), list(y)))
    return out


def test_each_scalability_panel_plots_its_own_metric(comm_store_dir):
    # panel 0 loss (%), 1 Jain, 2 Gini, 3 V_ss: the carrynet points are the summary's means
    # of that panel's metric (a figure that plots loss_rate in every panel fails here)
    store = StoreReader(comm_store_dir)
    s = store.summary
    lines = _data_lines(fig_scalability(store))
    panels = {k for k, *_ in lines}
    assert panels == {0, 1, 2}  # comm-only: no V_ss points, only the paper's stars
    for k, metric, scale in ((0, "loss_rate", 100.0), (1, "jain", 1.0), (2, "gini", 1.0)):
        for _, sc, x, y in (ln for ln in lines if ln[0] == k):
            r = s[(s["experiment"] == "scalability") & (s["metric"] == metric)
                  & (s["scenario"] == sc)].sort_values("n_robots")  # fmt: skip
            assert x == [4, 8, 12]
            assert y == pytest.approx(list(r["mean"] * scale)), (k, sc)


def test_bar_figures_mark_the_paper(store_dir):
    from carrynet.report.figures import fig_ccomm_breakdown, fig_overall, fig_stability

    store = StoreReader(store_dir)
    ov = _paper_lines(fig_overall(store))
    # J_combined 0.165 0.163 0.158 0.170 (S0 S1 S2 Baseline); loss 17.1 11.1 13.3 19.5 %
    assert {k for k, _, _ in ov} == {0, 1}
    by = {k: y for k, _, y in ov}
    assert by[0] == pytest.approx([0.165, 0.163, 0.158, 0.170])
    assert by[1] == pytest.approx([17.1, 11.1, 13.3, 19.5])
    cc = _paper_lines(fig_ccomm_breakdown(store))
    assert cc[0][2] == pytest.approx([0.035, 0.025, 0.029, 0.038])
    st = fig_stability(store)
    assert st.axes[0].get_yscale() == "log"
    vss = _paper_lines(st)
    assert 0.063 in [round(v, 3) for _, _, y in vss for v in y]
    assert "m², velocity term × 1 s²" in st.axes[0].get_ylabel()


def test_fairness_value_labels_sit_apart_from_the_stars(comm_store_dir):
    # value labels at the base of the bars; the paper's stars at their values (>= 0.16)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = fig_fairness(StoreReader(comm_store_dir))
    ax = fig.axes[0]
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    labels = [t for t in ax.texts if t.get_text().replace(".", "").isdigit()]
    assert labels
    ((_, _, ys),) = _paper_lines(fig)
    y_top = ax.transData.transform((0, min(ys)))[1]
    for t in labels:
        box = t.get_window_extent(canvas.get_renderer())
        assert box.y1 < y_top, t.get_text()
