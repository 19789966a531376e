"""A checker for parts, like gymnasium's ``check_env``: the rules a MAC, loss model, sampling
or leadership policy must keep, each a one-line :class:`PartError` naming the rule it breaks.

``carrynet check-part PLUGIN [NAME]`` runs :func:`check_part` on the parts a plugin registers;
every registration of a user's part runs the cheap rules (:func:`check_registration`), and every
run checks its parts' constants (:func:`check_constants`), so that a broken part is a
configuration error, never an internal error. The rules (:data:`RULES`):

- ``interface``: the methods of its kind exist, ``compiled`` is an ``@njit`` function or None;
- ``defaults``: the default configuration naming the part (its parameters' defaults) resolves;
- ``constants``: ``constants(params, cfg)`` returns a ``typing.NamedTuple`` of numbers (a plain
  tuple has no field names for the compiled kernel to rebuild);
- ``compiled-signature``: the compiled form compiles with its kind's documented signature;
- ``returns``: the plain-Python form returns what the signature says (arity, types, range);
- ``agrees``: a short episode (5 s, communication only) gives the same packets with the
  compiled form as with the plain-Python one.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from carrynet.config import RunConfig
from carrynet.errors import ConfigError
from carrynet.net import compiled as cc
from carrynet.net.leadership import DynamicLeadership
from carrynet.net.network import simulate_network
from carrynet.net.packets import DELIVERED, DROPPED, ERASED, TxContext
from carrynet.net.rules import PartError, check_constants
from carrynet.parts import CONFIG_KEYS, REGISTRIES, Part, add_registration_check, lookup
from carrynet.rng import stream

_METHODS = {
    "mac": ("constants", "draws", "transmit", "independent_loss", "airtime_s"),
    "loss": ("constants", "initial_state", "draws", "erased"),
    "sampling": (
        "tick_s",
        "initial_period_s",
        "min_period_s",
        "constants",
        "initial_state",
        "tick",
    ),  # fmt: skip
    "leadership": ("constants", "initial_state", "decide"),
}
_WRAPPERS: dict[str, Callable[[Callable, type], Any]] = {
    "mac": cc.mac_cfunc,
    "loss": cc.loss_cfunc,
    "sampling": cc.sampling_cfunc,
    "leadership": cc.leadership_cfunc,
}
#: The short episode of rule ``agrees`` (and of the other rules' configuration).
EPISODE = {"mission.n_segments": 1, "mission.segment_s": 5.0}


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:200]}"


def _is_schedule(part: Part) -> bool:
    return part.kind == "leadership" and not isinstance(part.impl, DynamicLeadership)


# ---- the rules ---------------------------------------------------------------------------------
def check_interface(part: Part) -> None:
    """Rule ``interface``."""
    if _is_schedule(part):
        if not callable(part.impl):
            raise PartError(part, "interface", "a schedule policy must be a function")
        return
    missing = [m for m in _METHODS[part.kind] if not callable(getattr(part.impl, m, None))]
    if missing:
        raise PartError(part, "interface", f"it lacks {', '.join(missing)}")
    fn = getattr(part.impl, "compiled", None)
    if fn is not None and not hasattr(fn, "py_func"):
        raise PartError(part, "interface", f"compiled is {fn!r}, not an @njit function")


def part_config(part: Part, extra: dict[str, Any] | None = None) -> RunConfig:
    """The default configuration naming ``part`` (rule ``defaults``), a 5 s mission."""
    section, field, _ = CONFIG_KEYS[part.kind]
    try:
        return RunConfig().with_overrides({f"{section}.{field}": part.name, **EPISODE,
                                           **(extra or {})})  # fmt: skip
    except ConfigError as exc:
        raise PartError(part, "defaults", str(exc)) from None


def _constants(part: Part, cfg: RunConfig) -> Any:
    section = getattr(cfg, CONFIG_KEYS[part.kind][0])
    params = getattr(section, CONFIG_KEYS[part.kind][2])
    consts = part.impl.constants(params, cfg)
    check_constants(part, consts)
    return params, consts


def check_compiled(part: Part, consts: Any) -> Any:
    """Rule ``compiled-signature``: the kernel's wrapper of the compiled form compiles."""
    fn = part.impl.compiled
    try:
        return _WRAPPERS[part.kind](fn, type(consts))
    except Exception as exc:  # noqa: BLE001 - numba's typing errors, of the user's code
        raise PartError(part, "compiled-signature", _first_line(exc)) from None


def _number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def check_returns(part: Part, cfg: RunConfig) -> None:
    """Rule ``returns``: call the plain-Python form on a few inputs of the documented kinds."""
    n = cfg.n_robots
    if _is_schedule(part):
        out = part.impl(5, n, cfg.leadership, stream(cfg.seed, "check.leadership"))
        a = np.asarray(out)
        if a.shape != (5,) or not np.issubdtype(a.dtype, np.integer):
            raise PartError(part, "returns", f"5 epochs gave {a.dtype} shape {a.shape}, "
                            "not (5,) integers")  # fmt: skip
        if a.size and (a.min() < 0 or a.max() >= n):
            raise PartError(part, "returns", f"a leader outside 0..{n - 1}: {a.tolist()}")
        return
    params, consts = _constants(part, cfg)
    impl, kind = part.impl, part.kind
    if kind == "mac":
        draws = np.asarray(impl.draws(params, cfg, 8), dtype=np.float64)
        if draws.ndim != 2 or draws.shape[0] != 8:
            raise PartError(part, "returns", f"draws(..., 8) has shape {draws.shape}, not (8, K)")
        slot_ns, frame_ns = round(cfg.frame.slot_s * 1e9), round(cfg.frame_s * 1e9)
        for j, t_ns in enumerate((0, 1_234_567, 50_000_000)):
            ctx = TxContext(t_ns, j % n, j, cfg.sampling.t_fixed_s, n, slot_ns, frame_ns,
                            cfg.frame_s)  # fmt: skip
            out = impl.transmit(ctx, consts, draws[j])
            if not (isinstance(out, tuple) and len(out) == 4):
                raise PartError(part, "returns", f"transmit returned {out!r}, not "
                                "(tx_s, access_s, post_s, status)")  # fmt: skip
            if not all(_number(v) for v in out[:3]) or not isinstance(out[3], (int, np.integer)):
                raise PartError(part, "returns", f"transmit returned {out!r}: three numbers "
                                "and an integer status")  # fmt: skip
            if int(out[3]) not in (DELIVERED, ERASED, DROPPED):
                raise PartError(part, "returns", f"status {out[3]} is not DELIVERED, ERASED "
                                "or DROPPED")  # fmt: skip
    elif kind == "sampling":
        if getattr(impl, "reads_plant", False) or impl.tick_s(params, cfg) is None:
            return  # needs a plant view, or never ticks
        for dhat in (np.nan, 0.03, 0.2):
            state = np.array(impl.initial_state(params, cfg), dtype=np.float64)
            p = impl.tick(0.1, dhat, state, consts)
            if not _number(p) or not np.isfinite(p) or p <= 0:
                raise PartError(part, "returns", f"tick(dhat_s={dhat}) returned {p!r}, not a "
                                "positive period in s")  # fmt: skip
    elif kind == "loss":
        draws = np.asarray(impl.draws(params, cfg, 4), dtype=np.float64)
        state = np.array(impl.initial_state(params, cfg), dtype=np.float64)
        out = impl.erased(0, 0.5, 0.1, state, consts, draws[0])
        if not isinstance(out, (bool, np.bool_)) and out not in (0, 1):
            raise PartError(part, "returns", f"erased returned {out!r}, not a bool")
    else:  # a dynamic leadership policy
        state = np.array(impl.initial_state(params, cfg), dtype=np.float64)
        out = impl.decide(1.0, 0, np.zeros(n), *cfg.window_s, state, consts)
        if not isinstance(out, (int, np.integer)) or not 0 <= out < n:
            raise PartError(part, "returns", f"decide returned {out!r}, not a robot 0..{n - 1}")


def check_agrees(part: Part, cfg: RunConfig) -> None:
    """Rule ``agrees``: the compiled and the plain loop give the same packets."""
    fast = simulate_network(cfg).to_frame()
    plain = simulate_network(cfg, force_reference=True).to_frame()
    if not fast.equals(plain):
        diff = (fast != plain) & ~(fast.isna() & plain.isna())
        rows = diff.any(axis=1)
        first = int(np.argmax(rows.to_numpy())) if rows.any() else -1
        raise PartError(
            part, "agrees",
            f"{int(rows.sum())} of {len(fast)} packets differ (the first at row {first}: "
            f"{fast.iloc[first].to_dict() if first >= 0 else len(plain)} compiled, "
            f"{plain.iloc[first].to_dict() if first >= 0 else ''} plain)",
        )  # fmt: skip


def check_part(part: Part, say: Callable[[str], None] = lambda s: None) -> list[str]:
    """Every rule on ``part``, in order; ``say`` is told each rule kept. Returns the rules
    kept; the first one broken raises its :class:`PartError`. What the part prints goes to
    stderr. An exception of the part's own code is a PartError of the rule being checked."""
    kept: list[str] = []
    with contextlib.redirect_stdout(sys.stderr):
        for rule, fn in _steps(part):
            try:
                fn()
            except PartError:
                raise
            except Exception as exc:  # noqa: BLE001 - the part's own code failed
                raise PartError(part, rule, _first_line(exc)) from None
            kept.append(rule)
            say(rule)
    return kept


def _steps(part: Part) -> list[tuple[str, Callable[[], Any]]]:
    cfg_box: list[RunConfig] = []
    consts_box: list[Any] = []

    def defaults() -> None:
        cfg_box.append(part_config(part))

    def constants() -> None:
        if not _is_schedule(part):
            consts_box.append(_constants(part, cfg_box[0])[1])

    def compiled() -> None:
        if getattr(part.impl, "compiled", None) is not None:
            check_compiled(part, consts_box[0])

    def agrees() -> None:
        if part.compiled and not getattr(part.impl, "reads_plant", False):
            check_agrees(part, cfg_box[0])

    return [
        ("interface", lambda: check_interface(part)),
        ("defaults", defaults),
        ("constants", constants),
        ("compiled-signature", compiled),
        ("returns", lambda: check_returns(part, cfg_box[0])),
        ("agrees", agrees),
    ]


def check_registration(part: Part) -> None:
    """The cheap rules, on every registration of a user's part (built-ins are tested):
    ``interface``, and ``constants`` when the default configuration resolves (a part may
    need settings of its own to build them; ``carrynet check-part`` then says so)."""
    if part.origin is None:
        return
    check_interface(part)
    if _is_schedule(part):
        return
    try:
        cfg = part_config(part)
        consts = part.impl.constants(getattr(getattr(cfg, CONFIG_KEYS[part.kind][0]),
                                             CONFIG_KEYS[part.kind][2]), cfg)  # fmt: skip
    except Exception:  # noqa: BLE001 - not this rule's business; check-part reports it
        return
    check_constants(part, consts)


def parts_of(origin_prefix: str) -> list[Part]:
    """The registered parts whose origin starts with ``origin_prefix``."""
    return [p for r in REGISTRIES.values() for p in r.registered()
            if p.origin is not None and p.origin.startswith(origin_prefix)]  # fmt: skip


def find_part(name: str) -> Part:
    """The part ``name`` of whichever kind has one (a ConfigError if none or several)."""
    kinds = [k for k, r in REGISTRIES.items() if name in r]
    if len(kinds) != 1:
        where = "no registry" if not kinds else f"several registries ({', '.join(kinds)})"
        raise ConfigError(f"check-part: {name!r} is in {where}")
    return lookup(kinds[0], name)


add_registration_check(check_registration)
