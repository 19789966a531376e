"""``carrynet calibrate SCENARIO --seeds N --out FILE.toml``: run SCENARIO under ns-3, fit the
parametric channel to its delays and losses phase by phase, write the fitted ``[channel]``
table, and check it on held-out seeds (:mod:`carrynet.experiments.calibration`).

``carrynet run SCENARIO --config FILE.toml`` then runs the parametric model calibrated on ns-3.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from carrynet.cli.common import (
    ConfigOpt,
    JsonOpt,
    PluginOpt,
    ProfileOpt,
    QuietOpt,
    RobotsOpt,
    SetOpt,
    check_output_file,
    decimal_int,
    parse_sets,
    say,
    use_plugins,
)
from carrynet.errors import ConfigError

if TYPE_CHECKING:  # the simulator and the fit are imported when the command runs
    from carrynet.experiments.calibration import Calibration

#: What the fit is run against: ns-3 (the point), or the parametric model itself (the method's
#: own round trip: it must recover the profile it ran).
SOURCES = ("ns3", "parametric")


def _header(cal: Calibration, what: str) -> list[str]:
    from carrynet.experiments.calibration import LOSS_TOL, MEAN_DELAY_RTOL

    fs, cs = cal.fit_seeds, cal.check_seeds
    lines = [
        "carrynet calibrate: a parametric channel fitted phase by phase (docs/ns3-validation.md)",
        what,
        f"fit on seeds {fs[0]}-{fs[-1]} (method {cal.fit.fits[0].delay.method}, queue term "
        f"{cal.target.channel.queue_model})",
    ]
    if cal.round_trip is not None:
        lines.append(
            f"round trip on held-out seeds {cs[0]}-{cs[-1]} (source -> calibrated; tolerance: "
            f"loss {LOSS_TOL} absolute, mean delay {MEAN_DELAY_RTOL:.0%})"
        )
        for r in cal.round_trip.itertuples():
            lines.append(
                f"  {r.phase}: loss {r.loss_ref:.4f} -> {r.loss_cal:.4f} "
                f"({'ok' if r.loss_ok else 'OUT'}), mean delay {r.mean_delay_s_ref * 1e3:.2f} -> "
                f"{r.mean_delay_s_cal * 1e3:.2f} ms ({r.mean_delay_rel:+.1%}, "
                f"{'ok' if r.mean_delay_ok else 'OUT'})"
            )
    return lines


def _print(cal: Calibration) -> None:
    out = Console(highlight=False)
    t = Table(title=f"calibrated channel · p_loss = {cal.fit.p_loss:.4f}")
    for h in ("phase", "window s", "pairs", "lost", "theta ms", "j0 ms", "j1 ms", "extra loss"):
        t.add_column(h, justify="left" if h == "phase" else "right")
    for f, ph in zip(cal.fit.fits, cal.fit.phases, strict=True):
        t.add_row(f.name, f"{f.start_s:g}-{f.end_s:g}", str(f.n_pairs), str(f.n_lost),
                  f"{ph.exp_mean_s * 1e3:.3f}", f"{ph.jitter_lo_s * 1e3:.3f}",
                  f"{ph.jitter_hi_s * 1e3:.3f}", f"{ph.extra_loss:.4f}")  # fmt: skip
    out.print(t)
    if cal.round_trip is None:
        return
    t = Table(title="round trip on held-out seeds: source -> calibrated parametric")
    for h in ("phase", "loss src", "loss cal", "diff", "mean D src ms", "mean D cal ms", "rel"):
        t.add_column(h, justify="left" if h == "phase" else "right")
    for r in cal.round_trip.itertuples():
        t.add_row(r.phase, f"{r.loss_ref:.4f}", f"{r.loss_cal:.4f}",
                  f"{r.loss_diff:+.4f}" + ("" if r.loss_ok else " OUT"),
                  f"{r.mean_delay_s_ref * 1e3:.2f}", f"{r.mean_delay_s_cal * 1e3:.2f}",
                  f"{r.mean_delay_rel:+.1%}" + ("" if r.mean_delay_ok else " OUT"))  # fmt: skip
    out.print(t)


def _json(cal: Calibration, path: str) -> None:
    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    obj = {
        "p_loss": cal.fit.p_loss,
        "phases": [
            {
                "name": f.name,
                "start_s": f.start_s,
                "end_s": f.end_s,
                "pairs": f.n_pairs,
                "lost": f.n_lost,
                "exp_mean_s": ph.exp_mean_s,
                "jitter_lo_s": ph.jitter_lo_s,
                "jitter_hi_s": ph.jitter_hi_s,
                "extra_loss": ph.extra_loss,
            }
            for f, ph in zip(cal.fit.fits, cal.fit.phases, strict=True)
        ],  # fmt: skip
        "fit_seeds": list(cal.fit_seeds),
        "check_seeds": list(cal.check_seeds),
        "round_trip": None
        if cal.round_trip is None
        else [
            {k: clean(v.item() if hasattr(v, "item") else v) for k, v in row.items()}
            for row in cal.round_trip.to_dict("records")
        ],  # fmt: skip
    }
    text = json.dumps(obj, indent=2)
    if path == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(path).write_text(text + "\n")


def calibrate_cmd(
    scenario: Annotated[str, typer.Argument(help="S0, S1, S2 or a TDMA scenario of yours.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Write the [channel] TOML here.")],
    seeds: Annotated[
        int, typer.Option("--seeds", "-R", help="Fit on seeds 0..N-1.", parser=decimal_int)
    ] = 5,
    check: Annotated[
        int,
        typer.Option(
            "--check",
            help="Held-out seeds N..N+K-1 on which the calibrated model is compared with the "
            "source (0: no check).",
            parser=decimal_int,
        ),
    ] = 2,
    profile: ProfileOpt = None,
    robots: RobotsOpt = None,
    sets: SetOpt = None,
    config: ConfigOpt = None,
    against: Annotated[
        str,
        typer.Option(
            "--against",
            help="ns3 (the source runs under ns-3, the profile's ns-3 counterpart), or "
            "parametric (the model itself: the method's own round trip).",
        ),
    ] = "ns3",
    ns3_profile: Annotated[
        str | None,
        typer.Option(
            "--ns3-profile",
            help="The ns-3 load profile the source runs under (default: the target profile's "
            "counterpart, nominal -> nominal-ns3), with the radio it is meant with, e.g. "
            "edge-ns3 (range-limited, faded links) against --profile nominal.",
        ),
    ] = None,
    method: Annotated[
        str, typer.Option("--method", help="Delay fit: mle (default) or moments.")
    ] = "mle",
    queue_model: Annotated[
        str | None,
        typer.Option(
            "--queue-model",
            help="The calibrated model's queue term D_q: none (default against ns3: ns-3's "
            "queueing is in its delays), paper or md1 (default against parametric: the "
            "target's own).",
        ),
    ] = None,
    plant: Annotated[
        bool, typer.Option("--plant", help="Run with the plant (default: communication only).")
    ] = False,
    json_out: JsonOpt = None,
    quiet: QuietOpt = False,
    plugins: PluginOpt = None,
) -> None:
    """Fit a parametric [channel] profile to ns-3, phase by phase.

    Example: carrynet calibrate S0 --seeds 5 --out s0-ns3.toml, then
    carrynet run S0 --config s0-ns3.toml
    """
    use_plugins(plugins)
    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {seeds}")
    if check < 0:
        raise ConfigError(f"--check must be 0 or more, got {check}")
    from carrynet.analysis.calibrate import METHODS
    from carrynet.experiments.calibration import (
        calibrate,
        check_calibratable,
        ns3_source,
        profile_toml,
    )
    from carrynet.net.channel import QUEUE_MODELS as QUEUE_LAWS
    from carrynet.net.episode import check_comm_only
    from carrynet.scenarios import scenario_config

    if against not in SOURCES:
        raise ConfigError(f"--against {against!r} is not one of {', '.join(SOURCES)}")
    if method not in METHODS:
        raise ConfigError(f"--method {method!r} is not one of {', '.join(METHODS)}")
    if queue_model is not None and queue_model not in QUEUE_LAWS:
        raise ConfigError(f"--queue-model {queue_model!r} is not one of {', '.join(QUEUE_LAWS)}")
    if queue_model is None and against == "ns3":
        queue_model = "none"
    check_output_file(out, "--out")
    check_output_file(json_out, "--json", dash_ok=True)
    overrides = parse_sets(sets)
    target = scenario_config(scenario, n_robots=robots, profile=profile, overrides=overrides,
                             config_file=config)  # fmt: skip
    check_calibratable(target)
    if ns3_profile is not None and against != "ns3":
        raise ConfigError("--ns3-profile needs --against ns3")
    source = target if against == "parametric" else ns3_source(target, overrides, ns3_profile)
    check_comm_only(source, not plant)  # ns-3 installed, its options, the MAC: before any work
    cal = calibrate(source, target, list(range(seeds)), list(range(seeds, seeds + check)),
                    comm_only=not plant, method=method, queue_model=queue_model,
                    notify=None if quiet else lambda m: say(f"carrynet: {m}"))  # fmt: skip
    what = (f"{scenario} at N={target.n_robots}, target profile {target.channel.profile!r}, "
            f"fitted on {against}" + (" (profile " + repr(source.channel.profile) + ")"
                                      if against == "ns3" else "")
            + (", with the plant" if plant else ", communication only"))  # fmt: skip
    out.write_text(profile_toml(cal.fit, cal.target, _header(cal, what)))
    if json_out is not None:
        _json(cal, json_out)
    if json_out != "-":
        _print(cal)
    if not quiet:
        say(f"carrynet: wrote {out}; run it with carrynet run {scenario} --config {out}")


def register(app: typer.Typer) -> None:
    app.command("calibrate")(calibrate_cmd)
