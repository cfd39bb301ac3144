"""``guide-agent router``: a Zenoh router for a deployment across machines."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from guide_agent.net.transport import DEFAULT_LISTEN, ZenohOptions, open_session
from guide_agent.signals import stop_on_signals

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_LISTEN}; "
        "tcp/0.0.0.0:7447 or tls/... to reach other machines)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another router to connect to (repeatable; retried while this one runs)",
    )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a json5 Zenoh configuration: TLS, users, access control (docs/SECURITY.md); "
        "endpoint options still apply on top",
    )


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    listen = tuple(args.listen) if args.listen else (DEFAULT_LISTEN,)
    return ZenohOptions(
        listen=listen, connect=tuple(args.connect), config_file=args.zenoh_config, mode="router"
    )


def run(args: argparse.Namespace) -> int:
    """Route until SIGINT/SIGTERM; exit 2 with one line when the router cannot start.

    The robot's agent and sim run as peers on the robot; the dialogue screen, a kiosk in the hall
    and a remote operator are clients of a router (or peers that connect to it) over Wi-Fi. No
    router binary is on PyPI or Debian (docs/sources.md): this is zenoh-python in router mode, with
    its listen endpoints and the access-control and TLS configuration of docs/SECURITY.md passed
    with ``--zenoh-config``. Its own connect endpoints (another site's router) are retried for as
    long as it runs, like every session's (guide_agent/net/transport.py).
    """
    options = options_from_args(args)
    try:
        session = open_session(options)
    except Exception as exc:  # a bad config, a port in use: one line, no traceback
        print(f"guide-agent router: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    try:
        with stop_on_signals() as stop:
            log.info("router listening on %s", ", ".join(options.listen))
            print(f"router listening on {', '.join(options.listen)}", flush=True)
            while not stop.wait(0.5):  # short waits: the signal is seen at once
                pass
    finally:
        session.close()
    return 0
