"""What a study command says on stderr: each progress bar named by its stage, runs taken from
the main store counted as reused (not resumed), and closing lines with the runs done, failed
and reused, the wall time and the report's path."""

from __future__ import annotations

import io
from pathlib import Path

import pandas as pd
from rich.console import Console

from carrynet.cli.study import RichProgress, closing_lines
from carrynet.experiments.study import StudyResult


def _res(study: str, unique: int, executed: int, resumed: int, reused: int, failed: int):
    status = ["ok"] * (unique - failed) + ["failed"] * failed
    manifest = {"study": study, "n_unique_runs": unique, "n_executed": executed,
                "n_resumed": resumed, "n_reused": reused}  # fmt: skip
    return StudyResult(Path("/tmp/x"), pd.DataFrame({"status": status}), pd.DataFrame(), manifest)


def test_closing_lines_count_each_stage_and_the_whole():
    main = _res("reproduce", 250, 250, 0, 0, 1)
    # a reading of 60 runs: 40 taken from the main store, 20 run now
    main.readings = {"p_loss": _res("reading:p_loss", 60, 20, 40, 40, 0)}
    lines = closing_lines(main, 12.34, Path("results/report.html"))
    assert lines == [
        "carrynet: reproduce: 250 runs (250 run now), 1 failed",
        "carrynet: reading p_loss: 60 runs (20 run now, 40 reused from the main store), 0 failed",
        # 250 + 60 runs; 250 + 20 run now; 40 reused; 1 failed
        "carrynet: in all: 310 runs (270 run now, 40 reused from the main store), 1 failed",
        "carrynet: done in 12.3 s; report results/report.html",
    ]


def test_a_resumed_sweep_says_what_was_already_there():
    res = _res("sweep", 10, 4, 6, 0, 0)
    assert closing_lines(res, 1.0, None) == [
        "carrynet: sweep: 10 runs (4 run now, 6 already in the store), 0 failed",
        "carrynet: done in 1.0 s; results in /tmp/x",
    ]


def test_each_bar_is_named_by_its_stage_and_reused_is_not_resumed():
    buf = io.StringIO()
    console = Console(file=buf, width=120, force_terminal=False)
    bar = RichProgress(console)
    bar.start(60, 40, label="reading p_loss", reused=40)
    bar.advance(True)
    bar.stop()
    bar.start(10, 6, label="sweep")
    bar.stop()
    text = buf.getvalue()
    assert "carrynet: reading p_loss: 40 of 60 runs done (40 reused from the main store)" in text
    assert "carrynet: sweep: 6 of 10 runs done (6 already in the store)" in text
    assert "resumed" not in text
    bars = [line for line in text.splitlines() if "failed 0" in line]
    # one bar per stage, each named by it (41 of 60 after one advance), printed once
    assert [b.split()[0] for b in bars] == ["reading", "sweep"]
    assert "41/60" in bars[0] and "6/10" in bars[1]
