"""Limits on one run's configuration that involve several sections: the evaluation window
inside the mission, and the size of a run (robots x plant steps, trace rows, packets) below
the bounds that keep it in memory. :class:`carrynet.config.RunConfig` checks them when it is
built, so they are refused before any work, in one line naming the settings."""

from __future__ import annotations

from typing import TYPE_CHECKING

from carrynet.errors import ConfigError

if TYPE_CHECKING:
    from carrynet.config import RunConfig

#: The largest run a configuration may ask for (docs/reliability.md): past these a run would
#: exhaust the memory of a machine rather than fail cleanly.
MAX_ROBOT_STEPS = 5 * 10**7  # n_robots x horizon_s / plant.timestep_s (default 800,000)
MAX_TRACE_ROWS = 10**7  # horizon_s / sim.trace_dt_s (default 20,000)
MAX_PACKETS = 10**7  # horizon_s / min(sampling.t_fixed_s, sampling.t_min_s) (default 9,091)


def check_sizes(cfg: RunConfig) -> None:
    """Refuse, before any work, an evaluation window outside the mission and a run larger
    than the bounds above (one-line :class:`ConfigError`, naming the settings)."""
    horizon = cfg.horizon_s
    m = cfg.metrics
    if m.window_end_s >= 0 and m.window_end_s > horizon:
        raise ConfigError(
            f"metrics.window_end_s={m.window_end_s:g} is past the end of the mission "
            f"({horizon:g} s = mission.n_segments x mission.segment_s); allowed up to "
            f"{horizon:g}, or -1 for the end"
        )
    if -1 < m.window_end_s < 0:
        raise ConfigError(
            f"metrics.window_end_s={m.window_end_s:g} must be below the end of the mission "
            "or -1 (the end of the mission)"
        )
    start, end = cfg.window_s
    if not start < end:
        raise ConfigError(
            f"metrics.window_start_s={start:g} must be below the end of the evaluation window "
            f"({end:g} s{'' if m.window_end_s >= 0 else ', the end of the mission'})"
        )
    sizes = (
        (cfg.n_robots * horizon / cfg.plant.timestep_s, MAX_ROBOT_STEPS,
         "n_robots x mission length / plant.timestep_s"),
        (horizon / cfg.sim.trace_dt_s, MAX_TRACE_ROWS, "mission length / sim.trace_dt_s"),
        (horizon / min(cfg.sampling.t_fixed_s, cfg.sampling.t_min_s), MAX_PACKETS,
         "mission length / min(sampling.t_fixed_s, sampling.t_min_s)"),
    )  # fmt: skip
    for value, bound, what in sizes:
        if value > bound:
            raise ConfigError(
                f"the run is too large: {what} = {value:.3g} exceeds {bound:.0e} (a "
                f"{horizon:g} s mission); shorten the mission (mission.n_segments, "
                "mission.segment_s) or coarsen the step"
            )
