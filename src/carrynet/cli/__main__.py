"""``python -m carrynet.cli``: the same as the ``carrynet`` command."""

import sys

from carrynet.cli import main

sys.exit(main())
