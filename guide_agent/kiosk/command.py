"""``guide-agent kiosk [SCENARIO] --port P``: the visitor page and the operator page, served
over HTTP, talking to the agent over Zenoh. Bad options are one-line ValueErrors (exit 2)."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from urllib.parse import urlsplit

from guide_agent.kiosk.app import KioskSettings, create_app
from guide_agent.kiosk.auth import check_host, read_token
from guide_agent.kiosk.desk import RESET_AFTER_S, TASK_TIMEOUT_S
from guide_agent.kiosk.floorplan import FloorMap
from guide_agent.kiosk.server import KioskServer
from guide_agent.kiosk.suggest import Places
from guide_agent.net.options import LEAF_LISTEN, add_zenoh_arguments, connect_options
from guide_agent.net.transport import open_session
from guide_agent.signals import stop_on_signals, stop_requested
from guide_msgs.keys import Keys
from svp.errors import SvpError
from svp.scenario import Scenario, load_scenario

log = logging.getLogger(__name__)

DEFAULT_PORT = 8080


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario",
        nargs="?",
        default=None,
        metavar="SCENARIO",
        help="scenario name or folder: suggestions while typing and the operator's map "
        "(without it the words go as typed and the map has no walls)",
    )
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"HTTP port (default {DEFAULT_PORT})"
    )
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1; any other needs --token or --token-file)",
    )
    parser.add_argument(
        "--token", default=None, metavar="T", help="every page and websocket requires T"
    )
    parser.add_argument(
        "--token-file", type=Path, default=None, metavar="FILE", help="the token, read from FILE"
    )
    parser.add_argument(
        "--reset-after-s",
        type=float,
        default=RESET_AFTER_S,
        metavar="S",
        help=f"the page shows the outcome S seconds, then resets (default {RESET_AFTER_S:g})",
    )
    parser.add_argument(
        "--task-timeout-s",
        type=float,
        default=TASK_TIMEOUT_S,
        metavar="S",
        help=f"give up on a request without a result after S s (default {TASK_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--visitor-id", default="visitor", help="the visitor's id in requests (default visitor)"
    )
    parser.add_argument(
        "--public-url",
        default=None,
        metavar="URL",
        help="where a phone on the building's network reaches this kiosk (e.g. "
        "http://10.0.0.5:8080): the route's phone page is then also shown as a QR code",
    )
    add_zenoh_arguments(parser, default_listen=LEAF_LISTEN)


def _scenario(name: str | None) -> Scenario | None:
    if name is None:
        return None
    try:
        return load_scenario(name)
    except SvpError as exc:
        raise ValueError(str(exc).splitlines()[0]) from None


def settings_from_args(args: argparse.Namespace) -> KioskSettings:
    """The app's settings from the command line; ValueError (one line) on a bad option."""
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be in 0..65535, not {args.port}")
    if not (math.isfinite(args.reset_after_s) and 0.0 <= args.reset_after_s <= 3600.0):
        raise ValueError("--reset-after-s must be in [0, 3600]")
    if not (math.isfinite(args.task_timeout_s) and args.task_timeout_s > 0.0):
        raise ValueError("--task-timeout-s must be > 0")
    if not 1 <= len(args.visitor_id) <= 128:
        raise ValueError("--visitor-id must be 1 to 128 characters")
    token = read_token(args.token, args.token_file)
    check_host(args.host, token)
    public_url = getattr(args, "public_url", None)
    if public_url is not None:
        parts = urlsplit(public_url)
        if parts.scheme not in ("http", "https") or not parts.netloc or parts.query:
            raise ValueError(
                f"--public-url must be http(s)://HOST[:PORT][/PATH], not {public_url!r}"
            )
    keys = Keys(args.robot)
    scenario = _scenario(args.scenario)
    return KioskSettings(
        keys=keys,
        places=None if scenario is None else Places.from_scenario(scenario),
        floor=None if scenario is None else FloorMap(scenario),
        token=token,
        visitor_id=args.visitor_id,
        reset_after_s=args.reset_after_s,
        task_timeout_s=args.task_timeout_s,
        public_url=public_url,
    )


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM: exit 0; 1 if the web server stops by itself."""
    settings = settings_from_args(args)
    session = open_session(connect_options(args))
    try:
        app = create_app(session=session, settings=settings)  # loads the building
        if stop_requested():
            return 0
        server = KioskServer(app, host=args.host, port=args.port)
        with stop_on_signals() as stopped:
            server.start()
            note = "  (pages need ?token=...)" if settings.token else ""
            print(f"kiosk: {server.url}/{note}", flush=True)
            print(f"operator: {server.url}/operator", flush=True)
            try:
                while not stopped.wait(0.5):
                    if not server.alive():
                        log.error("the web server stopped")
                        return 1
            finally:
                server.stop()
    finally:
        session.close()
    return 0
