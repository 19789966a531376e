"""The subprocess of :func:`carrynet.render.render_video`: ``python -m carrynet.render JSON``
renders in a fresh interpreter (with the ``MUJOCO_GL`` of its environment) and prints the
path written."""

from __future__ import annotations

import json
import sys

from carrynet.render.video import render_here

if __name__ == "__main__":
    _kw = json.loads(sys.argv[1])
    print(render_here(_kw.pop("scenario"), **_kw))
