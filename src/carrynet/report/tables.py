"""The report's tables as DataFrames, written as Markdown and CSV.

Scenario definitions, the parameters actually used (from the stored configuration of one run
per scenario), the main results, scalability (S2 random vs S2-RR round-robin at N = 4, 8, 12)
and the paper's claims against carrynet.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet.report import numbers, page, style
from carrynet.report.claims import claims_table, load_causes, load_claims
from carrynet.report.page import md_code, md_text  # noqa: F401  (re-exported)
from carrynet.store.files import atomic_write_text
from carrynet.store.reader import StoreReader, config_get
from carrynet.store.tables import flatten_config

SCALABILITY_METRICS = (
    ("loss_rate", "packet loss rate (%)", 100.0),
    ("jain", "Jain index (-)", 1.0),
    ("gini", "Gini coefficient (-)", 1.0),
    ("V_ss_mean", "V_ss,mean (formation-error energy)", 1.0),
)
SCALABILITY_PAPER = {
    "loss_rate": ("13.3", "20.6", "31.7"),
    "jain": ("0.91", "0.85", "0.46"),
    "gini": ("0.16", "0.18", "0.48"),
    "V_ss_mean": ("0.063", "0.050", "0.155"),
}
MAIN_METRICS = (
    "packets_attempted",
    "loss_rate",
    "mean_delay_s",
    "mean_ts_s",
    "J_D",
    "J_rate",
    "C_comm",
    "J_combined",
    "jain",
    "gini",
    "cov",
    "leader_stints",
    "V_ss_mean",
    "V_ss_max",
)


def fmt_ci(m: float, lo: float, hi: float, digits: int = 3) -> str:
    """``mean ± half-width`` (:func:`carrynet.report.numbers.fmt_ci`); '-' when absent."""
    return numbers.fmt_ci(m, lo, hi, digits)


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (:func:`carrynet.report.page.to_markdown`)."""
    return page.to_markdown(df)


def _flatten(cfg: dict[str, Any]) -> dict[str, Any]:
    """Dotted configuration keys -> values; a list of tables (the channel phases) becomes one
    entry per item, ``key[i]`` = ``"field=value, ..."``."""
    out: dict[str, Any] = {}
    for k, v in flatten_config(cfg, keep_lists=True).items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, item in enumerate(v):
                out[f"{k}[{i}]"] = ", ".join(f"{a}={b}" for a, b in item.items())
        else:
            out[k] = v
    return out


def _configs(store: StoreReader) -> dict[str, dict[str, Any]]:
    df = store.select("main", profile="nominal")
    out = {}
    for sc in style.order_scenarios(df["scenario"].unique()):
        cfg = store.any_config("main", profile="nominal", scenario=sc)
        if cfg is not None:
            out[sc] = cfg
    return out


def _sampling(cfg: dict[str, Any]) -> str:
    policy = config_get(cfg, "policy", "sampling") or ""
    if policy == "fixed":
        return f"fixed T_s = {config_get(cfg, 't_fixed_s')} s"
    return f"{policy} in [{config_get(cfg, 't_min_s')}, {config_get(cfg, 't_max_s')}] s"


def _leadership(cfg: dict[str, Any]) -> str:
    policy = config_get(cfg, "policy", "leadership")
    if policy == "static":
        return f"static (robot {int(config_get(cfg, 'static_leader') or 0)})"
    return f"{policy} every {config_get(cfg, 't_rot_s')} s"


def scenario_table(store: StoreReader) -> pd.DataFrame:
    """What each scenario is, from its stored configuration and the manifest's description."""
    described = store.manifest.get("scenarios") or {}
    rows = []
    for sc, cfg in _configs(store).items():
        mac = config_get(cfg, "mac")
        if mac is None:  # the MAC as a table: its name
            mac = config_get(cfg, "name", "mac")
        rows.append(
            {
                "scenario": sc,
                "MAC": mac or "",
                "sampling": _sampling(cfg),
                "leadership": _leadership(cfg),
                "description": described.get(sc, ""),
            }
        )
    return pd.DataFrame(rows)


#: a field that a scenario's configuration does not have (its part takes no such parameter)
ABSENT = "—"


def parameters_table(store: StoreReader) -> pd.DataFrame:
    """Every configuration field, one column per scenario (main, nominal, first run); ``differs``
    when two scenarios set it to different values (a field one scenario lacks, shown as —, is
    not a difference)."""
    cfgs = {sc: _flatten(c) for sc, c in _configs(store).items()}
    keys: list[str] = []
    for c in cfgs.values():
        keys += [k for k in c if k not in keys and k != "seed"]
    rows = []
    for k in keys:
        vals = [cfgs[sc].get(k, ABSENT) for sc in cfgs]
        row = {"parameter": k, **{sc: v for sc, v in zip(cfgs, vals, strict=True)}}
        present = {str(v) for v in vals if v is not ABSENT}
        row["differs"] = "yes" if len(present) > 1 else ""
        rows.append(row)
    return pd.DataFrame(rows)


def paper_value(metric: str, scenario: str, profile: str, experiment: str = "main") -> str:
    """The paper's printed value of ``metric`` in a cell, in the metric's display unit
    (:mod:`carrynet.report.numbers`; as printed when the units agree), or "" when the paper
    prints none."""
    for c in load_claims():
        if (c.kind, c.metric, c.experiment, c.scenario, c.profile) == (
            "value",
            metric,
            experiment,
            scenario,
            profile,
        ) and c.n_robots == 4:
            k = numbers.info(metric).scale
            return c.paper if c.scale == k else numbers.fmt_num(float(c.paper) / c.scale * k)
    return ""


def main_table(store: StoreReader, profile: str = "nominal") -> pd.DataFrame:
    """One row per main metric (its unit), one column per scenario: the mean ± 95 % CI over
    seeds; under it the paired difference against S0 (same seeds) ± its 95 % CI and the paper's
    value where it prints one."""
    s = store.summary
    sub = s[(s["experiment"] == "main") & (s["profile"] == profile)]
    rows = []
    for m in MAIN_METRICS:
        r = sub[(sub["metric"] == m) & (sub["n"] > 0)]
        if r.empty:
            continue
        inf = numbers.info(m)
        row = {"metric (unit)": inf.heading}
        for sc in style.order_scenarios(r["scenario"].unique()):
            x = r[r["scenario"] == sc].iloc[0]
            lines = [numbers.fmt_ci(*numbers.scaled(m, *(float(x[k]) for k in _MCI)))]
            if sc != "S0" and int(x["diff_n"]) > 0:
                lines.append(f"Δ vs S0 {numbers.diff_text(m, x)}")
            p = paper_value(m, sc, profile)
            if p:
                lines.append(f"paper {p}")
            row[sc] = "\n".join(lines)
        rows.append(row)
    return pd.DataFrame(rows)


_MCI = ("mean", "ci95_lo", "ci95_hi")


def scalability_table(store: StoreReader) -> pd.DataFrame:
    """Loss, Jain, Gini, V_ss,mean at N = 4, 8, 12 for S2 (random) and S2-RR (round-robin),
    with the paper's S2 values."""
    s = store.summary
    sub = s[s["experiment"] == "scalability"]
    rows = []
    for m, label, scale in SCALABILITY_METRICS:
        for sc in ("paper S2", "S2", "S2-RR"):
            row: dict[str, Any] = {"metric": label, "scenario": sc}
            for k, n in enumerate((4, 8, 12)):
                if sc == "paper S2":
                    row[f"N={n}"] = SCALABILITY_PAPER[m][k]
                    continue
                r = sub[(sub["metric"] == m) & (sub["scenario"] == sc) & (sub["n_robots"] == n)]
                if r.empty:
                    row[f"N={n}"] = (
                        "not available: comm-only run"
                        if m == "V_ss_mean" and not sub.empty
                        else "-"
                    )
                else:
                    x = r.iloc[0]
                    row[f"N={n}"] = fmt_ci(
                        float(x["mean"]) * scale,
                        float(x["ci95_lo"]) * scale,
                        float(x["ci95_hi"]) * scale,
                    )
                    if row[f"N={n}"] == "-" and m == "V_ss_mean":
                        row[f"N={n}"] = "not available: comm-only run"
            rows.append(row)
    return pd.DataFrame(rows)


def short_reason(reason: str, cause: str) -> str:
    """``reason`` with a shared cause's text replaced by the cause's title in brackets (the
    report explains each cause once)."""
    c = load_causes().get(cause) if cause else None
    if c is None:
        return reason
    return reason.replace(c.text, f"[{c.title}]").replace(
        c.text.removeprefix("known: "), f"[{c.title}]"
    )


def claims_frame(
    store: StoreReader, full: bool = True, table: pd.DataFrame | None = None
) -> pd.DataFrame:
    """The claims table, formatted for reading; ``full=False`` names a shared cause by its
    title instead of repeating its text; ``table``: :func:`claims_table` already computed."""
    df = claims_table(store) if table is None else table
    out = df[["id", "section", "claim", "paper", "unit"]].copy()
    out["carrynet [95% CI]"] = [
        numbers.fmt_ci(m, lo, hi)
        for m, lo, hi in zip(df["carrynet"], df["ci95_lo"], df["ci95_hi"], strict=True)
    ]
    out["one seed [95% PI]"] = [
        "" if not math.isfinite(lo) else f"[{numbers.fmt_num(lo)}, {numbers.fmt_num(hi)}]"
        for lo, hi in zip(df["pi95_lo"], df["pi95_hi"], strict=True)
    ]
    out["seeds"] = df["n_seeds"]
    out["verdict"] = df["verdict"]
    out["reason"] = (
        df["reason"]
        if full
        else [short_reason(r, c) for r, c in zip(df["reason"], df["cause"], strict=True)]
    )
    return out


MAIN_TITLE = (
    "Main results, {profile} channel: mean ± 95 % CI over seeds; Δ: paired difference against "
    "S0 on the same seeds ± 95 % CI"
)
TABLES = (
    ("scenarios", "Scenario definitions", scenario_table),
    (
        "parameters",
        "Parameters actually used (stored configuration, main nominal, first run of each scenario)",
        parameters_table,
    ),
    ("main_nominal", MAIN_TITLE.format(profile="nominal"), main_table),
    ("main_harsh", MAIN_TITLE.format(profile="harsh"), lambda st: main_table(st, "harsh")),
    ("scalability", "Scalability: S2 (random rotation) and S2-RR (round-robin)", scalability_table),
    ("claims", "The paper's claims against carrynet", claims_frame),
)


def write(df: pd.DataFrame, out_dir: Path, name: str) -> tuple[Path, Path]:
    """Write ``name.md`` and ``name.csv``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md, csv = out_dir / f"{name}.md", out_dir / f"{name}.csv"
    atomic_write_text(md, to_markdown(df))
    atomic_write_text(csv, df.to_csv(index=False))
    return md, csv
