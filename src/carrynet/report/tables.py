"""The report's tables as DataFrames, written as Markdown and CSV.

Scenario definitions, the parameters actually used (from the stored configuration of one run
per scenario), the main results, scalability (S2 random vs S2-RR round-robin at N = 4, 8, 12)
and the paper's claims against carrynet.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from carrynet.report import style
from carrynet.report.claims import claims_table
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
    """``mean [lo, hi]`` in ``digits`` significant figures; '-' when absent."""
    if not math.isfinite(m):
        return "-"
    f = f"{{:.{digits}g}}"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f.format(m)
    return f"{f.format(m)} [{f.format(lo)}, {f.format(hi)}]"


def md_text(text: Any) -> str:
    """``text`` safe in Markdown prose: HTML escaped as report.html escapes it (``<script>``
    shows as text, never runs), on one line."""
    return html.escape(str(text), quote=False).replace("\n", " ")


def md_code(text: Any) -> str:
    """``text`` as a Markdown code span that holds it whatever it contains: fenced by more
    backticks than its longest run of them, padded when it starts or ends with one."""
    s = str(text).replace("\n", " ")
    longest = max((len(r) for r in re.findall("`+", s)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if s.startswith("`") or s.endswith("`") or not s.strip(" ") else ""
    return f"{fence}{pad}{s}{pad}{fence}"


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (no extra dependency); cells escaped by
    :func:`md_text` (and ``|``)."""
    cols = [md_text(c) for c in df.columns]

    def cell(v: Any) -> str:
        if isinstance(v, float):
            v = "-" if math.isnan(v) else f"{v:.4g}"
        return md_text(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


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


def parameters_table(store: StoreReader) -> pd.DataFrame:
    """Every configuration field, one column per scenario (main, nominal, first run)."""
    cfgs = {sc: _flatten(c) for sc, c in _configs(store).items()}
    keys: list[str] = []
    for c in cfgs.values():
        keys += [k for k in c if k not in keys and k != "seed"]
    rows = []
    for k in keys:
        vals = [cfgs[sc].get(k, "") for sc in cfgs]
        row = {"parameter": k, **{sc: v for sc, v in zip(cfgs, vals, strict=True)}}
        row["differs"] = "yes" if len({str(v) for v in vals}) > 1 else ""
        rows.append(row)
    return pd.DataFrame(rows)


def main_table(store: StoreReader, profile: str = "nominal") -> pd.DataFrame:
    """Mean [95 % CI] of the main metrics per scenario."""
    s = store.summary
    sub = s[(s["experiment"] == "main") & (s["profile"] == profile)]
    rows = []
    for m in MAIN_METRICS:
        r = sub[sub["metric"] == m]
        if r.empty:
            continue
        row = {"metric": m}
        for sc in style.order_scenarios(r["scenario"].unique()):
            x = r[r["scenario"] == sc].iloc[0]
            row[sc] = fmt_ci(float(x["mean"]), float(x["ci95_lo"]), float(x["ci95_hi"]))
        rows.append(row)
    return pd.DataFrame(rows)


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


def claims_frame(store: StoreReader) -> pd.DataFrame:
    """The claims table, formatted for reading."""
    df = claims_table(store)
    out = df[["id", "section", "claim", "paper", "unit"]].copy()
    out["carrynet [95% CI]"] = [
        fmt_ci(m, lo, hi)
        for m, lo, hi in zip(df["carrynet"], df["ci95_lo"], df["ci95_hi"], strict=True)
    ]
    out["one seed [95% PI]"] = [
        "" if not math.isfinite(lo) else f"[{lo:.3g}, {hi:.3g}]"
        for lo, hi in zip(df["pi95_lo"], df["pi95_hi"], strict=True)
    ]
    out["seeds"] = df["n_seeds"]
    out["verdict"] = df["verdict"]
    out["reason"] = df["reason"]
    return out


TABLES = (
    ("scenarios", "Scenario definitions", scenario_table),
    (
        "parameters",
        "Parameters actually used (stored configuration, main nominal, first run of each scenario)",
        parameters_table,
    ),
    ("main_nominal", "Main results, nominal profile: mean [95 % CI] over seeds", main_table),
    (
        "main_harsh",
        "Main results, harsh profile: mean [95 % CI] over seeds",
        lambda st: main_table(st, "harsh"),
    ),
    ("scalability", "Scalability: S2 (random rotation) and S2-RR (round-robin)", scalability_table),
    ("claims", "The paper's claims against carrynet", claims_frame),
)


def write(df: pd.DataFrame, out_dir: Path, name: str) -> tuple[Path, Path]:
    """Write ``name.md`` and ``name.csv``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md, csv = out_dir / f"{name}.md", out_dir / f"{name}.csv"
    md.write_text(to_markdown(df))
    df.to_csv(csv, index=False)
    return md, csv
