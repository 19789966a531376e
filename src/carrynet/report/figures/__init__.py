"""The report's figures: each a function ``StoreReader -> Figure`` that reads the result store only.

The paper's figures (§V, labels in :data:`FIGURES`) plus a few beyond it (payload path,
cumulative airtime, delay per phase, scalability with round-robin). Time series are the mean
over seeds with a 95 % t-band; bars carry the 95 % intervals of ``summary.parquet``. A figure
whose data the store lacks raises :class:`NotAvailable` (for example the plant figures of a
communication-only store).

Modules: :mod:`.timeseries` (over mission time), :mod:`.bars` (per-scenario statistics),
:mod:`.distributions` (box plots, violins), :mod:`.sweeps` (sensitivity, scalability),
:mod:`.studies` and :mod:`.rotation` (the studies beyond the paper) and
:mod:`.common` (what they share, rendering and saving).
"""

from __future__ import annotations

from carrynet.report.figures.bars import (
    fig_ccomm_breakdown,
    fig_fairness,
    fig_harsh,
    fig_overall,
    fig_stability,
    fig_tx,
)
from carrynet.report.figures.common import COMM_ONLY, FigureSpec, NotAvailable, render, save
from carrynet.report.figures.distributions import fig_delay_phase, fig_imb_box
from carrynet.report.figures.ns3 import fig_ns3_cdf, fig_ns3_phases, fig_ns3_ts
from carrynet.report.figures.rotation import fig_fairness_n, fig_fairness_stints, fig_t_rot
from carrynet.report.figures.studies import (
    fig_burst,
    fig_clock,
    fig_event,
    fig_handover,
    fig_handover_state,
    fig_oracle,
)
from carrynet.report.figures.sweeps import SENSITIVITY_PANELS, fig_scalability, fig_sensitivity
from carrynet.report.figures.switches import fig_jimb
from carrynet.report.figures.timeseries import (
    fig_airtime,
    fig_ccomm_time,
    fig_dhat,
    fig_path,
    fig_ts,
)

#: Figures of the studies beyond the paper; the report shows those whose study is in the store.
STUDY_FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("study_burst", "Bursty loss", "carrynet study burst", fig_burst),
    FigureSpec(
        "study_handover",
        "Fairness against loss with slot negotiation",
        "carrynet study handover",
        fig_handover,
    ),  # fmt: skip
    FigureSpec("study_clock", "Clock offset", "carrynet study clock", fig_clock),
    FigureSpec("study_oracle", "FF+PI against the oracle", "carrynet study oracle", fig_oracle),
    FigureSpec(
        "study_fairness",
        "Jain against N by leadership policy",
        "carrynet study fairness",
        fig_fairness_n,
    ),  # fmt: skip
    FigureSpec(
        "study_fairness_stints",
        "Fairness against leadership stints",
        "carrynet study fairness",
        fig_fairness_stints,
    ),  # fmt: skip
    FigureSpec("study_t_rot", "Jain against T_rot, run to run", "carrynet study t_rot", fig_t_rot),
    FigureSpec(
        "study_handover_state",
        "Controller state at a change of leader (S2 vs S1)",
        "carrynet study handover_state",
        fig_handover_state,
    ),  # fmt: skip
    FigureSpec(
        "study_event",
        "Event-triggered sampling against FF+PI and fixed",
        "carrynet study event",
        fig_event,
    ),  # fmt: skip
    FigureSpec(
        "study_ns3_cdf",
        "Delay CDFs: parametric model against ns-3, per phase",
        "carrynet study ns3",
        fig_ns3_cdf,
    ),  # fmt: skip
    FigureSpec(
        "study_ns3_phases",
        "Per phase: parametric model against ns-3",
        "carrynet study ns3",
        fig_ns3_phases,
    ),  # fmt: skip
    FigureSpec(
        "study_ns3_ts", "T_s(t): parametric model against ns-3", "carrynet study ns3", fig_ns3_ts
    ),  # fmt: skip
)

FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("ts_time", "Sampling period T_s(t)", "Fig. ts-time (§V-A)", fig_ts),
    FigureSpec("delay", "Delay estimate D_hat(t)", "Fig. delay (§V-B)", fig_dhat),
    FigureSpec("force_imb", "Force imbalance around a switch", "Fig. force-imb (§V-B)", fig_jimb),
    FigureSpec("imb_boxplot", "Normalised imbalance peaks", "Fig. imb-boxplot (§V-B)", fig_imb_box),
    FigureSpec(
        "comm_cost_breakdown", "C_comm breakdown", "Fig. comm-cost (a) (§V-C)", fig_ccomm_breakdown
    ),
    FigureSpec("comm_cost_time", "C_comm over time", "Fig. comm-cost (b) (§V-C)", fig_ccomm_time),
    FigureSpec("tx_counts", "Leader transmissions", "Fig. tx-counts (§V-D)", fig_tx),
    FigureSpec("fairness", "Airtime fairness", "Fig. fairness-metrics (§V-D)", fig_fairness),
    FigureSpec("overall", "J_combined and loss rate", "Fig. overall-metrics (§V-E)", fig_overall),
    FigureSpec("harsh", "Nominal vs harsh", "Fig. harsh-comparison (§V-H)", fig_harsh),
    FigureSpec("sensitivity", "Sensitivity of S2", "Fig. sensitivity (§V-I)", fig_sensitivity),
    FigureSpec("stability", "Stability V_ss", "Fig. stability (§V-J)", fig_stability),
    FigureSpec("payload_path", "Payload path", "beyond the paper", fig_path),
    FigureSpec("airtime", "Cumulative airtime per robot", "beyond the paper", fig_airtime),
    FigureSpec("delay_phase", "Delay per channel phase", "beyond the paper", fig_delay_phase),
    FigureSpec(
        "scalability", "Scalability (S2 vs S2-RR)", "Table scalability (§V-G)", fig_scalability
    ),
)

__all__ = [
    "COMM_ONLY",
    "FIGURES",
    "STUDY_FIGURES",
    "SENSITIVITY_PANELS",
    "FigureSpec",
    "NotAvailable",
    "fig_airtime",
    "fig_ccomm_breakdown",
    "fig_ccomm_time",
    "fig_delay_phase",
    "fig_dhat",
    "fig_fairness",
    "fig_harsh",
    "fig_imb_box",
    "fig_jimb",
    "fig_overall",
    "fig_path",
    "fig_scalability",
    "fig_sensitivity",
    "fig_stability",
    "fig_ts",
    "fig_tx",
    "render",
    "save",
]
