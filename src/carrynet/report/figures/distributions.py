"""Distribution figures, pooled over seeds: the normalised per-segment imbalance peaks (box
plots) and the delay of transmitted packets per channel phase (violins)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import (
    COMM_ONLY,
    NotAvailable,
    legend_below,
    main_nominal,
    new_figure,
    packet_logs,
    phase_spans,
    phases,
    require_plant,
    run_ids,
    scenarios,
)
from carrynet.store.reader import StoreReader, config_get


def fig_imb_box(store: StoreReader) -> Figure:
    """Each segment's imbalance peak divided by the run's mean peak, every segment of every
    seed (the axis spans the boxes; points beyond it are counted in the title)."""
    require_plant(store)
    df = main_nominal(store)
    data, names = [], []
    for sc in scenarios(df):
        vals: list[float] = []
        for rid in run_ids(df, sc):
            js = store.record(str(rid)) or {}
            vals += [
                v
                for v in js.get("summary", {}).get("J_imb_peaks_norm", []) or []
                if v is not None and math.isfinite(v)
            ]
        if vals:
            data.append(vals)
            names.append(sc)
    if not data:
        raise NotAvailable(COMM_ONLY)
    fig, (ax,) = new_figure()
    bp = ax.boxplot(data, patch_artist=True, widths=0.6, showfliers=False)
    ax.set_xticks(range(1, len(names) + 1), names)
    for patch, sc in zip(bp["boxes"], names, strict=True):
        s = style.scenario_style(sc)
        patch.set(facecolor=s.color, alpha=0.75, hatch=s.hatch, edgecolor="0.2")
    for med in bp["medians"]:
        med.set(color="white", linewidth=1.5)
    ax.axhline(1.0, color="0.5", lw=0.8, ls=":")
    # scaled to the data: the whiskers of every box, with a margin
    ends = [line.get_ydata() for line in bp["whiskers"]]
    lo, hi = min(float(np.min(e)) for e in ends), max(float(np.max(e)) for e in ends)
    pad = 0.15 * (hi - lo) if hi > lo else 0.01 * max(abs(hi), 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    y0, y1 = ax.get_ylim()
    rng = np.random.default_rng(0)  # jitter of the points only, fixed
    outside = 0
    for k, vals in enumerate(data, start=1):
        v = np.asarray(vals)
        inside = (v >= y0) & (v <= y1)
        outside += int((~inside).sum())
        ax.plot(k + rng.uniform(-0.2, 0.2, int(inside.sum())), v[inside], ".", ms=2,
                color="0.2", alpha=0.4)  # fmt: skip
    ax.set_xlabel("scenario")
    ax.set_ylabel(r"segment peak / mean peak $\tilde J_{imb}$ (-)")
    ax.set_title(f"Per-segment imbalance peaks, all seeds ({outside} points beyond the axis)")
    return fig


def _thin(v: np.ndarray, k: int = 2000) -> np.ndarray:
    """At most ``k`` evenly spaced quantiles of ``v`` (keeps the violin's shape, bounds the
    kernel-density cost)."""
    v = v[np.isfinite(v)]
    return v if v.size <= k else np.quantile(v, np.linspace(0.0, 1.0, k))


def fig_delay_phase(store: StoreReader) -> Figure:
    """Delay distribution of transmitted packets per channel phase (violins, all seeds)."""
    df = main_nominal(store)
    scs = scenarios(df, paper_only=True)
    phs, horizon = phases(store, df)
    spans = phase_spans(phs, horizon) or [(0.0, horizon, {"name": "all"})]
    fig, (ax,) = new_figure()
    k = len(scs)
    width = 0.8 / max(k, 1)
    any_data = False
    for j, sc in enumerate(scs):
        per_phase: list[list[np.ndarray]] = [[] for _ in spans]
        for pk, _ in packet_logs(store, run_ids(df, sc)):
            g = pk["gen_time_s"].to_numpy()
            d = pk["delay_s"].to_numpy(dtype=float)
            for p, (t0, t1, _) in enumerate(spans):
                sel = (g >= t0) & (g < t1) & np.isfinite(d)
                per_phase[p].append(d[sel])
        data = [_thin(np.concatenate(x) * 1e3) if x else np.array([]) for x in per_phase]
        pos = [p + (j - (k - 1) / 2) * width for p in range(len(spans))]
        keep = [(q, v) for q, v in zip(pos, data, strict=True) if v.size > 1]
        if not keep:
            continue
        any_data = True
        vp = ax.violinplot(
            [v for _, v in keep],
            positions=[q for q, _ in keep],
            widths=width,
            showmedians=True,
            showextrema=False,
        )
        s = style.scenario_style(sc)
        for body in vp["bodies"]:
            body.set(facecolor=s.color, edgecolor="0.2", alpha=0.7, hatch=s.hatch)
        vp["cmedians"].set_color("0.1")
        ax.bar(np.nan, np.nan, label=sc, **style.bar_kw(sc))
    if not any_data:
        raise NotAvailable("not available: no packet logs in the store")
    cfg = store.config(str(df["run_id"].iloc[0])) or {}
    dmax = config_get(cfg, "d_max_s")
    if dmax:
        ax.axhline(float(dmax) * 1e3, color="0.3", ls=":", lw=1, label="$D_{max}$")
    ax.set_xticks(
        range(len(spans)),
        [f"{ph.get('name') or 'phase'}\n[{t0:g}, {t1:g}) s" for t0, t1, ph in spans],
    )
    ax.set_xlabel("channel phase (by packet generation time)")
    ax.set_ylabel("end-to-end delay D (ms)")
    ax.set_title("Delay distribution per phase (all seeds)")
    legend_below(fig, ax)
    return fig
