"""Stores bound to what made them: the manifest's binding, the refusal to resume a store made
differently (one line, exit 2), ``--allow-mixed`` and the record of the mix, the versions line
of the report."""

from __future__ import annotations

import json

import pytest

from carrynet._version import __version__
from carrynet.cli import main
from carrynet.errors import ConfigError
from carrynet.experiments.manifest import binding, binding_differences, mujoco_version
from carrynet.experiments.study import reproduce
from carrynet.report.build import versions_line

QUICK = [
    "reproduce",
    "--comm-only",
    "--horizon-s",
    "20",
    "--only",
    "sens_kp",
    "--no-report",
    "-j",
    "1",
]
OPTS = {"experiments": ["main"], "seeds": 2, "comm_only": False, "overrides": {}}


def _manifest(out) -> dict:
    return json.loads((out / "manifest.json").read_text())


def test_binding_records_versions_options_and_plan():
    b = binding(OPTS, "ab" * 32)
    assert b == {
        "carrynet_version": __version__,
        "mujoco_version": mujoco_version(),
        "options": OPTS,
        "plan_sha256": "ab" * 32,
    }


def test_binding_differences_name_what_differs():
    old = binding(OPTS, "a")
    assert binding_differences(old, binding(OPTS, "a")) == []
    new = dict(old, carrynet_version="9.9", mujoco_version="0.1")
    new["options"] = dict(OPTS, seeds=5)
    assert binding_differences(old, new) == [
        f"carrynet {__version__} -> 9.9",
        f"MuJoCo {mujoco_version()} -> 0.1",
        "seeds 2 -> 5",
    ]
    # the plant did not run on either side: MuJoCo made none of the results
    comm = dict(old, options=dict(OPTS, comm_only=True))
    assert binding_differences(comm, dict(comm, mujoco_version="0.1")) == []
    # the same options but another plan (the experiment definitions changed)
    assert binding_differences(old, binding(OPTS, "b")) == [
        "the planned runs (experiment definitions) differ"
    ]
    assert binding_differences(None, old)[0].startswith("the manifest records no binding")


def test_resume_with_other_options_is_refused_in_one_line(tmp_path, capsys):
    out = str(tmp_path / "s")
    assert main([*QUICK, "--seeds", "1", "--out", out]) == 0
    before = (tmp_path / "s" / "manifest.json").read_text()
    capsys.readouterr()
    assert main([*QUICK, "--seeds", "2", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"carrynet: error: {tmp_path / 's'} was made differently (seeds 1 -> 2): not resumed; "
        "use another --out, or --allow-mixed to mix them (recorded in the manifest)"
    ]
    assert (tmp_path / "s" / "manifest.json").read_text() == before  # not overwritten
    # options that do not change results never block a resume
    assert main([*QUICK, "--seeds", "1", "--out", out, "--jobs", "2", "--traces", "all"]) == 0
    m = _manifest(tmp_path / "s")
    assert m["mixed"] == [] and len(m["sessions"]) == 2
    assert m["binding"]["options"]["seeds"] == 1


def test_allow_mixed_records_the_mix_and_the_report_states_it(tmp_path):
    out = str(tmp_path / "s")
    assert main([*QUICK, "--seeds", "1", "--out", out]) == 0
    assert main([*QUICK, "--seeds", "2", "--out", out, "--allow-mixed"]) == 0
    m = _manifest(tmp_path / "s")
    assert m["mixed"] == ["seeds 1 -> 2"]
    assert [s["mixed"] for s in m["sessions"]] == [[], ["seeds 1 -> 2"]]
    assert m["n_resumed"] == 4 and m["n_executed"] == 4  # seed 0 reused, seed 1 run
    # the new binding is the store's from now on: the same command resumes without the flag
    assert main([*QUICK, "--seeds", "2", "--out", out]) == 0
    line = versions_line(_manifest(tmp_path / "s"))
    assert line.startswith(f"Results made by carrynet {__version__} · MuJoCo {mujoco_version()}")
    assert line.endswith(" · mixed store: seeds 1 -> 2")


def test_stores_without_binding_are_refused(tmp_path):
    quick = {"seeds": 1, "only": ["sens_kp"], "horizon_s": 20, "comm_only": True, "jobs": 1}
    reproduce(tmp_path, **quick)
    m = _manifest(tmp_path)
    del m["binding"]  # as an older carrynet wrote it
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ConfigError, match="the manifest records no binding"):
        reproduce(tmp_path, **quick)
    (tmp_path / "manifest.json").unlink()
    with pytest.raises(ConfigError, match="runs/ holds records but manifest.json is missing"):
        reproduce(tmp_path, **quick)
    res = reproduce(tmp_path, **quick, allow_mixed=True)
    assert res.manifest["n_resumed"] == 4 and res.manifest["mixed"]


def test_versions_line_of_a_store_made_by_several_versions():
    m = {
        "carrynet_version": "0.3.0",
        "sessions": [
            {"carrynet_version": "0.2.0", "mujoco_version": "4.0.1", "python": "3.11.7",
             "platform": "Linux"},
            {"carrynet_version": "0.3.0", "mujoco_version": "4.0.1", "python": "3.11.7",
             "platform": "Linux"},
        ],
        "mixed": ["carrynet 0.2.0 -> 0.3.0"],
    }  # fmt: skip
    assert versions_line(m) == (
        "Results made by carrynet 0.2.0, 0.3.0 · MuJoCo 4.0.1 · Python 3.11.7 · Linux · "
        "mixed store: carrynet 0.2.0 -> 0.3.0"
    )


def test_a_store_of_another_carrynet_version_is_refused(tmp_path, capsys):
    out = tmp_path / "s"
    assert main([*QUICK, "--seeds", "1", "--out", str(out)]) == 0
    m = _manifest(out)
    m["binding"]["carrynet_version"] = "0.1.0"  # as carrynet 0.1.0 would have written it
    (out / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert main([*QUICK, "--seeds", "1", "--out", str(out)]) == 2
    assert f"(carrynet 0.1.0 -> {__version__}): not resumed" in capsys.readouterr().err
    assert main([*QUICK, "--seeds", "1", "--out", str(out), "--allow-mixed"]) == 0
    assert _manifest(out)["mixed"] == [f"carrynet 0.1.0 -> {__version__}"]
