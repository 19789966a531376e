"""carrynet: communications-control co-design for cooperative multi-robot transport.

>>> import carrynet
>>> res = carrynet.run("S2", profile="harsh", seed=1, comm_only=True)  # doctest: +SKIP
"""

__version__ = "0.1.0"

from carrynet.api import RunResult, run, run_config  # noqa: E402
from carrynet.config import RunConfig  # noqa: E402
from carrynet.experiments.scenarios import scenario_config  # noqa: E402
from carrynet.experiments.study import reproduce, sweep  # noqa: E402

__all__ = [
    "RunConfig",
    "RunResult",
    "__version__",
    "reproduce",
    "run",
    "run_config",
    "scenario_config",
    "sweep",
]
