"""``carrynet report DIR`` (the report of a result store, :mod:`carrynet.report.build`) and
``carrynet render SCENARIO`` (a video of one simulated run, :mod:`carrynet.render`). Errors
raise and are mapped by :func:`carrynet.cli.main` (ConfigError -> one line, exit 2); progress
goes to stderr (:func:`carrynet.cli.common.say`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from carrynet.cli.common import (
    QuietOpt,
    check_output_dir,
    check_output_file,
    decimal_int,
    finite_float,
    say,
)
from carrynet.errors import ConfigError


def check_store(directory: Path) -> None:
    """Refuse, before any figure is written, a store the report could not read to the end:
    not a store, or a ``runs.parquet`` / ``summary.parquet`` that is damaged or half-written
    (read in full here); and a store whose report files could not be written. Each is a
    one-line :class:`ConfigError` naming the file."""
    import pyarrow.parquet as pq

    from carrynet.store.files import read_json
    from carrynet.store.layout import Layout
    from carrynet.store.manifest_shape import check_manifest
    from carrynet.store.paths import shown
    from carrynet.store.reader import StoreReader
    from carrynet.store.safeio import file_problem
    from carrynet.store.verify import sub_stores

    store = StoreReader(directory)  # no runs.parquet: ConfigError
    _ = store.manifest  # of the wrong shape: ConfigError naming the key
    subs = [Layout(d) for d in sub_stores(store.root)]  # readings/<name>/: read by the report
    for sub in subs:
        manifest = read_json(sub.manifest_path)
        if isinstance(manifest, dict):
            check_manifest(manifest, sub.manifest_path, store_keys=False)
    for path in [p for s in (store, *subs) for p in (s.runs_path, s.summary_path)]:
        why = file_problem(path, path.parent)
        if why == "missing":
            continue  # no summary: build_report says so in one line
        if why is not None:
            raise ConfigError(f"{shown(path)} {why}; check the store with carrynet verify")
        try:
            pq.read_table(path)
        except Exception as exc:  # noqa: BLE001 - any reader failure: the file is damaged
            reason = (str(exc).splitlines() or [type(exc).__name__])[0]
            raise ConfigError(
                f"{shown(path)} cannot be read ({reason}); it is damaged or was not written to "
                "the end: rerun the study with the same --out to rewrite it"
            ) from None
    check_output_dir(store.root / "report", "report directory")
    check_output_file(store.root / "report.html", "report")
    check_output_file(store.root / "report.md", "report")


def report(
    directory: Annotated[
        Path, typer.Argument(help="Result store written by `carrynet reproduce`.")
    ],
    quiet: QuietOpt = False,
) -> None:
    """Build the report of a result store: DIR/report.html, DIR/report.md, DIR/report/.

    Example: carrynet report results
    """
    check_store(directory)
    from carrynet.report.build import build_report

    path = build_report(directory, progress=None if quiet else say)
    typer.echo(str(path))


def render(
    scenario: Annotated[str, typer.Argument(help="S0, S1, S2, Baseline or S2-RR.")],
    seed: Annotated[int, typer.Option("--seed", "-s", help="Run seed.", parser=decimal_int)] = 0,
    out: Annotated[Path, typer.Option("--out", "-o", help="FILE.mp4 or FILE.gif.")] = Path(
        "carrynet.mp4"
    ),
    start: Annotated[
        float,
        typer.Option(
            "--start",
            help="Simulated time of the first frame (s); the run is simulated from 0.",
            parser=finite_float,
        ),
    ] = 0.0,
    seconds: Annotated[
        float | None,
        typer.Option(
            "--seconds",
            "-t",
            help="Length of the video in simulated seconds (default: the whole mission).",
            parser=finite_float,
        ),
    ] = None,
    profile: Annotated[str | None, typer.Option("--profile", "-p", help="Channel profile.")] = None,
    robots: Annotated[
        int | None, typer.Option("--robots", "-n", help="Team size N.", parser=decimal_int)
    ] = None,
    fps: Annotated[
        int, typer.Option("--fps", help="Frames per second, 1 to 120.", parser=decimal_int)
    ] = 25,
    quiet: QuietOpt = False,
) -> None:
    """Simulate one run and render it offscreen to a video: the team seen by a camera that
    follows the payload (leader in orange, path so far, each packet on its way, coloured by
    its fate), over a strip with T_s(t), D_hat(t), the congested phase and command ages.

    Example: carrynet render S2 --seed 1 --start 50 --seconds 20 --out s2.mp4
    """
    check_output_file(out, "--out")
    # imported here, not at the top: importing carrynet.render selects the headless GL
    # backend (MUJOCO_GL) for the whole process, which only this command should do
    from carrynet.render import render_video

    path = render_video(
        scenario,
        seed=seed,
        out=out,
        start=start,
        seconds=seconds,
        profile=profile,
        n_robots=robots,
        fps=fps,
        progress=None if quiet else say,
    )
    typer.echo(str(path))


def register(app: typer.Typer) -> None:
    """Add ``report`` and ``render`` to the carrynet command line."""
    app.command("report")(report)
    app.command("render")(render)
