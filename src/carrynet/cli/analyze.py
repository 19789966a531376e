"""``carrynet analyze SCENARIO``: the closed form of a scenario's communication metrics, per
phase and for the whole mission, with no Monte Carlo (:func:`carrynet.analysis.analyze`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any

import typer

from carrynet.cli.common import (
    ConfigOpt,
    JsonOpt,
    PluginOpt,
    ProfileOpt,
    RobotsOpt,
    SetOpt,
    check_output_file,
    stdout_to_stderr,
    use_plugins,
)
from carrynet.cli.run import resolve, write_json

if TYPE_CHECKING:
    from carrynet.analysis import Analysis, Result

#: Width of the table (characters) when stdout is not a terminal (a terminal's own otherwise).
TABLE_WIDTH = 150

#: Table columns: (header, Result attribute, format).
COLUMNS = (
    ("packets", "n_packets", "{:d}"),
    ("loss", "loss_rate", "{:.4f}"),
    ("P(D<=D_max)", "p_on_time", "{:.4f}"),
    ("mean D s", "mean_delay_s", "{:.4f}"),
    ("p95 D s", "p95_delay_s", "{:.4f}"),
    ("C_comm", "C_comm", "{:.5f}"),
    ("J_rate", "J_rate", "{:.5f}"),
    ("J_D", "J_D", "{:.5f}"),
    ("J_combined", "J_combined", "{:.5f}"),
)


def _clean(v: Any) -> Any:
    """Non-finite floats to None, through nested dicts and lists (strict JSON)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _cell(fmt: str, v: Any) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    return fmt.format(v)


def _row(r: Result) -> list[str]:
    kind = r.extra.get("steady_state_kind")
    period = f"{r.period_s:.3f}" + (f" ({kind})" if kind and kind != "root" else "")
    window = f"{r.start_s:g}-{r.end_s:g}"
    return [r.name, window, period, *(_cell(f, getattr(r, a)) for _, a, f in COLUMNS)]


def print_analysis(res: Analysis) -> None:
    """The per-phase table, the mission row and the notes, on stdout."""
    from rich.console import Console
    from rich.table import Table

    out = Console(highlight=False)
    if not out.is_terminal:
        out = Console(highlight=False, width=TABLE_WIDTH)
    cfg = res.cfg
    table = Table(
        title=f"carrynet analyze {cfg.scenario} · {cfg.channel.profile} · N={cfg.n_robots} · "
        f"{cfg.mac.name}, {cfg.sampling.policy} · closed form"
    )
    for header in ("phase", "window s", "T_s s", *(c[0] for c in COLUMNS)):
        table.add_column(header, justify="left" if header == "phase" else "right")
    for r in res.phases:
        table.add_row(*_row(r))
    table.add_section()
    table.add_row(*_row(res.mission))
    out.print(table)
    if res.steady_state:
        out.print(
            "steady state: each phase at the FF+PI controller's steady-state T_s "
            "(E[D | T_s] = L* on the slot grid, else the bound shown); no transients",
            soft_wrap=True,
        )
    periods = ", ".join(f"{p:.3f}" for p in res.oracle_periods_s)
    out.print(
        f"oracle (per-phase optimum): T_s = {periods} s, J_combined {res.oracle_J_combined:.5f}",
        soft_wrap=True,
    )


def analyze_cmd(
    scenario: Annotated[str, typer.Argument(help="S0, S1, S2, Baseline or S2-RR.")],
    profile: ProfileOpt = None,
    robots: RobotsOpt = None,
    sets: SetOpt = None,
    config: ConfigOpt = None,
    json_out: JsonOpt = None,
    plugins: PluginOpt = None,
) -> None:
    """The closed form of a scenario's communication metrics, per phase and for the whole
    mission (no simulation). Adaptive scenarios are given at their steady-state T_s.

    Example: carrynet analyze S0 --profile harsh --json s0.json
    """
    with stdout_to_stderr(json_out == "-"):  # a plugin's prints never reach --json -
        use_plugins(plugins)
        cfg = resolve(scenario, profile, robots, None, sets, config)
        check_output_file(json_out, "--json", dash_ok=True)
        from carrynet.analysis import analyze

        res = analyze(cfg)
    if json_out is not None:
        write_json(_clean(res.to_dict()), json_out)
    if json_out != "-":
        print_analysis(res)


def register(app: typer.Typer) -> None:
    """Add ``analyze`` to the carrynet command line."""
    app.command("analyze")(analyze_cmd)
