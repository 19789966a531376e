"""The shape of ``manifest.json``: what a store's readers may rely on before they use it. A
manifest that is JSON but of the wrong shape (``tables`` a list, ``sessions: 5``, ``binding:
"x"``) is one line naming the key, never an internal error deep in a reader; a directory
whose manifest has none of a store's keys (``{}``) is not a store."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from carrynet.errors import ConfigError
from carrynet.store.paths import shown

#: The manifest's keys with the JSON types a study writes (None: null allowed).
_TYPES: dict[str, tuple[type, ...]] = {
    "binding": (dict,),
    "sessions": (list,),
    "mixed": (list,),
    "tables": (dict,),
    "quarantined": (dict,),
    "status": (str,),
    "seeds": (list,),
    "experiments": (dict, list),
    "scenarios": (dict, list),
    "overrides": (dict,),
    "plugins": (list,),
    "command": (dict, list, str),
    "started": (str,),
    "finished": (str, type(None)),
    "carrynet_version": (str,),
}
#: Keys every manifest a study wrote has (any one of them makes it a store's manifest).
STORE_KEYS = ("status", "binding", "sessions", "started", "carrynet_version", "seeds")
_JSON = {dict: "an object", list: "a list", str: "a string", int: "a number",
         float: "a number", bool: "true or false", type(None): "null"}  # fmt: skip


def _json_name(v: Any) -> str:
    return _JSON.get(type(v), type(v).__name__)


def manifest_problem(data: Any, *, store_keys: bool = True) -> str | None:
    """Why ``data`` (the parsed manifest) is not of a manifest's shape, or None;
    ``store_keys``: it must also have one of :data:`STORE_KEYS` (``{}`` is no store's)."""
    if not isinstance(data, dict):
        return f"is {_json_name(data)}, not a JSON object"
    if store_keys and not any(k in data for k in STORE_KEYS):
        return "has none of a store manifest's keys (" + ", ".join(STORE_KEYS) + ")"
    for key, types in _TYPES.items():
        if key in data and not isinstance(data[key], types):
            want = " or ".join(dict.fromkeys(_JSON[t] for t in types))
            return f"has {key!r} as {_json_name(data[key])}, not {want}"
    for i, s in enumerate(data.get("sessions") or []):
        if not isinstance(s, dict):
            return f"has sessions[{i}] as {_json_name(s)}, not an object"
    for name, sha in (data.get("tables") or {}).items():
        if not isinstance(sha, str):
            return f"has tables[{name!r}] as {_json_name(sha)}, not a string"
    return None


def check_manifest(data: Any, path: Path, *, store_keys: bool = True) -> dict[str, Any]:
    """``data`` when it is of a manifest's shape (:func:`manifest_problem`), else a one-line
    ConfigError naming the file and the key (exit 2: not a store carrynet can use)."""
    why = manifest_problem(data, store_keys=store_keys)
    if why is not None:
        raise ConfigError(
            f"{shown(path)} {why}: not a carrynet store's manifest (edited or written by "
            "something else); use another --out, or restore the file"
        )
    return data
