"""``carrynet check-part PLUGIN [NAME]``: the rules of a part (:mod:`carrynet.net.checkpart`)
checked on the parts a plugin registers, one line per part on stdout; the first rule broken
is a one-line configuration error naming it (exit 2)."""

from __future__ import annotations

from typing import Annotated

import typer

from carrynet.errors import ConfigError


def check_part_cmd(
    plugin: Annotated[str, typer.Argument(help="The plugin: a .py file or a module name.")],
    name: Annotated[
        str | None, typer.Argument(help="One part it registers (default: all of them).")
    ] = None,
) -> None:
    """Check a plugin's parts: interface, defaults, NamedTuple constants, the compiled form's
    signature, what the plain-Python form returns, and a short episode compiled against
    plain Python (docs/extending.md).

    Example: carrynet check-part examples/slotted_aloha.py slotted_aloha
    """
    from carrynet.net.checkpart import check_part, find_part, parts_of
    from carrynet.plugins import label, load_plugin

    load_plugin(plugin)  # the cheap rules run as it registers its parts
    found = [find_part(name)] if name else parts_of(f"plugin {label(plugin)} (")
    if not found:
        raise ConfigError(f"check-part: {plugin} registers no part")
    for part in found:
        kept = check_part(part)
        typer.echo(f"{part.label}: ok ({', '.join(kept)})")


def register(app: typer.Typer) -> None:
    """Add ``check-part`` to the carrynet command line."""
    app.command("check-part")(check_part_cmd)
