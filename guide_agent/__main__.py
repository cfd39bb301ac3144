"""``python -m guide_agent``: the same as the ``guide-agent`` command."""

import sys

from guide_agent.cli import main

sys.exit(main())
