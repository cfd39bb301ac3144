"""svp: precompute a scenario's grids, plan a placement, print the JSON Schemas, render.

The planner's command line, for people and scripts that work with a scenario without the agent.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import sys
import time
from pathlib import Path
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
    if args.scheduler is not None and args.backend != "ray":
        raise _BadInputError("--scheduler runs the ray backend only, not --backend render")
    res = float(args.resolution_m or scenario.spec.grid.resolution_m)
    wanted = [float(h) for h in (args.eye_heights_m or scenario.spec.grid.eye_heights_m)]
    cache_dir = args.cache_dir or default_cache_dir()
    key = cache_key(scenario, resolution_m=res, eye_heights_m=wanted, backend=args.backend)
    cached = not args.rebuild and cache_path(scenario, key, cache_dir).is_file()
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
        scheduler=args.scheduler,
    )
    elapsed = time.perf_counter() - t0
    nav, vis = grids.navgrid, grids.visibility
    heights = [float(h) for h in vis.eye_heights_m]
    key = cache_key(
        scenario, resolution_m=nav.resolution_m, eye_heights_m=heights, backend=args.backend
    )
    path = cache_path(scenario, key, cache_dir)
    ny, nx = nav.shape
    how = (
        " (from the cache)"
        if cached
        else f" on the cluster at {args.scheduler}"
        if args.scheduler
        else ""
    )
    size = f"{path.stat().st_size / 1e6:.2f} MB" if path.is_file() else "not written"
    print(
        f"{scenario.name}: grids at {nav.resolution_m:g} m ({nx} x {ny} cells, "
        f"{int(nav.free.sum())} free; {len(vis.landmark_names)} landmarks; eye heights "
        f"{', '.join(f'{h:g}' for h in heights)} m) in {elapsed:.1f} s{how}; {size}; "
        f"cache: {path}"
    )
    from svp.routes.graph import build_route_graph

    # the route model is derived from the cached navigation grid in milliseconds, so it is
    # rebuilt on load rather than stored; its time is shown here
    graph = build_route_graph(nav)
    print(
        f"{scenario.name}: route graph of {len(graph.places)} places "
        f"({len(graph.junctions)} junctions) and {graph.graph.number_of_edges()} passages "
        f"in {graph.build_s * 1000:.1f} ms"
    )
    return 0


def _read_request(source: str, *, where: str = "input") -> PlanRequest:
    """The PlanRequest in a file ('-': stdin); ``where`` names a top-level validation error."""
    try:
        text = sys.stdin.read() if source == "-" else Path(source).read_text()
    except OSError as exc:
        raise _BadInputError(f"cannot read request {source}: {exc.strerror or exc}") from None
    try:
        return PlanRequest.model_validate_json(text)
    except ValidationError as exc:
        from svp.errors import condense

        raise _BadInputError(f"request {source}: {condense(exc, where=where)}") from None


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


def _add_render_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``svp render``."""
    parser.add_argument("scenario", help="built-in scenario name or scenario folder")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--request",
        metavar="FILE",
        help="a PlanRequest JSON file ('-' for stdin): plan it, draw the plan",
    )
    what.add_argument(
        "--slice", metavar="LANDMARK", help="draw this landmark's visibility grid at --eye-height-m"
    )
    parser.add_argument(
        "--eye-height-m",
        type=float,
        default=None,
        help="eye height of the slice (m); default: the grid's middle layer",
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="folder to write the PNGs into (created if needed)",
    )
    parser.add_argument(
        "--backend",
        choices=("ray", "render"),
        default="ray",
        help="visibility backend of the grids (default ray)",
    )
    parser.add_argument("--cache-dir", type=Path, default=None, help="grid cache folder")


def _render(args: argparse.Namespace) -> int:
    """``svp render``: write the pictures and print their paths; bad input exits 2."""
    try:
        paths = _render_pictures(args)
    except (_BadInputError, SvpError, ValueError, OSError) as exc:
        print(f"svp render: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _render_pictures(args: argparse.Namespace) -> list[Path]:
    from svp.errors import RequestError
    from svp.pictures.slice import slice_file_name, write_slice_picture
    from svp.pictures.write import write_plan_pictures
    from svp.planner import Planner
    from svp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise RequestError(f"--out {out} exists and is not a folder")
    planner = Planner(scenario, cache_dir=args.cache_dir, backend=args.backend, progress=True)
    if args.slice is not None:
        scenario.landmark(args.slice)  # unknown landmark: one clear line
        grids = planner.grids()
        heights = [float(h) for h in grids.visibility.eye_heights_m]
        h = (
            float(args.eye_height_m)
            if args.eye_height_m is not None
            else heights[len(heights) // 2]
        )
        if not (math.isfinite(h) and h > 0):
            raise RequestError(f"--eye-height-m must be a positive number, not {h}")
        out.mkdir(parents=True, exist_ok=True)
        return [
            write_slice_picture(
                out / slice_file_name(args.slice, h),
                scenario=scenario,
                navgrid=grids.navgrid,
                visgrid=grids.visibility,
                landmark=args.slice,
                eye_height_m=h,
            )
        ]
    if args.eye_height_m is not None:
        raise RequestError("--eye-height-m goes with --slice")
    request = _read_request(args.request, where="request")
    result = planner.plan(request)
    navgrid = planner.grids(planner.resolution_for(request.params)).navgrid
    return write_plan_pictures(scenario, request, result, out, navgrid=navgrid)


#: The package and modules ``svp render`` needs beyond the planner (matplotlib; pyrender is
#: imported when a view is rendered).
_PICTURE_MODULES = ("svp.pictures", "svp.pictures.slice", "svp.pictures.write")


def _pictures_problem() -> str | None:
    """Why the picture modules cannot be imported here, in one line (None: they can)."""
    for name in _PICTURE_MODULES:
        try:
            importlib.import_module(name)
        except Exception as exc:  # a missing or broken optional module: one line, exit 2
            return f"cannot import svp.pictures ({type(exc).__name__}: {exc})"
    return None


def _render_unavailable(args: argparse.Namespace) -> int:
    raise _BadInputError(f"render is not available: {args._render_error}")


def build_parser(render_error: str | None = None) -> _Parser:
    """The argument parser; ``render_error`` says why ``svp render`` cannot run here (its
    options are then not parsed, so the reason is what the user reads)."""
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
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the ray casting on this dask.distributed cluster (tcp://HOST:8786; needs "
        "the [cluster] extra; docs/CLUSTER.md) instead of --workers local processes",
    )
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
    if render_error is None:
        _add_render_arguments(p)
        p.set_defaults(_run=_render)
    else:
        p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        p.set_defaults(_run=_render_unavailable, _render_error=render_error)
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
    """Runs one ``svp`` command and returns its exit status.

    Bad input (unknown scenario, malformed JSON, an invalid field, an unknown landmark, a
    position off the map) exits with status 2 and one line on stderr, never a traceback
    (docs/interfaces.md). ``svp render`` imports the pictures (:mod:`svp.pictures`, matplotlib)
    only when it is the command asked for.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    render_error = _pictures_problem() if _command_of(argv) == "render" else None
    try:
        args = build_parser(render_error).parse_args(argv)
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
