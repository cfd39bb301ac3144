"""svp: precompute a scenario's grids, plan a placement, print the JSON Schemas, render.

Bad input (unknown scenario, malformed JSON, an invalid field, an unknown landmark, a position
off the map) exits with status 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import NoReturn

from pydantic import ValidationError

from svp.errors import SvpError
from svp.models import GuideModel, PlannerParams, PlanRequest, PlanResult

log = logging.getLogger("svp.cli")


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


class _BadInputError(Exception):
    """Raised by a subcommand for input it refuses (one line, exit 2)."""


def _add_grid_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache-dir", type=Path, default=None, help="grid cache folder")
    p.add_argument(
        "--backend",
        choices=("ray", "render"),
        default="ray",
        help="how visibility is computed: ray casting (default) or cube-map rendering",
    )


def _precompute(args: argparse.Namespace) -> int:
    from svp.cache import cache_key, cache_path, default_cache_dir, load_or_build_grids
    from svp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.workers < 1:
        raise _BadInputError(f"--workers must be at least 1, not {args.workers}")
    t0 = time.perf_counter()
    grids = load_or_build_grids(
        scenario,
        resolution_m=args.resolution_m,
        eye_heights_m=args.eye_heights_m,
        backend=args.backend,
        cache_dir=args.cache_dir,
        progress=True,
        workers=args.workers,
        rebuild=args.rebuild,
    )
    elapsed = time.perf_counter() - t0
    nav, vis = grids.navgrid, grids.visibility
    heights = [float(h) for h in vis.eye_heights_m]
    key = cache_key(
        scenario, resolution_m=nav.resolution_m, eye_heights_m=heights, backend=args.backend
    )
    path = cache_path(scenario, key, args.cache_dir or default_cache_dir())
    ny, nx = nav.shape
    print(
        f"{scenario.name}: grids at {nav.resolution_m:g} m ({nx} x {ny} cells, "
        f"{int(nav.free.sum())} free; {len(vis.landmark_names)} landmarks; eye heights "
        f"{', '.join(f'{h:g}' for h in heights)} m) in {elapsed:.1f} s; cache: {path}"
    )
    from svp.routes.graph import build_route_graph

    # the route model is derived from the cached navigation grid in milliseconds, so it is
    # rebuilt on load rather than stored; its time is shown here
    graph = build_route_graph(
        nav, landmark_centres={lm.name: lm.center for lm in scenario.landmarks}
    )
    print(
        f"{scenario.name}: route graph of {len(graph.places)} places "
        f"({len(graph.junctions)} junctions) and {graph.graph.number_of_edges()} passages "
        f"in {graph.build_s * 1000:.1f} ms"
    )
    return 0


def _read_request(source: str) -> PlanRequest:
    try:
        text = sys.stdin.read() if source == "-" else Path(source).read_text()
    except OSError as exc:
        raise _BadInputError(f"cannot read request {source}: {exc.strerror or exc}") from None
    try:
        return PlanRequest.model_validate_json(text)
    except ValidationError as exc:
        from svp.errors import condense

        raise _BadInputError(f"request {source}: {condense(exc)}") from None


def _plan(args: argparse.Namespace) -> int:
    from svp.errors import condense
    from svp.planner import Planner

    convenience = (args.destination, args.guide, args.visitor)
    if args.request is not None and any(v is not None for v in convenience):
        raise _BadInputError("give either --request or --destination/--guide/--visitor, not both")
    if args.request is None and any(v is None for v in convenience):
        raise _BadInputError("give --request FILE, or all of --destination, --guide and --visitor")
    planner = Planner.from_scenario(args.scenario, cache_dir=args.cache_dir, backend=args.backend)
    if args.request is not None:
        request = _read_request(args.request)
    else:
        try:
            params = PlannerParams(search=args.search, resolution_m=args.resolution_m)
            guide_model = (
                GuideModel()
                if args.max_range_m is None
                else GuideModel(max_range_m=args.max_range_m)
            )
        except ValidationError as exc:
            raise _BadInputError(condense(exc)) from None
        request = planner.request_for(
            args.destination,
            guide_xy=(args.guide[0], args.guide[1]),
            visitor_xy=(args.visitor[0], args.visitor[1]),
            guide_model=guide_model,
            params=params,
        )
    result = planner.plan(request)
    print(result.model_dump_json(indent=2))
    return 0


def _schema(_: argparse.Namespace) -> int:
    schemas = {
        "PlanRequest": PlanRequest.model_json_schema(),
        "PlanResult": PlanResult.model_json_schema(),
    }
    print(json.dumps(schemas, indent=2))
    return 0


def _render_unavailable(args: argparse.Namespace) -> int:
    raise _BadInputError(f"render is not available: {args._render_error}")


def build_parser(pictures: ModuleType | None = None, render_error: str = "") -> _Parser:
    """The argument parser; ``pictures`` is svp.pictures once the render command is asked for."""
    parser = _Parser(prog="svp", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("precompute", help="build and cache the navigation and visibility grids")
    p.add_argument("scenario", help="built-in scenario name or scenario folder")
    p.add_argument("--resolution-m", type=float, default=None, help="cell size (m)")
    p.add_argument(
        "--eye-heights-m", type=float, nargs="+", default=None, help="eye heights to precompute"
    )
    p.add_argument("--workers", type=int, default=2, help="processes for the visibility grid")
    p.add_argument("--rebuild", action="store_true", help="ignore the cache and rebuild")
    _add_grid_options(p)
    p.set_defaults(_run=_precompute)

    p = sub.add_parser("plan", help="plan where the guide and visitor stand; prints a PlanResult")
    p.add_argument("scenario", help="built-in scenario name or scenario folder")
    p.add_argument("--request", metavar="FILE", default=None, help="PlanRequest JSON ('-': stdin)")
    p.add_argument("--destination", default=None, help="a destination name of the scenario")
    p.add_argument("--guide", type=float, nargs=2, metavar=("X", "Y"), default=None)
    p.add_argument("--visitor", type=float, nargs=2, metavar=("X", "Y"), default=None)
    p.add_argument(
        "--search",
        choices=("exhaustive", "propagation", "propagation_restart"),
        default="exhaustive",
        help="with --destination: which search to run",
    )
    p.add_argument("--max-range-m", type=float, default=None, help="with --destination: D_max")
    p.add_argument("--resolution-m", type=float, default=None, help="with --destination: grid")
    _add_grid_options(p)
    p.set_defaults(_run=_plan)

    p = sub.add_parser("schema", help="print the JSON Schemas of PlanRequest and PlanResult")
    p.set_defaults(_run=_schema)

    p = sub.add_parser("render", help="draw pictures of a scenario, its grids and plans")
    if pictures is not None:
        pictures.add_arguments(p)
        p.set_defaults(_run=pictures.run)
    else:
        p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        p.set_defaults(_run=_render_unavailable, _render_error=render_error or "not requested")
    return parser


def _command_of(argv: list[str]) -> str | None:
    for token in argv:
        if not token.startswith("-"):
            return token
    return None


def _fail(command: str, message: str, status: int) -> int:
    one_line = " ".join(message.split()) or "failed"
    print(f"svp {command}: {one_line}", file=sys.stderr)
    return status


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    pictures: ModuleType | None = None
    render_error = ""
    if _command_of(argv) == "render":
        try:
            pictures = importlib.import_module("svp.pictures")
        except Exception as exc:  # a missing or broken optional module: one line, exit 2
            render_error = f"cannot import svp.pictures ({type(exc).__name__}: {exc})"
    try:
        args = build_parser(pictures, render_error).parse_args(argv)
    except SystemExit as exc:  # usage errors (one line, see _Parser) and --help
        return exc.code if isinstance(exc.code, int) else 2
    level = (
        logging.WARNING
        if args.verbose == 0
        else logging.INFO
        if args.verbose == 1
        else logging.DEBUG
    )
    logging.basicConfig(
        level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr
    )
    try:
        return int(args._run(args))
    except ValidationError as exc:
        from svp.planner import condense

        return _fail(args.command, condense(exc), 2)
    except (_BadInputError, SvpError, ValueError) as exc:
        return _fail(args.command, str(exc), 2)
    except OSError as exc:
        return _fail(args.command, str(exc), 1)
    except KeyboardInterrupt:
        print(f"svp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
