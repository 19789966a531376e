"""``carrynet run SCENARIO`` (one run, its summary as a table or JSON) and ``carrynet config
show SCENARIO`` (the resolved configuration as TOML): thin commands over :mod:`carrynet.api`."""

from __future__ import annotations

import contextlib
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console

from carrynet.cli.common import (
    CommOnlyOpt,
    ConfigOpt,
    JsonOpt,
    PluginOpt,
    ProfileOpt,
    RobotsOpt,
    SeedOpt,
    SetOpt,
    check_output_file,
    err,
    parse_sets,
    say,
    stdout_to_stderr,
    use_plugins,
)

if TYPE_CHECKING:
    from carrynet.config import RunConfig

out = Console(highlight=False)
config_app = typer.Typer(
    help="Show or write resolved configurations.", no_args_is_help=True, rich_markup_mode=None
)


def resolve(
    scenario: str,
    profile: str | None,
    robots: int | None,
    seed: int | None,
    sets: list[str] | None,
    config: Path | None,
) -> RunConfig:
    """The resolved :class:`RunConfig` of the common command-line options (the built-in
    parts registered first: :mod:`carrynet.net`)."""
    import carrynet.net  # noqa: F401  (registers the built-in parts)
    from carrynet.scenarios import scenario_config

    return scenario_config(
        scenario,
        n_robots=robots,
        profile=profile,
        seed=seed,
        overrides=parse_sets(sets),
        config_file=config,
    )


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(type(o).__name__)


def _json_clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_json_clean(x) for x in v]
    return v


def write_json(obj: dict[str, Any], path: str) -> None:
    """``obj`` as indented JSON (non-finite numbers as null) to ``path``, ``-`` for stdout."""
    text = json.dumps({k: _json_clean(v) for k, v in obj.items()}, indent=2, default=_json_default)
    if path == "-":
        sys.stdout.write(text + "\n")
    else:
        from carrynet.store.files import atomic_write_text

        atomic_write_text(path, text + "\n")


def run(
    scenario: Annotated[str, typer.Argument(help="S0, S1, S2, Baseline or S2-RR.")],
    profile: ProfileOpt = None,
    robots: RobotsOpt = None,
    seed: SeedOpt = None,
    sets: SetOpt = None,
    config: ConfigOpt = None,
    comm_only: CommOnlyOpt = False,
    json_out: JsonOpt = None,
    trace: Annotated[
        Path | None, typer.Option("--trace", help="Write the trace to FILE.parquet.")
    ] = None,
    packets: Annotated[
        Path | None, typer.Option("--packets", help="Write the packet log to FILE.parquet.")
    ] = None,
    plugins: PluginOpt = None,
) -> None:
    """Run one scenario and print its summary.

    Example: carrynet run S2 --profile harsh --robots 8 --seed 2 --json s2.json
    """
    with stdout_to_stderr(json_out == "-"):  # a plugin's prints never reach --json -
        use_plugins(plugins)
        cfg = resolve(scenario, profile, robots, seed, sets, config)
        from carrynet.api import late_warning, run_config
        from carrynet.net.episode import check_comm_only
        from carrynet.store.files import atomic_write

        check_comm_only(cfg, comm_only)
        # every output is checked before the run, so that a bad path does not cost the run
        check_output_file(json_out, "--json", dash_ok=True)
        check_output_file(trace, "--trace")
        check_output_file(packets, "--packets")
        spinner = err.status(f"running {scenario}", spinner="dots")
        with spinner if err.is_terminal else contextlib.nullcontext():
            res = run_config(cfg, comm_only=comm_only, one_shot=True)
    warning = late_warning(res.config, res.summary)
    if warning:  # a valid configuration whose every packet is late (docs/experiments.md)
        say(warning)
    if trace is not None:
        atomic_write(trace, lambda fh: res.trace.to_parquet(fh, index=False))
    if packets is not None:
        atomic_write(
            packets, lambda fh: res.log.to_frame(res.config.n_robots).to_parquet(fh, index=False)
        )  # per receiver
    if json_out is not None:
        write_json(res.summary, json_out)
    if json_out != "-":
        from rich.table import Table

        table = Table(
            title=f"carrynet {res.config.scenario} · {res.config.channel.profile} · "
            f"N={res.config.n_robots} · seed {res.config.seed}"
        )
        table.add_column("metric")
        table.add_column("value", justify="right")
        for k, v in res.summary.items():
            if k in ("scenario", "profile", "n_robots", "seed") or k.startswith("J_imb_peaks"):
                continue
            table.add_row(k, _fmt(v))
        out.print(table)


@config_app.command("show")
def config_show(
    scenario: Annotated[str, typer.Argument(help="Scenario name.")],
    profile: ProfileOpt = None,
    robots: RobotsOpt = None,
    seed: SeedOpt = None,
    sets: SetOpt = None,
    config: ConfigOpt = None,
    plugins: PluginOpt = None,
) -> None:
    """Print the fully resolved configuration of a scenario as TOML."""
    use_plugins(plugins)
    sys.stdout.write(resolve(scenario, profile, robots, seed, sets, config).to_toml())


def register(app: typer.Typer) -> None:
    """Add ``run`` and the ``config`` group to the carrynet command line."""
    app.command()(run)
    app.add_typer(config_app, name="config")
