"""``python -m carrynet.cli``: the same as the ``carrynet`` command (``python -m carrynet``
also handles a Ctrl-C during the import)."""

from carrynet import interrupts
from carrynet.cli import main

interrupts.run_program(lambda: main)
