"""``python -m guide_agent``: the same as the ``guide-agent`` command."""

import sys

from guide_agent.cli import main

if __name__ == "__main__":  # the grid builders' spawned workers import this module again
    sys.exit(main())
