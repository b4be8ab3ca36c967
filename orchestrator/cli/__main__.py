"""``python -m orchestrator.cli``: the ``hector`` command (what tests and sweeps start)."""

from orchestrator.cli import main

main()
