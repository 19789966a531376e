"""A small synthetic result store in the layout ``carrynet reproduce`` writes, made with the
real simulator (:func:`carrynet.api.run_config`), for the report tests."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from carrynet.api import run_config
from carrynet.report.store import summarise
from carrynet.scenarios import scenario_config

SENSITIVITY = {
    "sensitivity_p_loss": ("channel.p_loss", (0.02, 0.05, 0.10, 0.20)),
    "sensitivity_t_rot": ("leadership.t_rot_s", (5.0, 10.0, 20.0, 40.0)),
    "sensitivity_d_max": ("channel.d_max_s", (0.08, 0.15, 0.25, 0.40)),
    "sensitivity_kp": ("sampling.kp", (0.6, 1.2, 1.8, 2.4)),
}


def cells(main_scenarios=("S0", "S1", "S2", "Baseline", "S2-RR")) -> list[dict[str, Any]]:
    """The experiment cells: main (nominal, harsh), scalability, four sensitivity sweeps."""
    out = []
    for prof in ("nominal", "harsh"):
        for sc in main_scenarios:
            out.append(
                dict(
                    experiment="main",
                    cell=f"{sc}/{prof}",
                    scenario=sc,
                    profile=prof,
                    n_robots=4,
                    param="",
                    param_value=math.nan,
                )
            )
    for sc in ("S2", "S2-RR"):
        for n in (4, 8, 12):
            out.append(
                dict(
                    experiment="scalability",
                    cell=f"{sc}/N{n}",
                    scenario=sc,
                    profile="nominal",
                    n_robots=n,
                    param="",
                    param_value=math.nan,
                )
            )
    for exp, (param, values) in SENSITIVITY.items():
        for v in values:
            out.append(
                dict(
                    experiment=exp,
                    cell=f"S2/{param}={v:g}",
                    scenario="S2",
                    profile="nominal",
                    n_robots=4,
                    param=param,
                    param_value=v,
                )
            )
    return out


def _flat(prefix: str, d: dict[str, Any], out: dict[str, Any]) -> None:
    for k, v in d.items():
        if isinstance(v, dict):
            _flat(f"{prefix}{k}.", v, out)
        elif isinstance(v, (list, tuple)):
            out[f"{prefix}{k}"] = json.dumps(v)
        else:
            out[f"{prefix}{k}"] = v


def write_store(
    root: str | Path,
    seeds=(0, 1),
    plant: set[str] | None = None,
    main_scenarios=("S0", "S1", "S2", "Baseline", "S2-RR"),
    n_segments: int | None = None,
) -> Path:
    """Write a store under ``root``. ``plant``: experiments whose runs use the physics
    (``"main/nominal"`` for the nominal main cells only, ``"main"``, ``"scalability"``);
    everything else is communication-only. ``n_segments`` shortens the mission."""
    root = Path(root)
    plant = plant or set()
    for sub in ("traces", "packets", "runs"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    rows = []
    for c in cells(main_scenarios):
        over = {} if not c["param"] else {c["param"]: c["param_value"]}
        if n_segments is not None:
            over["mission.n_segments"] = n_segments
        with_plant = c["experiment"] in plant or f"{c['experiment']}/{c['profile']}" in plant
        for seed in seeds:
            cfg = scenario_config(
                c["scenario"],
                n_robots=c["n_robots"],
                profile=c["profile"],
                seed=seed,
                overrides=over,
            )
            res = run_config(cfg, comm_only=not with_plant)
            rid = f"{c['experiment']}-{c['cell'].replace('/', '_')}-s{seed}"
            res.trace.to_parquet(root / "traces" / f"{rid}.parquet", index=False)
            res.packets.to_parquet(root / "packets" / f"{rid}.parquet", index=False)
            summ = {k: (v.item() if hasattr(v, "item") else v) for k, v in res.summary.items()}
            (root / "runs" / f"{rid}.json").write_text(
                json.dumps(
                    {
                        "summary": summ,
                        "config": cfg.to_dict(),
                        "status": "ok",
                        "error": "",
                        **c,
                        "seed": seed,
                        "run_id": rid,
                    },
                    default=float,
                )
            )
            row = {**c, "seed": seed, "run_id": rid, "status": "ok", "error": ""}
            for k, v in summ.items():
                if isinstance(v, list):
                    continue
                if k not in row:
                    row[k] = v
            for i, a in enumerate(summ["airtime_s"]):
                row[f"airtime_s_r{i}"] = a
            _flat("cfg.", cfg.to_dict(), row)
            rows.append(row)
    runs = pd.DataFrame(rows)
    runs.to_parquet(root / "runs.parquet", index=False)
    summarise(runs.drop(columns=[c for c in runs if c.startswith("cfg.")])).to_parquet(
        root / "summary.parquet", index=False
    )
    (root / "manifest.json").write_text(json.dumps({"seeds": list(seeds), "synthetic": True}))
    return root


if __name__ == "__main__":  # python -m tests.report.synth DIR NSEEDS
    import sys

    write_store(sys.argv[1], seeds=tuple(range(int(sys.argv[2]))), plant={"main", "scalability"})
    print(np.__version__)
