"""The closed form of the communication layer: per-phase and whole-mission delay law, loss,
``C_comm``, ``J_rate``, ``J_D`` and ``J_combined`` with no Monte Carlo, the FF+PI controller's
steady state, and the oracle schedule (``docs/model.md`` §9; ``carrynet analyze``).

Layering: this package sits below :mod:`carrynet.net` (the oracle sampling policy,
:mod:`carrynet.net.oracle`, computes its periods here), so it imports only the configuration,
the profiles and the errors; the few model formulas it needs are restated in
:mod:`carrynet.analysis.model` and tested against the network's.
"""

from carrynet.analysis.closed_form import Result, check_supported
from carrynet.analysis.oracle import oracle_period_s, oracle_periods_s, phase_costs
from carrynet.analysis.steady_state import ffpi_steady_states
from carrynet.analysis.summary import Analysis, analyze

__all__ = [
    "Analysis",
    "Result",
    "analyze",
    "check_supported",
    "ffpi_steady_states",
    "oracle_period_s",
    "oracle_periods_s",
    "phase_costs",
]
