"""The co-simulation: network -> per-robot commands -> plant -> metrics.

One module per concept; the names below are the public API (``carrynet.cosim.cosimulate``):

- :mod:`carrynet.cosim.runner`: :func:`cosimulate`, which loop runs a configuration
  (communication only, open loop, closed loop compiled or plain, ns-3);
- :mod:`carrynet.cosim.commands`: which command each robot applies and its age
  (:func:`robot_commands`, [A4], [A12]);
- :mod:`carrynet.cosim.loop`: the plain closed loop (:class:`ClosedLoop`, the reference) and
  the result of every loop (:class:`CoSimResult`);
- :mod:`carrynet.cosim.plants`: the compiled plants a caller keeps across runs
  (:class:`Plants`, one per worker; nothing is cached in a module);
- :mod:`carrynet.cosim.output`: the summary metrics and the time series of a result
  (:func:`summarize`, :func:`trace_columns`).

Importing this package imports no MuJoCo: the physics side (building a plant, the compiled
closed loop) is imported when a run with the plant first needs it, so a communication-only run
never loads the simulator.
"""

from __future__ import annotations

from carrynet.cosim.commands import newest_generation_s, robot_commands
from carrynet.cosim.loop import ClosedLoop, CoSimResult
from carrynet.cosim.output import received_state_errors, summarize, trace_columns
from carrynet.cosim.plants import Plants
from carrynet.cosim.runner import cosimulate, start_positions_m
from carrynet.net.view import PlantView
from carrynet.physics.trace import PlantDiverged, PlantTrace

__all__ = [
    "ClosedLoop",
    "CoSimResult",
    "PlantDiverged",
    "PlantTrace",
    "PlantView",
    "Plants",
    "cosimulate",
    "newest_generation_s",
    "received_state_errors",
    "robot_commands",
    "start_positions_m",
    "summarize",
    "trace_columns",
]
