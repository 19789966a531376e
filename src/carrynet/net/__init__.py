"""The communication layer as parts: channel and loss model, MAC, sampling and leadership
policies, the compiled event kernel and the plain reference loop.

Importing this package registers the built-in parts (through the same registries that users
register theirs in, :mod:`carrynet.parts`).
"""

import carrynet.net.oracle  # noqa: F401  (registers the oracle policy: needs carrynet.analysis)
from carrynet.net import (  # noqa: F401  (registers built-ins)
    checkpart,  # noqa: F401, E402  (checks users' parts as they register)
    event,
    leadership,
    loss,
    sampling,
)
from carrynet.net.mac import csma, negotiated, tdma  # noqa: F401  (registers built-ins)
