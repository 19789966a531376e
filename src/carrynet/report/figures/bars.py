"""Bar figures of per-scenario summary statistics with their 95 % intervals: C_comm breakdown,
leader transmissions, airtime fairness, J_combined and loss, nominal vs harsh, stability."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import (
    COMM_ONLY,
    Interval,
    NotAvailable,
    bar_ci,
    legend_below,
    main_nominal,
    need,
    new_figure,
    require_plant,
    scenarios,
    stat,
    value_label,
    yerr,
)
from carrynet.report.figures.paper import mark_paper, paper_points
from carrynet.report.numbers import V_UNIT
from carrynet.store.reader import StoreReader
from carrynet.store.stats import mean_ci

PROFILES = ("nominal", "harsh")


def _bars(
    ax,
    store: StoreReader,
    metric: str,
    names: list[str],
    experiment: str = "main",
    profile: str = "nominal",
    scale: float = 1.0,
    annotate: str = "{:.3f}",
) -> int:
    """One bar per scenario with its 95 % interval; returns how many bars had data."""
    n = 0
    for x, sc in enumerate(names):
        m, lo, hi = stat(store, metric, experiment, scenario=sc, profile=profile)
        if not math.isfinite(m):
            continue
        iv = (m * scale, lo * scale, hi * scale)
        bar_ci(ax, x, iv, annotate, capsize=3, dy=6, fontsize=7, **style.bar_kw(sc))
        n += 1
    ax.set_xticks(range(len(names)), names)
    ax.set_xlabel("scenario")
    return n


def _grouped(
    ax,
    groups: list[str],
    series: list[tuple[str, list[Interval], dict]],
    annotate: str = "{:.3f}",
) -> None:
    """Grouped bars: ``series`` = (label, [(mean, lo, hi) per group], bar kwargs)."""
    k = len(series)
    width = 0.8 / max(k, 1)
    for j, (label, vals, kw) in enumerate(series):
        xs = np.arange(len(groups)) + (j - (k - 1) / 2) * width
        for x, iv in zip(xs, vals, strict=True):
            if not math.isfinite(iv[0]):
                continue
            bar_ci(ax, x, iv, annotate, capsize=2, dy=5, fontsize=6, width=width, **kw)
        ax.bar(np.nan, np.nan, label=label, **kw)  # legend entry even if all nan
    ax.set_xticks(range(len(groups)), groups)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.12 * (hi - lo))  # headroom for the value labels


def _by_profile(
    store: StoreReader, metric: str, scs: list[str], scale: float = 1.0
) -> list[tuple[str, list[Interval], dict]]:
    """``_grouped`` series of ``metric`` (times ``scale``) per scenario, one per profile."""
    series = []
    for prof in PROFILES:
        vals = [
            tuple(v * scale for v in stat(store, metric, "main", scenario=s, profile=prof))
            for s in scs
        ]
        kw = {
            "color": "0.25" if prof == "nominal" else "#D55E00",
            "hatch": style.PROFILE_HATCH[prof],
            "edgecolor": "white",
        }
        series.append((prof, vals, kw))
    return series


def _nominal(store: StoreReader, metric: str, scenario: str) -> Interval:
    return stat(store, metric, "main", scenario=scenario, profile="nominal")


def _derived(store: StoreReader, experiment: str, profile: str, scenario: str, fn) -> Interval:
    """Mean and 95 % t-interval over seeds of a per-run quantity that is not a stored metric:
    ``fn(runs rows) -> Series`` (e.g. packets lost = attempted - delivered)."""
    df = store.select(experiment, profile=profile, scenario=scenario)
    if df.empty:
        return math.nan, math.nan, math.nan
    ci = mean_ci(fn(df).to_numpy(dtype=np.float64))
    return ci.mean, ci.lo, ci.hi


def fig_ccomm_breakdown(store: StoreReader) -> Figure:
    """The communication cost of each scenario split into its loss and delay parts (means over
    seeds; the error bar is the 95 % interval of the total), with the paper's totals as
    stars."""
    scs = scenarios(main_nominal(store))
    fig, (ax,) = new_figure()
    for x, sc in enumerate(scs):
        cl = _nominal(store, "C_loss", sc)
        cd = _nominal(store, "C_delay", sc)
        cc = _nominal(store, "C_comm", sc)
        s = style.scenario_style(sc)
        ax.bar(
            x,
            cl[0],
            color=s.color,
            edgecolor="white",
            hatch=s.hatch,
            label="$C_{loss}$ (solid)" if x == 0 else None,
        )
        ax.bar(
            x,
            cd[0],
            bottom=cl[0],
            color=s.color,
            alpha=0.45,
            edgecolor="white",
            hatch="..",
            label="$C_{delay}$ (light, dotted)" if x == 0 else None,
        )
        ax.errorbar(x, cc[0], yerr=yerr(*cc), color="0.15", capsize=3, lw=1)
        value_label(ax, x, f"{cc[0]:.3f}", 7)
    _mark_scenarios(ax, "C_comm", scs)
    ax.set_xticks(range(len(scs)), scs)
    ax.set_xlabel("scenario")
    ax.set_ylabel("communication cost (-)")
    ax.set_title(r"$C_{comm} = C_{loss} + C_{delay}$ (error bar: 95 % CI of $C_{comm}$)")
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.12 * (hi - lo))  # headroom for the value labels
    legend_below(fig, ax)
    return fig


def fig_tx(store: StoreReader) -> Figure:
    """The leader's packets per run, attempted and lost, for each scenario (mean over seeds,
    95 % interval)."""
    scs = scenarios(main_nominal(store))
    att = [_nominal(store, "packets_attempted", s) for s in scs]
    lost = [
        _derived(
            store, "main", "nominal", s, lambda d: d["packets_attempted"] - d["packets_delivered"]
        )
        for s in scs
    ]
    fig, (ax,) = new_figure()
    _grouped(
        ax,
        scs,
        [
            ("attempted", att, {"color": "0.35", "edgecolor": "white"}),
            (
                "lost (erased + late + dropped)",
                lost,
                {"color": "#D55E00", "hatch": "//", "edgecolor": "white"},
            ),
        ],
        annotate="{:.0f}",
    )
    ax.set_xlabel("scenario")
    ax.set_ylabel("leader packets per run (count)")
    ax.set_title("Leader transmissions (mean over seeds, 95 % CI)")
    ax.legend(loc="upper right")
    return fig


def fig_fairness(store: StoreReader) -> Figure:
    """How evenly the robots share the airtime: Jain's index, the Gini coefficient and the
    coefficient of variation per scenario (mean over seeds, 95 % interval; stars: the
    paper)."""
    scs = scenarios(main_nominal(store))
    fig, (ax,) = new_figure()
    mets = [("jain", "Jain $\\mathcal{J}$"), ("gini", "Gini $G$"), ("cov", "CoV")]
    series = []
    for sc in scs:
        vals = [_nominal(store, m, sc) for m, _ in mets]
        series.append((sc, vals, style.bar_kw(sc)))
    _grouped(ax, [lab for _, lab in mets], series, annotate="{:.2f}")
    width = 0.8 / max(len(scs), 1)  # the bar positions of _grouped
    marks = []
    for j, sc in enumerate(scs):
        for g, (m, _) in enumerate(mets):
            pts = paper_points(experiment="main", metric=m, x="scenario", scenario=sc,
                               profile="nominal", n_robots=4)  # fmt: skip
            x = g + (j - (len(scs) - 1) / 2) * width
            marks += [(x, y, h) for _, y, h in pts]
    mark_paper(ax, marks)
    ax.set_xlabel("airtime fairness metric")
    ax.set_ylabel("value (-)")
    ax.set_title("Airtime fairness (main, nominal)")
    legend_below(fig, ax)
    return fig


def _mark_scenarios(ax, metric: str, scs: list[str], scale: float = 1.0,
                    profile: str = "nominal") -> None:  # fmt: skip
    """The paper's value of ``metric`` over each scenario's bar (main, ``profile``)."""
    marks = []
    for x, sc in enumerate(scs):
        pts = paper_points(experiment="main", metric=metric, x="scenario", scale=scale,
                           scenario=sc, profile=profile, n_robots=4)  # fmt: skip
        marks += [(x, y, h) for _, y, h in pts]
    mark_paper(ax, marks)


def fig_overall(store: StoreReader) -> Figure:
    """The combined objective and the leader's packet loss of each scenario (mean over seeds,
    95 % interval), with the paper's values as stars."""
    scs = scenarios(main_nominal(store))
    fig, (a1, a2) = new_figure(style.WIDE_IN, ncols=2)
    _bars(a1, store, "J_combined", scs)
    _mark_scenarios(a1, "J_combined", scs)
    a1.set_ylabel(r"$J_{combined} = J_D + J_{rate} + C_{comm}$ (-)")
    a1.set_title("Combined objective")
    _bars(a2, store, "loss_rate", scs, scale=100, annotate="{:.1f}")
    _mark_scenarios(a2, "loss_rate", scs, scale=100)
    a2.set_ylabel("packet loss rate (%)")
    a2.set_title("Leader packet loss")
    legend_below(fig, a1)
    return fig


def fig_harsh(store: StoreReader) -> Figure:
    """Packet loss and the combined objective on the nominal and the harsh channel, per
    scenario (mean over seeds, 95 % interval)."""
    scs = scenarios(need(store.select("main"), "main"))
    fig, (a1, a2) = new_figure(style.WIDE_IN, ncols=2)
    for ax, metric, scale, lab in (
        (a1, "loss_rate", 100, "packet loss rate (%)"),
        (a2, "J_combined", 1, "$J_{combined}$ (-)"),
    ):
        series = _by_profile(store, metric, scs, scale)
        _grouped(ax, scs, series, annotate="{:.1f}" if scale == 100 else "{:.3f}")
        ax.set_xlabel("scenario")
        ax.set_ylabel(lab)
    legend_below(fig, a1)
    a1.set_title("Packet loss: nominal vs harsh")
    a2.set_title("Combined objective: nominal vs harsh")
    return fig


def fig_stability(store: StoreReader) -> Figure:
    """The steady formation error V_ss (mean and maximum) per scenario on the nominal and the
    harsh channel, on a log axis: carrynet's means with their 95 % intervals against the
    paper's values (stars), the gap between them written on the figure."""
    require_plant(store)
    scs = scenarios(need(store.select("main"), "main"))
    fig, (a1, a2) = new_figure(style.WIDE_IN, ncols=2)
    any_data = False
    for ax, metric, lab in ((a1, "V_ss_mean", r"$V_{ss,mean}$"), (a2, "V_ss_max", r"$V_{ss,max}$")):
        series = _by_profile(store, metric, scs)
        any_data |= any(math.isfinite(v[0]) and v[0] > 0 for _, vals, _ in series for v in vals)
        _grouped(ax, scs, series, annotate="{:.2g}")
        ax.set_yscale("log")
        k = len(PROFILES)
        width = 0.8 / k
        marks = []
        for j, prof in enumerate(PROFILES):
            for x, sc in enumerate(scs):
                pts = paper_points(experiment="main", metric=metric, x="scenario", scenario=sc,
                                   profile=prof, n_robots=4)  # fmt: skip
                marks += [(x + (j - (k - 1) / 2) * width, y, h) for _, y, h in pts]
        mark_paper(ax, marks)
        _gap_note(ax, series, marks)
        ax.set_xlabel("scenario")
        ax.set_ylabel(f"{lab} ({V_UNIT}), log scale")
        ax.set_title(f"Steady formation error {lab}")
    legend_below(fig, a1)
    if not any_data:
        raise NotAvailable(COMM_ONLY)
    return fig


def _gap_note(ax, series, marks) -> None:
    """Write the ratio of the paper's values to carrynet's (geometric means) on ``ax``."""
    ours = [v[0] for _, vals, _ in series for v in vals if math.isfinite(v[0]) and v[0] > 0]
    theirs = [y for _, y, _ in marks if y > 0]
    if not ours or not theirs:
        return
    ratio = math.exp(np.mean(np.log(theirs)) - np.mean(np.log(ours)))
    lo = min(min(ours), min(theirs))
    hi = max(max(ours), max(theirs))
    ax.set_ylim(lo / 4, hi * 4)
    ax.text(0.02, 0.5, f"the paper's values are {ratio:,.0f}× carrynet's\n(geometric means)",
            transform=ax.transAxes, fontsize=7, va="center",
            bbox={"fc": "white", "ec": "0.7", "boxstyle": "round"})  # fmt: skip
