"""Policies to compare a learned one against, run on the environment's own outputs."""

from __future__ import annotations

import numpy as np

from carrynet.config import RunConfig
from carrynet.net.sampling import DelayAwareFFPI, FfpiParams, ffpi_tick


class FfpiPolicy:
    """The FF+PI controller (S1's) as an environment policy: fed the exact ``D_hat`` of each
    decision (``info["dhat_s"]``, nan before the first arrival), it returns the period FF+PI
    would, so an episode reproduces ``carrynet run S1`` with the same seed (tested).

    ``cfg``: the environment's configuration (``env.unwrapped.opts.cfg``); ``params`` the
    controller's gains (the defaults of ``sampling.params``)."""

    def __init__(self, cfg: RunConfig, params: FfpiParams | None = None) -> None:
        impl = DelayAwareFFPI()
        params = params or FfpiParams()
        self.consts = impl.constants(params, cfg)
        self.state0 = impl.initial_state(params, cfg)
        self.state = self.state0.copy()

    def reset(self) -> None:
        """Back to the controller's initial state (start of an episode)."""
        self.state = self.state0.copy()

    def __call__(self, info: dict) -> np.ndarray:
        """The next period ``(1,)`` s from ``info["t_s"]`` and ``info["dhat_s"]``."""
        t_s, dhat_s = float(info["t_s"]), float(info["dhat_s"])
        return np.array([ffpi_tick.py_func(t_s, dhat_s, self.state, self.consts)])
