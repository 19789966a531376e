"""Loss models: whether a transmitted packet is erased, given its phase's erasure probability.

A loss model is registered by name with :func:`register_loss` (``channel.loss_model``), with
a frozen ``Params`` dataclass (``[channel.loss_params]``). Its ``compiled`` attribute is an
``@njit`` function ``erased(j, erase_u, p_phase, state, consts, draws) -> bool`` (or None for a
model that runs only in the reference loop, through its Python :meth:`LossModel.erased`):
``erase_u`` is the channel's uniform draw of packet ``j`` (stream ``erasure``), ``p_phase``
the erasure probability of its phase (``min(1, p_loss + extra)`` combined with the MAC's
independent loss), ``state`` a float64 array that persists over the run, ``draws`` the model's
own draws of packet ``j``.

Built-in: ``bernoulli``, the paper's independent erasure: ``erase_u < p_phase``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numba import njit

from carrynet.config import RunConfig
from carrynet.net.compiled import NoConstants, python_form
from carrynet.params import NoParams, Params
from carrynet.parts import Part, registry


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


def register_loss(name: str, model: Any) -> Part:
    """Make ``model`` available as ``channel.loss_model = name``."""
    return registry("loss").register(name, model)


register_loss("bernoulli", Bernoulli())
