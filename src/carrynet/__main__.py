"""``python -m carrynet``: the same as the ``carrynet`` command."""

from carrynet._entry import main

main()
