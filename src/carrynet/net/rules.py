"""The rules a part keeps (:data:`RULES`, checked by :mod:`carrynet.net.checkpart`) and the
error that names the rule a part breaks; :func:`check_constants` also runs on every run's
parts (:func:`carrynet.net.episode.prepare`), so that a broken part is a configuration error
naming its rule, never an internal error."""

from __future__ import annotations

from typing import Any

from carrynet.errors import ConfigError
from carrynet.net.compiled import pack
from carrynet.parts import Part

RULES = {
    "interface": "has the methods of its kind; compiled is an @njit function or None",
    "defaults": "the default configuration naming it resolves",
    "constants": "constants(params, cfg) returns a typing.NamedTuple of numbers",
    "compiled-signature": "its compiled form compiles with the documented signature",
    "returns": "its plain-Python form returns what the documented signature says",
    "agrees": "a short episode gives the same packets compiled and in plain Python",
}


class PartError(ConfigError):
    """A part that breaks a rule: ``"<part> breaks rule '<rule>' (<what it says>): why"``."""

    def __init__(self, part: Part, rule: str, why: str) -> None:
        super().__init__(f"{part.label} breaks rule {rule!r} ({RULES[rule]}): {why}")
        self.rule = rule


def check_constants(part: Part, consts: Any) -> None:
    """Rule ``constants`` on what ``constants(params, cfg)`` returned."""
    if not (isinstance(consts, tuple) and hasattr(type(consts), "_fields")):
        raise PartError(
            part, "constants",
            f"it returned a {type(consts).__name__}, not a NamedTuple; declare "
            "class MyConsts(typing.NamedTuple) with a typed field per number and return that",
        )  # fmt: skip
    try:
        pack(consts)
    except (TypeError, ValueError) as exc:
        raise PartError(part, "constants", str(exc)) from None
