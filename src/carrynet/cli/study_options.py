"""The study options of a command, built once: :func:`study_options` reads every field of
:class:`~carrynet.experiments.options.StudyOptions` that the command declares (``--seeds``,
``--seed-start``, ``--comm-only``, ``--horizon-s``, ``--plugin``, ``--executor``, ``--jobs``,
``--retry-failed``, ``--traces``, ``--allow-mixed``, ``--dry-run``) from its parsed
parameters, loads the plugins and checks the executor, before any work. ``reproduce``,
``sweep``, ``study`` and ``optimize`` pass the object on; none of them names an option
again."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from carrynet.cli.common import check_executor, use_plugins

if TYPE_CHECKING:
    from carrynet.experiments.options import StudyOptions


def command_record(ctx: typer.Context, *, with_options: bool = True) -> dict[str, Any]:
    """The command as run, for the manifest and the lock: ``argv`` of this process, the
    command's name and (``with_options``) its parsed options."""
    out: dict[str, Any] = {"argv": list(sys.argv), "command": ctx.command_path}
    if with_options:
        out["options"] = {k: (str(v) if isinstance(v, Path) else v) for k, v in ctx.params.items()}
    return out


def study_options(ctx: typer.Context, *, with_options: bool = True, **fields: Any) -> StudyOptions:
    """The command's :class:`StudyOptions`: each field its parameter of the same name (the
    ``--plugin`` modules loaded), the command recorded (:func:`command_record`; without the
    parsed options unless ``with_options``, as ``optimize`` records it), ``fields``
    (``progress``, ``notify``, ...) last. The executor and ``--jobs`` are checked here (a
    one-line error, nothing created); the object checks the rest when it is made."""
    from carrynet.experiments.options import StudyOptions

    names = {f.name for f in dataclasses.fields(StudyOptions)} - {"plugins"}
    given = {k: v for k, v in ctx.params.items() if k in names}
    given["plugins"] = use_plugins(ctx.params.get("plugins"))
    check_executor(given.get("executor", "local"), given.get("jobs"))
    command = command_record(ctx, with_options=with_options)
    return StudyOptions(**given, command=command, **fields)
