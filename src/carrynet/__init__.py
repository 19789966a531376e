"""carrynet: communications-control co-design for cooperative multi-robot transport.

>>> import carrynet
>>> res = carrynet.run("S2", profile="harsh", seed=1, comm_only=True)  # doctest: +SKIP
"""

from carrynet._version import __version__
from carrynet.api import RunResult, run, run_config
from carrynet.config import RunConfig
from carrynet.cosim import Plants
from carrynet.experiments.study import reproduce, sweep
from carrynet.scenarios import scenario_config

__all__ = [
    "Plants",
    "RunConfig",
    "RunResult",
    "__version__",
    "reproduce",
    "run",
    "run_config",
    "scenario_config",
    "sweep",
]
