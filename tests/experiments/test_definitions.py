"""The paper's experiment set as data: cells, references, shared runs."""

import pytest

from carrynet.errors import ConfigError
from carrynet.experiments.definitions import (
    grid_experiment,
    paper_experiments,
    select_experiments,
)
from carrynet.experiments.study import horizon_overrides, plan


def test_experiment_set():
    exps = paper_experiments()
    assert list(exps) == [
        "main",
        "scalability",
        "sens_p_loss",
        "sens_t_rot",
        "sens_d_max",
        "sens_kp",
    ]
    assert len(exps["main"].cells) == 8 and len(exps["scalability"].cells) == 6
    assert exps["main"].cell("S2/harsh").ref_cell == "S0/harsh"
    assert exps["scalability"].cell("S2-RR/N=12").ref_cell == "S2-RR/N=4"
    kp = exps["sens_kp"]
    assert [c.param_value for c in kp.cells] == [0.6, 1.2, 1.8, 2.4]
    assert {c.ref_cell for c in kp.cells} == {"sampling.params.kp=1.2"}
    assert [c.param_value for c in exps["sens_d_max"].cells] == [0.08, 0.15, 0.25, 0.40]


def test_shared_configuration_runs_once():
    rows = plan(select_experiments(None), 3, comm_only=True)
    assert len(rows) == 30 * 3
    # 8 main + 5 new scalability + 4 sweeps x 3 new values = 25 distinct cells
    assert len({r.run_id for r in rows}) == 25 * 3
    s2 = {
        r.experiment
        for r in rows
        if r.config["scenario"] == "S2"
        and r.seed == 0
        and r.run_id
        == next(
            x.run_id
            for x in rows
            if x.experiment == "main" and x.cell.name == "S2/nominal" and x.seed == 0
        )
    }
    assert s2 == set(paper_experiments())


def test_seeds_are_shared_across_cells():
    rows = plan(select_experiments(["main"]), 2, comm_only=True)
    assert {(r.cell.name, r.config["seed"]) for r in rows} == {
        (c.name, s) for c in paper_experiments()["main"].cells for s in (0, 1)
    }


def test_selection_and_horizon_errors():
    assert [e.name for e in select_experiments(["sensitivity"])][0] == "sens_p_loss"
    with pytest.raises(ConfigError, match="unknown experiment"):
        select_experiments(["nope"])
    assert horizon_overrides(20) == {"mission.n_segments": 2}
    with pytest.raises(ConfigError, match="multiple of 10"):
        horizon_overrides(15)


def test_grid_is_cartesian_with_first_cell_as_reference():
    exp = grid_experiment(
        "S2", {"sampling.params.kp": [0.6, 1.2, 1.8], "channel.p_loss": [0.02, 0.1]}
    )
    assert len(exp.cells) == 6
    assert exp.cells[0].name == "sampling.params.kp=0.6,channel.p_loss=0.02"
    assert {c.ref_cell for c in exp.cells} == {exp.cells[0].name}
    cfg = exp.cells[-1].config(0)
    assert (cfg.sampling.params.kp, cfg.channel.p_loss) == (1.8, 0.1)


def _slow_plan(experiments, seeds, comm_only, overrides):
    """The plan as it was first written: every (cell, seed) resolved from scratch."""
    from carrynet.store.layout import run_key

    out = []
    for exp in experiments:
        for cell in exp.cells:
            for seed in range(seeds):
                cfg = cell.config(seed, overrides).to_dict()
                out.append((exp.name, cell.name, seed, run_key(cfg, comm_only), cfg))
    return out


def test_a_cell_resolved_once_plans_what_every_seed_resolved_alone_would():
    from carrynet.experiments.definitions import grid_experiment, paper_experiments
    from carrynet.experiments.studies import STUDIES, get_study
    from carrynet.experiments.study import plan

    exps = list(paper_experiments().values())
    exps += [e for name in STUDIES for e in get_study(name).experiments()]
    # a grid over the seed itself: every seed's cell runs that seed
    exps.append(grid_experiment("S0", {"seed": [7, 8]}, name="seeded"))
    horizon = {"mission.n_segments": 2}
    fast = plan(exps, 2, comm_only=False, overrides=horizon)
    slow = _slow_plan(exps, 2, False, horizon)
    assert [(r.experiment, r.cell.name, r.seed, r.run_id, r.config) for r in fast] == slow
    seeded = [r for r in fast if r.experiment == "seeded"]
    assert [r.config["seed"] for r in seeded] == [7, 7, 8, 8]
