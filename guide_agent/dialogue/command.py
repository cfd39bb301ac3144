"""``guide-agent dialogue``: the simulated visitor as a process, scripted or typed."""

from __future__ import annotations

import argparse
import sys
import time

from guide_agent.dialogue.interactive import run_interactive
from guide_agent.dialogue.scripted import ScriptedDialogue, check_answers
from guide_agent.places import PlaceMatcher
from guide_msgs.keys import Keys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from guide_agent.net.options import LEAF_LISTEN, add_zenoh_arguments

    parser.add_argument(
        "scenario",
        nargs="?",
        default=None,
        metavar="SCENARIO",
        help="scenario name or folder: what the visitor types is matched to its destinations "
        "(titles, aliases, typos) before it is sent; without it, sent as typed",
    )
    parser.add_argument(
        "--destination",
        action="append",
        default=[],
        metavar="TEXT",
        help="a destination to ask for, in the visitor's words (repeatable: asked in turn)",
    )
    parser.add_argument(
        "--answer",
        action="append",
        default=[],
        metavar="ANSWER",
        help="next scripted answer (repeatable; check_seen defaults to seen, ask_to_follow to yes)",
    )
    parser.add_argument("--visitor-id", default="visitor", help="the visitor's id")
    parser.add_argument(
        "--interactive", action="store_true", help="read destinations and answers from the keyboard"
    )
    parser.add_argument(
        "--timeout-s",
        type=float,
        default=300.0,
        metavar="T",
        help="give up waiting for the results after T seconds (default 300)",
    )
    add_zenoh_arguments(parser, default_listen=LEAF_LISTEN)


def _matcher(scenario: str | None) -> PlaceMatcher | None:
    """The places of ``scenario`` (None: none given); a bad scenario is a one-line ValueError."""
    if scenario is None:
        return None
    from svp.errors import SvpError
    from svp.scenario import load_scenario

    try:
        return PlaceMatcher.from_scenario(load_scenario(scenario))
    except SvpError as exc:
        raise ValueError(str(exc).splitlines()[0]) from None


def run(args: argparse.Namespace) -> int:
    """``guide-agent dialogue``: exit 0 when every request succeeded, 1 otherwise, 130 or 143
    when SIGINT or SIGTERM cut it short."""
    from guide_agent.net.options import connect_options
    from guide_agent.net.transport import open_session
    from guide_agent.signals import sigterm_as_keyboard_interrupt, stop_on_signals

    if not args.interactive and not args.destination:
        raise ValueError("give at least one --destination NAME, or --interactive")
    if not args.timeout_s > 0.0:
        raise ValueError("--timeout-s must be > 0")
    check_answers(args.answer)
    matcher = _matcher(args.scenario)
    keys = Keys(args.robot)
    session = open_session(connect_options(args))
    try:
        if args.interactive:
            # SIGTERM ends the keyboard loop as Ctrl-C does, so the session still gets closed
            with sigterm_as_keyboard_interrupt():
                return run_interactive(
                    session=session, keys=keys, visitor_id=args.visitor_id, matcher=matcher
                )
        dialogue = ScriptedDialogue(
            session=session,
            keys=keys,
            requests=args.destination,
            answers=args.answer,
            visitor_id=args.visitor_id,
            on_line=lambda line: print(line, flush=True),
            matcher=matcher,
        )
        with stop_on_signals() as stopped:
            dialogue.start()
            deadline = time.monotonic() + args.timeout_s
            while not stopped.is_set() and time.monotonic() < deadline:
                if dialogue.finished(0.1):
                    break
            dialogue.stop()
        results = dialogue.results
        if dialogue.error:
            print(f"dialogue: {dialogue.error}", file=sys.stderr)
        elif len(results) + len(dialogue.unmatched) < len(args.destination) and not (
            stopped.is_set()
        ):
            print(
                f"dialogue: {len(results)} of {len(args.destination)} results after "
                f"{args.timeout_s:g} s",
                file=sys.stderr,
            )
        ok = len(results) == len(args.destination) and all(
            r.outcome == "succeeded" for r in results
        )
        return stopped.exit_code(0 if ok else 1)  # cut short by a signal: 130 or 143
    finally:
        session.close()
