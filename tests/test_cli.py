"""The command line: summary keys, exit statuses, one-line errors without tracebacks."""

import json
import subprocess
import sys

import pytest

from carrynet.cli import main

JSON_KEYS = [
    "scenario",
    "profile",
    "n_robots",
    "seed",
    "packets_attempted",
    "packets_delivered",
    "packets_erased",
    "packets_late",
    "packets_dropped",
    "loss_rate",
    "mean_delay_s",
    "p95_delay_s",
    "mean_ts_s",
    "J_D",
    "J_rate",
    "C_loss",
    "C_delay",
    "C_comm",
    "J_combined",
    "airtime_s",
    "jain",
    "gini",
    "cov",
    "leader_stints",
]


def test_run_comm_only_json(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert (
        main(
            [
                "run",
                "S2",
                "--comm-only",
                "--seed",
                "3",
                "--json",
                str(out),
                "--set",
                "sampling.params.kp=1.8",
                "--packets",
                str(tmp_path / "p.parquet"),
                "--trace",
                str(tmp_path / "t.parquet"),
            ]
        )
        == 0
    )
    summary = json.loads(out.read_text())
    assert set(JSON_KEYS) <= set(summary)
    assert (summary["scenario"], summary["seed"], summary["n_robots"]) == ("S2", 3, 4)
    assert summary["loss_rate"] == pytest.approx(
        1 - summary["packets_delivered"] / summary["packets_attempted"]
    )
    assert len(summary["airtime_s"]) == 4
    import pandas as pd

    assert len(pd.read_parquet(tmp_path / "p.parquet")) == summary["packets_attempted"]
    assert "ts_s" in pd.read_parquet(tmp_path / "t.parquet").columns
    assert "loss_rate" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["run", "S9", "--comm-only"], "unknown scenario 'S9'"),
        (
            ["run", "S2", "--comm-only", "--set", "sampling.params.kp=abc"],
            "sampling.params.kp: expected a finite number",
        ),
        (["run", "S2", "--comm-only", "--set", "sampling.nope=1"], "unknown setting"),
        (["run", "S2", "--comm-only", "--robots", "1"], "n_robots=1 is out of range"),
        (["run", "S2", "--comm-only", "--profile", "stormy"], "channel.profile='stormy'"),
        (["run", "S2", "--comm-only", "--set", "kp"], "--set expects key=value"),
        (["run", "S2", "--bogus"], "No such option"),
        (["run", "S2", "--seed", "x"], "--seed"),
        (["run", "S2", "--config", "/nonexistent.toml", "--comm-only"], "config file not found"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, fragment):
    proc = subprocess.run(
        [sys.executable, "-m", "carrynet.cli", *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and fragment in lines[0]


def test_version_and_config_show(capsys):
    assert main(["--version"]) == 0
    assert "carrynet" in capsys.readouterr().out
    assert main(["config", "show", "S2", "--profile", "harsh"]) == 0
    text = capsys.readouterr().out
    assert 'policy = "random"' in text and 'profile = "harsh"' in text


def test_diverging_plant_is_a_one_line_run_failure():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "carrynet.cli",
            "run",
            "S0",
            "--set",
            "plant.timestep_s=0.02",
            "--set",
            "sim.trace_dt_s=0.02",
            "--set",
            "mission.n_segments=1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "plant diverged at t=" in lines[0] and "robot" in lines[0]
    assert "timestep" in lines[0]
