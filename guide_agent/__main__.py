"""``python -m guide_agent``: the same as the ``guide-agent`` command."""

from guide_agent.cli import entry

if __name__ == "__main__":  # the grid builders' spawned workers import this module again
    entry()
