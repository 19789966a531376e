"""Loss models: whether a transmitted packet is erased, given its phase's erasure probability.

A loss model is registered by name with :func:`register_loss` (``channel.loss_model``), with
a frozen ``Params`` dataclass (``[channel.loss_params]``). Its ``compiled`` attribute is an
``@njit`` function ``erased(j, erase_u, p_phase, state, consts, draws) -> bool`` (or None for a
model that runs only in the reference loop, through its Python :meth:`LossModel.erased`):
``erase_u`` is the channel's uniform draw of packet ``j`` (stream ``erasure``), ``p_phase``
the erasure probability of its phase (``min(1, p_loss + extra)`` combined with the MAC's
independent loss), ``state`` a float64 array that persists over the run, ``draws`` the model's
own draws of packet ``j``.

Built-ins: ``bernoulli``, the paper's independent erasure (``erase_u < p_phase``), and
``gilbert_elliott``, bursty erasure at the same mean loss (``docs/model.md``, "Loss models").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net.compiled import NoConstants, python_form
from carrynet.net.lazyjit import njit
from carrynet.params import NoParams, Params, param
from carrynet.parts import Part, registry
from carrynet.rng import stream


@runtime_checkable
class LossModel(Protocol):
    Params: ClassVar[type[Params]]
    compiled: ClassVar[Callable[..., bool] | None]

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple: ...

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray:
        """``(S,)`` float64 state at the start of the run."""
        ...

    def draws(self, params: Params, cfg: RunConfig, capacity: int) -> np.ndarray:
        """``(capacity, K)`` float64 draws from the model's own named streams."""
        ...

    def erased(self, j: int, erase_u: float, p_phase: float, state: np.ndarray,
               consts: NamedTuple, draws: np.ndarray) -> bool: ...  # fmt: skip


class LossBase:
    """Defaults: no parameters, constants, state or draws; Python ``erased`` taken from the
    compiled function."""

    Params: ClassVar[type[Params]] = NoParams
    compiled: ClassVar[Callable[..., bool] | None] = None

    def constants(self, params: Params, cfg: RunConfig) -> NamedTuple:
        return NoConstants()

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray:
        return np.zeros(1)

    def draws(self, params: Params, cfg: RunConfig, capacity: int) -> np.ndarray:
        return np.zeros((capacity, 0))

    def erased(self, j, erase_u, p_phase, state, consts, draws) -> bool:
        if self.compiled is None:
            raise NotImplementedError(f"{type(self).__name__} must implement erased")
        return bool(python_form(type(self).compiled)(j, erase_u, p_phase, state, consts, draws))


@njit(cache=True)
def bernoulli_erased(j, erase_u, p_phase, state, c, draws):
    """Independent erasure: ``erase_u < p_phase``."""
    return erase_u < p_phase


class Bernoulli(LossBase):
    """The paper's erasure: every packet independently, with its phase's probability."""

    compiled = bernoulli_erased


@dataclass(frozen=True)
class GilbertElliottParams(Params):
    burst_packets: float = param(
        5.0, 1.0, None, doc="mean length of a burst of lost packets, 1/r (>= 1)"
    )


class GeConsts(NamedTuple):
    r: float  # P(bad -> good) per packet: 1 / burst_packets


def ge_transition(p_loss: float, burst_packets: float) -> tuple[float, float]:
    """Two-state chain with loss in the bad state only, at stationary loss ``p_loss`` and mean
    burst ``burst_packets``: ``r = 1/B`` (bad -> good) and ``p = L r / (1 - L)`` (good -> bad),
    so that ``p / (p + r) = L``. Feasible while ``p <= 1``, that is ``L <= B / (B + 1)``."""
    r = 1.0 / burst_packets
    if p_loss >= 1.0:
        return 1.0, 0.0
    return p_loss * r / (1.0 - p_loss), r


ge_transition_nb = njit(cache=True)(ge_transition)


@njit(cache=True)
def ge_erased(j, erase_u, p_phase, state, c, draws):
    """``state = [in the bad state, started]``. The first packet starts in the stationary
    law of its phase; each later one moves with the transition probabilities of its own
    phase (``p`` from that phase's mean loss, ``r`` fixed), then is lost iff the chain is bad.
    ``draws[0]`` is the packet's uniform of stream ``loss.gilbert_elliott``."""
    u = draws[0]
    p, r = ge_transition_nb(p_phase, 1.0 / c.r)
    if state[1] == 0.0:
        state[1] = 1.0
        state[0] = 1.0 if u < p_phase else 0.0
    elif state[0] == 1.0:
        state[0] = 0.0 if u < r else 1.0
    else:
        state[0] = 1.0 if u < p else 0.0
    return state[0] == 1.0


class GilbertElliott(LossBase):
    """Bursty erasure: a good state that loses nothing and a bad one that loses everything,
    at each phase's mean loss, with mean burst ``burst_packets``."""

    Params = GilbertElliottParams
    compiled = ge_erased

    def constants(self, params: GilbertElliottParams, cfg: RunConfig) -> GeConsts:
        return GeConsts(1.0 / params.burst_packets)

    def initial_state(self, params: Params, cfg: RunConfig) -> np.ndarray:
        return np.zeros(2)

    def draws(self, params: GilbertElliottParams, cfg: RunConfig, capacity: int) -> np.ndarray:
        return stream(cfg.seed, "loss.gilbert_elliott").random((capacity, 1))

    def check(self, params: GilbertElliottParams, p_phases: np.ndarray) -> None:
        """Every phase's mean loss must be reachable: ``L <= B / (B + 1)`` (or ``L = 1``)."""
        b = params.burst_packets
        bad = [p for p in p_phases if b / (b + 1.0) < p < 1.0]
        if bad:
            raise ConfigError(
                f"channel.loss_params.burst_packets={b:g} cannot give a phase's mean loss "
                f"{max(bad):.3g} (loss model 'gilbert_elliott'): allowed up to B/(B+1) = "
                f"{b / (b + 1):.3g}; use longer bursts"
            )


def register_loss(name: str, model: Any, *, replace: bool = False) -> Part:
    """Make ``model`` available as ``channel.loss_model = name``; ``replace``: see
    :func:`carrynet.net.mac.register_mac`."""
    return registry("loss").register(name, model, replace=replace)


register_loss("bernoulli", Bernoulli())
register_loss("gilbert_elliott", GilbertElliott())
