"""``guide-agent``: the supervisor, its simulated world and dialogue, and the end-to-end demo.

Each subcommand lives in its own module and exposes ``add_arguments(parser)`` and
``run(args) -> int``; this file only wires them. Bad input exits 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys

from pydantic import BaseModel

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


def _schema(_: argparse.Namespace) -> int:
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
    ``guide-agent kiosk`` never loads the planner's mesh libraries, nor ``--help`` anything."""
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
    words = sys.argv[1:] if argv is None else argv
    parser = build_parser(_command_of(words))
    args = parser.parse_args(words)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname).1s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return int(args._run(args))
    except KeyboardInterrupt:
        return 130
    except (ValueError, OSError) as exc:  # bad input: one line, exit 2, never a traceback
        print(f"guide-agent {args.command}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
