"""A small result store of runs of our choosing, written by the real code (the experiments'
:func:`execute_run` per run, :mod:`carrynet.store` for the tables and the layout), for the
report tests: the plant runs only where asked, the main experiment may include S2-RR, and the
mission has its full length unless ``n_segments`` says otherwise."""

from __future__ import annotations

from pathlib import Path

from carrynet.experiments.definitions import Cell, Experiment, paper_experiments
from carrynet.experiments.executors import execute_run
from carrynet.experiments.manifest import describe_scenarios
from carrynet.experiments.study import PlannedRun, plan
from carrynet.store.tables import build_runs_table, build_summary_table
from carrynet.store.writer import StoreWriter


def experiments(main_scenarios=("S0", "S1", "S2", "Baseline", "S2-RR")) -> list[Experiment]:
    """main over ``main_scenarios`` (nominal, harsh), scalability, the four ``sens_*``."""
    main = Experiment(
        "main",
        "synthetic main",
        tuple(
            Cell(f"{sc}/{prof}", sc, prof, 4, ref_cell=f"S0/{prof}")
            for prof in ("nominal", "harsh")
            for sc in main_scenarios
        ),
    )
    others = [e for name, e in paper_experiments().items() if name != "main"]
    return [main, *others]


def _with_plant(r: PlannedRun, plant: set[str]) -> bool:
    return r.experiment in plant or f"{r.experiment}/{r.cell.profile}" in plant


def write_store(
    root: str | Path,
    seeds: int = 2,
    plant: set[str] | None = None,
    main_scenarios=("S0", "S1", "S2", "Baseline", "S2-RR"),
    n_segments: int | None = None,
) -> Path:
    """Write a store under ``root`` for seeds ``0..seeds-1``. ``plant``: experiments whose runs
    use the physics (``"main/nominal"`` for the nominal main cells only, ``"main"``,
    ``"scalability"``); everything else is communication-only."""
    plant = plant or set()
    exps = experiments(main_scenarios)
    over = None if n_segments is None else {"mission.n_segments": n_segments}
    comm = plan(exps, seeds, comm_only=True, overrides=over)
    full = plan(exps, seeds, comm_only=False, overrides=over)
    rows = [f if _with_plant(f, plant) else c for c, f in zip(comm, full, strict=True)]
    store = StoreWriter(root)
    store.create()
    done: set[str] = set()
    for r in rows:
        if r.run_id not in done:
            res = execute_run(r.config, not _with_plant(r, plant), str(store.root))
            assert res["status"] == "ok", res
            done.add(r.run_id)
    runs = build_runs_table(store, rows)
    store.write_tables(runs, build_summary_table(runs, exps))
    manifest = {"seeds": list(range(seeds)), "scenarios": describe_scenarios(exps)}
    store.write_manifest({**manifest, "synthetic": True})
    return store.root


if __name__ == "__main__":  # python -m tests.report.synth DIR NSEEDS
    import sys

    print(write_store(sys.argv[1], seeds=int(sys.argv[2]), plant={"main", "scalability"}))
