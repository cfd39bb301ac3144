"""``guide-agent``: the supervisor, its simulated world and dialogue, and the end-to-end demo."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys

#: subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("guide_agent.task.command", "the supervisor: the behaviour tree, talking over Zenoh"),
    "sim": ("guide_agent.sim.command", "simulated perception, navigation and gestures"),
    "dialogue": ("guide_agent.dialogue.command", "a simulated visitor (scripted or typed)"),
    "demo": ("guide_agent.demo", "agent, sim and dialogue as processes; one scripted task"),
    "kiosk": ("guide_agent.kiosk.command", "the visitor kiosk and operator web pages"),
    "replay": ("guide_agent.recording.replay", "the timeline of a recorded task (MCAP file)"),
    "router": ("guide_agent.net.router", "a Zenoh router between the robot and remote screens"),
    "ros2": ("guide_agent.ros2.command", "a ROS 2 robot (Nav2, tracker, speech, RViz) as world"),
}


#: Commands with a job to finish, which exit 130 or 143 when a signal cuts them short (servers
#: exit 0: a stop is how they end).
JOBS = frozenset({"dialogue", "demo"})


def _schema(_: argparse.Namespace) -> int:
    from pydantic import BaseModel

    from guide_msgs import messages

    models: list[type[BaseModel]] = [
        *messages.WIRE_MODELS,
        messages.PlanRequest,
        messages.PlanResult,
    ]
    print(json.dumps({m.__name__: m.model_json_schema() for m in models}, indent=2))
    return 0


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only ``command``'s module is imported (to add its options), so
    ``guide-agent kiosk`` never loads the planner's mesh libraries, nor ``--help`` anything.

    Each subcommand lives in its own module and exposes ``add_arguments(parser)`` and
    ``run(args) -> int``; this file only wires them. Bad input exits 2 with one line on stderr.
    """
    parser = argparse.ArgumentParser(prog="guide-agent", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    p = sub.add_parser("schema", help="print the JSON Schemas of the Zenoh messages")
    p.set_defaults(_run=_schema)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The subcommand named on the command line (the first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: list[str] | None = None) -> int:
    """The ``guide-agent`` command: 0 on success and when a server is stopped by SIGINT or
    SIGTERM, 2 on bad input (one line), what the subcommand says otherwise (docs/interfaces.md)."""
    from guide_agent.signals import stop_on_signals

    # first: a signal during the imports below must not raise half-way through one
    with stop_on_signals() as stopped:
        words = sys.argv[1:] if argv is None else argv
        parser = build_parser(_command_of(words))
        args = parser.parse_args(words)
        logging.basicConfig(
            level=logging.DEBUG if args.verbose else logging.INFO,
            format="%(asctime)s %(levelname).1s %(name)s: %(message)s",
            stream=sys.stderr,
        )
        if stopped.is_set():  # before the command began: a job was cut short, a server stopped
            return stopped.exit_code() if args.command in JOBS else 0
        try:
            return int(args._run(args))
        except KeyboardInterrupt:
            return 130
        except (ValueError, OSError) as exc:  # bad input: one line, exit 2, never a traceback
            print(f"guide-agent {args.command}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2


def entry() -> None:
    """The process: :func:`main`, then out without Python's finalisation.

    Every command has closed its Zenoh sessions, stopped its children and closed its files when
    :func:`main` returns. What is left are the Zenoh runtime's own native threads, which outlive
    a closed session; Python's finalisation ends any thread that asks for the interpreter then
    (``pthread_exit``), and such a thread unwinding through the binding's frames aborts the
    process ("FATAL: exception not rethrown", exit 134: seen on about 1 kiosk stop in 80).
    With nothing left to finalise, the process ends here instead."""
    code = main()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
