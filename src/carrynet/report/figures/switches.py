"""The force imbalance around a change of direction: the 0.6 s after each switch, aligned on
the switch and zoomed (full 10 ms traces), and the distribution over every switch of every
seed of the imbalance integrated over the 0.5 s after it (0.1 s series). Over the whole
mission J_imb is a row of identical spikes, one per segment; around a switch the scenarios
differ by when the followers receive the new command."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import (
    COMM_ONLY,
    NotAvailable,
    legend_below,
    main_nominal,
    new_figure,
    require_plant,
    run_ids,
    scenarios,
)
from carrynet.store.reader import StoreReader, config_get

#: the zoomed window around a switch (s) and the integration window after it (s)
ZOOM_S = (-0.05, 0.6)
AREA_S = 0.5


def _switch_times(cfg: dict) -> np.ndarray:
    seg = float(config_get(cfg, "segment_s") or 10.0)
    n = int(config_get(cfg, "n_segments") or 20)
    return seg * np.arange(1, n)


def _aligned(store: StoreReader, rid: str, dt_s: float) -> np.ndarray | None:
    """J_imb of one run's full trace on the grid ``ZOOM_S`` (step ``dt_s``) around each switch:
    shape ``(switches, points)``; None without a trace."""
    tr = store.trace(rid, ["time_s", "J_imb_n2"])
    cfg = store.config(rid) or {}
    if tr is None or "J_imb_n2" not in tr:
        return None
    t, v = tr["time_s"].to_numpy(), tr["J_imb_n2"].to_numpy(dtype=np.float64)
    grid = np.arange(ZOOM_S[0], ZOOM_S[1] + 1e-9, dt_s)
    rows = [np.interp(ts + grid, t, v, left=np.nan, right=np.nan) for ts in _switch_times(cfg)
            if ts + ZOOM_S[1] <= t[-1]]  # fmt: skip
    return np.vstack(rows) if rows else None


def _areas(store: StoreReader, rid: str) -> list[float]:
    """J_imb integrated over the ``AREA_S`` after each switch (N² s), from the 0.1 s series."""
    se = store.series(rid)
    cfg = store.config(rid) or {}
    if se is None or "J_imb_n2" not in se:
        return []
    t, v = se["time_s"].to_numpy(), se["J_imb_n2"].to_numpy(dtype=np.float64)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.1
    out = []
    for ts in _switch_times(cfg):
        m = (t >= ts) & (t < ts + AREA_S - 1e-9)
        if m.any():
            out.append(float(np.nansum(v[m]) * dt))
    return out


def fig_jimb(store: StoreReader) -> Figure:
    """The force imbalance J_imb around a change of direction: left, the median over every
    switch of the runs with a full trace (band: the central half), zoomed on the 0.6 s after
    the switch; right, J_imb integrated over the 0.5 s after each switch, every switch of
    every seed."""
    require_plant(store)
    df = main_nominal(store)
    fig, (a1, a2) = new_figure(style.WIDE_IN, ncols=2)
    dt = 0.005
    grid = np.arange(ZOOM_S[0], ZOOM_S[1] + 1e-9, dt)
    areas, names = [], []
    for sc in scenarios(df):
        ids = [str(r) for r in run_ids(df, sc)]
        al = [a for a in (_aligned(store, r, dt) for r in ids) if a is not None]
        if al:
            x = np.vstack(al)
            with np.errstate(all="ignore"):
                q25, med, q75 = np.nanpercentile(x, [25, 50, 75], axis=0)
            kw = style.line_kw(sc)
            a1.plot(grid * 1e3, med, **kw)
            a1.fill_between(grid * 1e3, q25, q75, color=kw["color"], alpha=0.15, lw=0)
        vals = [v for r in ids for v in _areas(store, r)]
        if vals:
            areas.append(vals)
            names.append(sc)
    if not a1.lines and not areas:
        raise NotAvailable(COMM_ONLY)
    a1.set_yscale("symlog", linthresh=1e-2)
    a1.set_ylim(bottom=0.0)
    a1.axvline(0.0, color="0.5", lw=0.8, ls=":")
    a1.set_xlabel("time since the change of direction (ms)")
    a1.set_ylabel(r"force imbalance $J_{imb}$ (N$^2$), symlog")
    a1.set_title("Around a switch: median over switches (band: 25-75 %)")
    if areas:
        bp = a2.boxplot(areas, patch_artist=True, widths=0.6, showfliers=False)
        for patch, sc in zip(bp["boxes"], names, strict=True):
            s = style.scenario_style(sc)
            patch.set(facecolor=s.color, alpha=0.6, hatch=s.hatch, edgecolor="0.2")
        rng = np.random.default_rng(0)  # jitter of the points only, fixed
        for k, vals in enumerate(areas, start=1):
            a2.plot(k + rng.uniform(-0.18, 0.18, len(vals)), vals, ".", ms=2.5, color="0.2",
                    alpha=0.5)  # fmt: skip
        a2.set_xticks(range(1, len(names) + 1), names)
        lo = min(np.percentile(v, 1) for v in areas)
        hi = max(np.percentile(v, 99) for v in areas)
        pad = 0.1 * (hi - lo) if hi > lo else 0.1 * abs(hi) + 1e-9
        a2.set_ylim(lo - pad, hi + pad)  # scaled to the data (1st to 99th percentile)
    a2.set_xlabel("scenario")
    a2.set_ylabel(r"$\int J_{imb}\,dt$ over 0.5 s after a switch (N$^2$ s)")
    a2.set_title("Per switch, all seeds (axis: 1st-99th percentile)")
    legend_below(fig, a1)
    return fig
