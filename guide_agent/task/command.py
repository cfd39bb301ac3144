"""``guide-agent run SCENARIO``: the supervisor as a process, serving until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from guide_agent.net.transport import DEFAULT_LISTEN
from guide_agent.signals import stop_on_signals, stop_requested
from guide_agent.task.agent import GuideAgent
from guide_agent.task.config import config_from_args
from guide_agent.task.intake import RequestQueue
from guide_agent.task.ledger import LedgerError
from guide_agent.task.tree import build_tree, render
from guide_msgs.keys import Keys
from svp.errors import SvpError

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from guide_agent.net.options import add_zenoh_arguments

    parser.add_argument("scenario", help="scenario name (mall, lab) or folder")
    parser.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        metavar="K",
        help="divide every wait by K (match the sim's --time-scale)",
    )
    parser.add_argument(
        "--queue-size",
        type=int,
        default=8,
        metavar="N",
        help="requests that may wait while one is served (default 8)",
    )
    parser.add_argument(
        "--max-replans",
        type=int,
        default=2,
        metavar="N",
        help="re-plans when the visitor does not follow (default 2)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="AgentConfig as JSON (command-line options override it)",
    )
    parser.add_argument(
        "--cache-dir", type=Path, default=None, metavar="DIR", help="planner grid cache folder"
    )
    parser.add_argument(
        "--print-tree", action="store_true", help="print the behaviour tree and exit"
    )
    parser.add_argument(
        "--ledger",
        type=Path,
        default=None,
        metavar="FILE",
        help="the sqlite file where results survive a restart "
        "(default: $XDG_STATE_HOME/svp-guide/ledger-ROBOT.sqlite; one per robot)",
    )
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="write one MCAP file per task into DIR (Foxglove; guide-agent replay FILE)",
    )
    add_zenoh_arguments(parser, default_listen=DEFAULT_LISTEN)


def default_ledger_path(robot: str) -> Path:
    """Where ``guide-agent run`` keeps its ledger unless told: the user's state folder."""
    import os
    import re

    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "svp-guide" / f"ledger-{re.sub(r'[^A-Za-z0-9_.-]', '_', robot)}.sqlite"


def run(args: argparse.Namespace) -> int:
    """``guide-agent run SCENARIO``: serve until SIGINT/SIGTERM."""
    import sys

    from guide_agent.net.options import zenoh_options
    from guide_agent.net.transport import open_session

    try:
        config = config_from_args(args)
        from svp.planner import Planner
        from svp.scenario import load_scenario

        scenario = load_scenario(args.scenario)
        planner = Planner(scenario, cache_dir=args.cache_dir)
        if args.record is not None and not args.print_tree:
            from guide_agent.recording.recorder import prepare_directory

            prepare_directory(args.record)
    except (SvpError, ValueError, OSError) as exc:
        print(f"guide-agent run: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    keys = Keys(args.robot)
    if not args.print_tree:
        try:  # grids now, not on the first request (building them may take minutes)
            log.info("loading the planner's grids for %s", scenario.name)
            if not stop_requested():
                planner.prepare()  # grids, route graph, ray caster: not on the first request
        except (SvpError, ValueError, OSError) as exc:
            print(f"guide-agent run: error: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2
    if args.print_tree:  # the tree is built from the configuration alone: no session needed
        print(render(build_tree(config=config, queue=RequestQueue(config.queue_size))))
        return 0
    ledger_path = args.ledger or default_ledger_path(args.robot)
    with stop_on_signals() as stop, open_session(zenoh_options(args)) as session:
        try:
            agent = GuideAgent(
                scenario=scenario,
                session=session,
                keys=keys,
                planner=planner,
                config=config,
                ledger_path=ledger_path,
            )
        except LedgerError as exc:
            print(f"guide-agent run: error: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2
        log.info("result ledger: %s", ledger_path)
        recorder = None
        if args.record is not None:  # listens before the agent speaks, stops after it
            from guide_agent.recording.recorder import start_recorder

            recorder = start_recorder(
                session=session, keys=keys, scenario=scenario, directory=args.record
            )
        agent.start()
        try:
            while not stop.wait(0.5):
                pass
        finally:
            agent.stop()
            if recorder is not None:
                recorder.stop()
    return 0
