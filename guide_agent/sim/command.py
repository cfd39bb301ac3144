"""``guide-agent sim SCENARIO``: its command-line options and the process that serves the world.

Bad values are one-line ValueErrors, which ``guide_agent.cli`` turns into exit 2.
"""

from __future__ import annotations

import argparse

from pydantic import ValidationError

from guide_agent.net.options import LEAF_LISTEN, add_zenoh_arguments, connect_options
from guide_agent.net.transport import open_session
from guide_agent.signals import stop_on_signals, stop_requested
from guide_agent.sim.config import WorldConfig, load_navgrid, load_scenario_or_fail
from guide_agent.sim.motion import FollowPolicy
from guide_agent.sim.node import World
from guide_msgs.keys import Keys
from svp.errors import SvpError, condense
from svp.models import Point2


def _point(values: list[float] | None) -> Point2 | None:
    return None if values is None else Point2(x=values[0], y=values[1])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="a built-in scenario name (mall, lab) or a folder")
    parser.add_argument(
        "--robot-start",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="robot's start (default: the scenario's base)",
    )
    parser.add_argument("--visitor-id", default="visitor", help="id of the simulated visitor")
    parser.add_argument(
        "--visitor-start",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="visitor's start (default: 0.75 m from the robot)",
    )
    parser.add_argument(
        "--visitor-preset",
        metavar="NAME",
        help="a visitor preset of the scenario (e.g. child, adult)",
    )
    parser.add_argument("--eye-height-m", type=float, help="visitor's eye height (default 1.6)")
    parser.add_argument("--visitor-speed-mps", type=float, help="visitor's speed (default 0.8)")
    parser.add_argument(
        "--follow",
        default="always",
        metavar="POLICY",
        help="always | never | stop-after:SECONDS (default always)",
    )
    parser.add_argument(
        "--after-farewell",
        choices=["walk_off", "stay"],
        default="walk_off",
        help="what the visitor does after the farewell (default walk_off)",
    )
    parser.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        metavar="K",
        help="simulated time runs K times faster (default 1)",
    )
    parser.add_argument(
        "--rate-hz", type=float, default=10.0, help="HumanState and NavState rate (default 10)"
    )
    parser.add_argument(
        "--resolution-m",
        type=float,
        default=None,
        help="navigation grid resolution (default: the scenario's)",
    )
    add_zenoh_arguments(parser, default_listen=LEAF_LISTEN)


def config_from_args(args: argparse.Namespace) -> WorldConfig:
    """A WorldConfig from the command line; ValueError (one line) on bad values."""
    try:
        return WorldConfig(
            robot_start=_point(args.robot_start),
            visitor_id=args.visitor_id,
            visitor_start=_point(args.visitor_start),
            visitor_preset=args.visitor_preset,
            eye_height_m=args.eye_height_m,
            visitor_speed_mps=args.visitor_speed_mps,
            follow=FollowPolicy.parse(args.follow),
            after_farewell=args.after_farewell,
            time_scale=args.time_scale,
            rate_hz=args.rate_hz,
            resolution_m=args.resolution_m,
        )
    except ValidationError as exc:
        raise ValueError(condense(exc, flag=True)) from None


def run(args: argparse.Namespace) -> int:
    """``guide-agent sim SCENARIO``: run the world until SIGINT/SIGTERM."""
    config = config_from_args(args)
    scenario = load_scenario_or_fail(args.scenario)
    try:
        navgrid = load_navgrid(scenario, resolution_m=config.resolution_m)
    except SvpError as exc:
        raise ValueError(str(exc)) from None
    keys = Keys(args.robot)
    if stop_requested():
        return 0
    session = open_session(connect_options(args))
    try:
        world = World(scenario=scenario, session=session, keys=keys, config=config, navgrid=navgrid)
        with stop_on_signals() as stopped:
            world.start()
            try:
                stopped.wait()
            finally:
                world.stop()
    finally:
        session.close()
    return 0
