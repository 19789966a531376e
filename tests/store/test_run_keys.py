"""``run_keys``: the run ids of one configuration over many seeds, encoded once, equal to
``run_key`` of each seed's configuration, key for key."""

from __future__ import annotations

import carrynet.experiments.planning as planning
from carrynet.experiments.definitions import grid_experiment
from carrynet.experiments.study import horizon_overrides, plan
from carrynet.store.layout import run_key, run_keys


def test_run_keys_equal_run_key_seed_by_seed():
    cfg = {"b": {"x": 1.5, "l": [1, 2]}, "a": "s", "seed": 0, "n": None}
    seeds = [0, 1, 7, 12345678901234, -3]
    for comm_only in (True, False):
        want = [run_key({**cfg, "seed": s}, comm_only) for s in seeds]
        assert run_keys(cfg, seeds, comm_only) == want
    # seeds that are not plain ints are keyed one by one (the same keys as run_key)
    assert run_keys(cfg, [True], True) == [run_key({**cfg, "seed": True}, True)]


def test_the_plan_keys_every_run_as_run_key_does(monkeypatch):
    exp = grid_experiment("S1", {"channel.p_loss": [0.01, 0.2]})
    rows = plan([exp], 5, comm_only=True, overrides=horizon_overrides(10.0))
    assert [r.run_id for r in rows] == [run_key(r.config, True) for r in rows]
    # a cell that sets the seed itself is resolved (and keyed) seed by seed
    monkeypatch.setattr(planning, "run_keys", None)  # not used on that path
    rows = plan([exp], 2, comm_only=True, overrides={"seed": 3})
    assert len({r.run_id for r in rows}) == 2  # every seed the same run, per cell
