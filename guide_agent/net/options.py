"""Command-line options every Zenoh process of the guide task shares (docs/interfaces.md), apart
from ``cli.py`` so that a subcommand's module never imports the command that wires it (imports
run one way: cli -> subcommands -> options -> transport).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from guide_agent.net.transport import DEFAULT_LISTEN, ZenohOptions

#: Where a leaf process (sim, dialogue) listens by default: loopback, any free port.
LEAF_LISTEN = "tcp/127.0.0.1:0"


def add_zenoh_arguments(parser: argparse.ArgumentParser, *, default_listen: str | None) -> None:
    """The options every Zenoh command shares (docs/interfaces.md)."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--robot", default="guide", help="robot id: keys live under guide/ROBOT/")
    g.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {default_listen or 'none'})",
    )
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint of a peer or router to connect to (repeatable)",
    )
    g.add_argument(
        "--mode",
        choices=("peer", "client"),
        default="peer",
        help="peer (default) or client of a Zenoh router (guide-agent router); a client waits "
        "for its router at start and follows it when it restarts",
    )
    g.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a json5 Zenoh configuration (endpoint options still apply on top)",
    )
    parser.set_defaults(_default_listen=default_listen)


def zenoh_options(args: argparse.Namespace) -> ZenohOptions:
    listen = (
        args.listen
        if args.listen is not None
        else ([args._default_listen] if args._default_listen else [])
    )
    mode = getattr(args, "mode", "peer")
    if mode == "client":
        listen = []  # a client only connects
    return ZenohOptions(
        listen=tuple(listen),
        connect=tuple(args.connect),
        config_file=args.zenoh_config,
        mode=mode,
    )


def connect_options(args: argparse.Namespace) -> ZenohOptions:
    """Zenoh options of a process that joins a running agent: connect to the default endpoint
    when told neither where to listen nor where to connect."""
    options = zenoh_options(args)
    if not options.connect and args.listen is None and args.zenoh_config is None:
        options = ZenohOptions(
            listen=options.listen,
            connect=(DEFAULT_LISTEN,),
            config_file=options.config_file,
            mode=options.mode,
        )
    return options
