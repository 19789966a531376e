"""The subprocess of :func:`carrynet.render.render_video`: ``python -m carrynet.render JSON``
renders in a fresh interpreter (with the ``MUJOCO_GL`` of its environment) and prints the
path written."""

from __future__ import annotations

import json
import sys

from carrynet.errors import ConfigError
from carrynet.render.video import NO_CONTEXT_STATUS, NoContext, render_here


def _main() -> int:
    """Render; exit 0 with the path on stdout, else one line on stderr and the status:
    :data:`NO_CONTEXT_STATUS` when there is no offscreen GL context here, 2 for a mistake in
    the options, 1 for any other failure (its real cause)."""
    kw = json.loads(sys.argv[1])
    try:
        print(render_here(kw.pop("scenario"), **kw))
    except NoContext as exc:
        print(f"carrynet: no offscreen GL context: {exc}", file=sys.stderr)
        return NO_CONTEXT_STATUS
    except ConfigError as exc:
        print(f"carrynet: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the parent shows this one line as the cause
        print(f"carrynet: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main())
