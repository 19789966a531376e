"""Figures over mission time: T_s, D_hat and J_imb from the traces, C_comm per bin and the
cumulative airtime from the packet logs, and the payload path. A series is the mean over seeds
with its 95 % t-band; the congestion phase is shaded."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from carrynet.report import style
from carrynet.report.figures.common import (
    COMM_ONLY,
    NotAvailable,
    band,
    horizon_s,
    legend_below,
    main_nominal,
    new_figure,
    packet_logs,
    phase_spans,
    phases,
    quiet,
    require_plant,
    run_ids,
    scenarios,
)
from carrynet.store.reader import StoreReader, config_get


def _shade(ax, store: StoreReader, df: pd.DataFrame) -> None:
    """Shade the congestion phase(s): those with the highest extra loss, when phases differ."""
    phs, horizon = phases(store, df)
    if len(phs) < 2:
        return
    extra = [float(p.get("extra_loss", 0.0)) for p in phs]
    if max(extra) == min(extra):
        return
    first = True
    for t0, t1, ph in phase_spans(phs, horizon):
        if float(ph.get("extra_loss", 0.0)) == max(extra):
            ax.axvspan(t0, t1, label="congestion" if first else None, **style.PHASE_SHADE)
            first = False


def _run_series(store: StoreReader, rid: str, column: str, how: str):
    """``(t, v)`` of ``column`` of one run: its full trace where the store kept it, else its
    binned series (the bin means, or the bin maxima for ``how="max"``); None if neither."""
    tr = store.trace(rid, ["time_s", column])
    if tr is not None and column in tr:
        return tr["time_s"].to_numpy(), tr[column].to_numpy(dtype=np.float64)
    se = store.series(rid)
    name = f"{column}_max" if how == "max" else column
    if se is None or name not in se:
        return None
    return se["time_s"].to_numpy(), se[name].to_numpy(dtype=np.float64)


def _binned(store: StoreReader, ids, column: str, bin_s: float, how: str = "mean"):
    """Per-run series binned to ``bin_s``: ``(t_centre_s, values (runs, bins))``. Bins of the
    series are whole numbers of the stored samples, so a binned series (0.1 s) gives the same
    means and maxima as the full trace."""
    rows, t_ref = [], None
    for rid in ids:
        got = _run_series(store, str(rid), column, how)
        if got is None:
            continue
        t, v = got
        dt = float(t[1] - t[0]) if t.size > 1 else bin_s
        k = max(1, int(round(bin_s / dt)))
        n = (v.size // k) * k
        blk = v[:n].reshape(-1, k)
        with np.errstate(all="ignore"), quiet():
            agg = np.nanmax(blk, axis=1) if how == "max" else np.nanmean(blk, axis=1)
        rows.append(agg)
        if t_ref is None:  # bin centres, whichever the source
            t_ref = t[:n:k] + 0.5 * k * dt
    if not rows:
        return None, None
    m = min(r.size for r in rows)
    return t_ref[:m], np.vstack([r[:m] for r in rows])


def _plot_series(ax, t, values, name: str) -> None:
    mean, lo, hi = band(values)
    if np.nanmin(values) >= 0:  # a non-negative quantity: the band stops at zero
        lo = np.maximum(lo, 0.0)
    kw = style.line_kw(name)
    ax.plot(t, mean, **kw)
    if values.shape[0] > 1:
        ax.fill_between(t, lo, hi, color=kw["color"], alpha=0.18, lw=0)


def _finish(
    fig: Figure, ax, store: StoreReader, df: pd.DataFrame, labels: tuple[str, str, str], y0: bool
) -> Figure:
    """Shade the congestion phase, set ``labels`` (x, y, title), y from 0 if ``y0``, legend
    below."""
    _shade(ax, store, df)
    xlabel, ylabel, title = labels
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if y0:
        ax.set_ylim(bottom=0)
    legend_below(fig, ax)
    return fig


def _time_series(
    store: StoreReader,
    column: str,
    ylabel: str,
    title: str,
    bin_s: float = 0.2,
    how: str = "mean",
    scale: float = 1.0,
    plant: bool = False,
) -> Figure:
    df = main_nominal(store)
    fig, (ax,) = new_figure()
    plotted = 0
    for sc in scenarios(df, paper_only=True):
        t, v = _binned(store, run_ids(df, sc), column, bin_s, how)
        if t is None:
            continue
        _plot_series(ax, t, v * scale, sc)
        plotted += 1
    if not plotted:
        raise NotAvailable(COMM_ONLY if plant else f"not available: no '{column}' in traces")
    return _finish(fig, ax, store, df, ("time t (s)", ylabel, title), y0=how == "mean")


def fig_ts(store: StoreReader) -> Figure:
    """The sampling period T_s over the mission, mean over seeds with its 95 % band (shaded:
    the congestion phase)."""
    return _time_series(
        store, "ts_s", "sampling period $T_s$ (ms)", "Sampling period (main, nominal)", scale=1e3
    )


def fig_dhat(store: StoreReader) -> Figure:
    """The leader's delay estimate D̂ (an exponential moving average) over the mission, mean
    over seeds with its 95 % band."""
    return _time_series(
        store,
        "dhat_s",
        r"delay estimate $\hat D$ (ms)",
        "EWMA delay estimate (main, nominal)",
        scale=1e3,
    )


def _packet_bins(pk: pd.DataFrame, edges: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """alpha * lost fraction + beta * mean delay of the packets generated in each bin."""
    b = np.digitize(pk["gen_time_s"].to_numpy(), edges) - 1
    nb = edges.size - 1
    ok = (b >= 0) & (b < nb)
    status = pk["status"].astype(str).to_numpy()
    lost = (status != "delivered").astype(np.float64)
    d = pk["delay_s"].to_numpy(dtype=np.float64)
    tx = np.isfinite(d)
    n = np.bincount(b[ok], minlength=nb).astype(np.float64)
    nl = np.bincount(b[ok], weights=lost[ok], minlength=nb)
    ntx = np.bincount(b[ok & tx], minlength=nb).astype(np.float64)
    dsum = np.bincount(b[ok & tx], weights=d[ok & tx], minlength=nb)
    with np.errstate(all="ignore"):
        frac = np.where(n > 0, nl / n, np.nan)
        md = np.where(ntx > 0, dsum / ntx, 0.0)
    return alpha * frac + beta * md


def fig_ccomm_time(store: StoreReader, bin_s: float = 2.0) -> Figure:
    """The communication cost over the mission, per 2 s bin of packets generated (mean over
    seeds, 95 % band)."""
    df = main_nominal(store)
    fig, (ax,) = new_figure()
    plotted = 0
    for sc in scenarios(df, paper_only=True):
        rows = []
        for pk, cfg in packet_logs(store, run_ids(df, sc)):
            alpha = config_get(cfg, "alpha", "metrics")
            beta = config_get(cfg, "beta", "metrics")
            edges = np.arange(0.0, horizon_s(cfg) + 1e-9, bin_s)
            rows.append(
                _packet_bins(
                    pk,
                    edges,
                    float(0.15 if alpha is None else alpha),
                    float(0.15 if beta is None else beta),
                )
            )
        if rows:
            m = min(r.size for r in rows)
            _plot_series(ax, edges[:m] + bin_s / 2, np.vstack([r[:m] for r in rows]), sc)
            plotted += 1
    if not plotted:
        raise NotAvailable("not available: no packet logs in the store")
    labels = (
        "packet generation time (s)",
        f"$C_{{comm}}$ per {bin_s:g} s bin (-)",
        r"Communication cost over time: $\alpha$ loss fraction + $\beta$ mean delay",
    )
    return _finish(fig, ax, store, df, labels, y0=True)


def fig_airtime(store: StoreReader, bin_s: float = 1.0) -> Figure:
    """Cumulative airtime per robot over time, mean over seeds, one panel per scenario."""
    df = main_nominal(store)
    scs = scenarios(df)
    fig, axes = new_figure(style.WIDE_IN, ncols=len(scs), sharey=True)
    dashes = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
    for ax, sc in zip(axes, scs, strict=True):
        curves, n_rob, edges = [], 0, None
        for pk, cfg in packet_logs(store, run_ids(df, sc)):
            slot = float(config_get(cfg, "slot_s") or 0.004)
            n_rob = int(config_get(cfg, "n_robots") or pk["sender"].max() + 1)
            edges = np.arange(0.0, horizon_s(cfg) + 1e-9, bin_s)
            tx = pk[pk["status"].astype(str) != "dropped"]
            b = np.clip(np.digitize(tx["gen_time_s"].to_numpy(), edges) - 1, 0, edges.size - 2)
            snd = tx["sender"].to_numpy()
            per = np.zeros((n_rob, edges.size - 1))
            np.add.at(per, (snd, b), slot)
            curves.append(np.cumsum(per, axis=1))
        if not curves:
            continue
        arr = np.stack(curves)  # (runs, robots, bins)
        c = style.scenario_style(sc).color
        for i in range(n_rob):
            ax.plot(
                edges[1:],
                arr[:, i, :].mean(axis=0),
                color=c,
                ls=dashes[i % len(dashes)],
                label=f"robot {i}",
            )
        ax.set_title(sc)
        ax.set_xlabel("time t (s)")
    axes[0].set_ylabel("cumulative airtime (s)")
    axes[0].legend(fontsize=7)
    return fig


def fig_path(store: StoreReader) -> Figure:
    """Payload path in the plane (first seed of each scenario) with the robots' start."""
    require_plant(store)
    df = main_nominal(store)
    fig, (ax,) = new_figure((4.8, 4.4))
    plotted = 0
    for sc in scenarios(df):
        sub = df[df["scenario"] == sc].sort_values("seed")
        tr = store.trace(str(sub["run_id"].iloc[0]), ["payload_x_m", "payload_y_m"])
        if tr is None or "payload_x_m" not in tr:
            continue
        ax.plot(
            tr["payload_x_m"].to_numpy()[::10],
            tr["payload_y_m"].to_numpy()[::10],
            **style.line_kw(sc),
        )
        plotted += 1
    if not plotted:
        raise NotAvailable(COMM_ONLY)
    ax.plot([0], [0], "k+", ms=10, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("payload x (m)")
    ax.set_ylabel("payload y (m)")
    ax.set_title("Payload path (first seed)")
    ax.legend(fontsize=7)
    return fig
