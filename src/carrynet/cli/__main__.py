"""``python -m carrynet.cli``: the same as the ``carrynet`` command."""

from carrynet._entry import main

main()
