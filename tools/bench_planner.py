#!/usr/bin/env python3
"""Benchmark of the SVP planner against the paper's Table I (not a test: it prints figures).

For resolution 0.8 m and a robot range of 20, 10 and 5 m, and for 0.2 m, it prints the states
explored and the median planning time of several runs beside the paper's figures, for the
paper's propagation search and for the exhaustive one; the precompute time of the grids; and,
over a batch of random requests, how often and by how much the propagation's answer is worse
than the exhaustive optimum. Every plan includes the ray re-measurement of its best candidates
(bodies, true eye heights); the table says how many candidates it rejected, and the random
batch how often it rejected any. ``--json`` prints one JSON object instead.

    python3 tools/bench_planner.py [mall|synthetic|PATH] [--runs 5] [--requests 40] [--json]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from svp.cache import load_or_build_grids  # noqa: E402
from svp.errors import SvpError  # noqa: E402
from svp.models import (  # noqa: E402
    GuideModel,
    LandmarkRequest,
    PlannerParams,
    PlanRequest,
    Point2,
)
from svp.planner import Planner  # noqa: E402
from svp.scenario import Scenario, load_scenario  # noqa: E402

log = logging.getLogger("bench_planner")

#: Table I of the paper: mall, resolution 0.8 m. radius (m) -> (states, seconds).
PAPER = {20.0: (12775, 3.39), 10.0: (8029, 2.33), 5.0: (1615, 0.47)}
#: This project's targets, median per plan with every exact check: (radius, resolution) -> s.
TARGET_S = {(20.0, 0.8): 0.010, (5.0, 0.8): 0.005, (20.0, 0.2): 0.150}


def synthetic_scene(root: Path) -> Path:
    """A 40 x 30 m floor with walls and 10 signs, written as a scenario folder."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from tests.svp.scenes import box, floor_box, make_scene, sign

    boxes = [floor_box(0, 0, 40, 30)]
    boxes += [box("WallA", (13.9, 0, 0), (14.1, 12, 3)), box("WallB", (13.9, 18, 0), (14.1, 30, 3))]
    boxes += [box("WallC", (26, 9.9, 0), (40, 10.1, 3)), box("WallD", (26, 19.9, 0), (36, 20.1, 3))]
    boxes += [box("Pillar1", (19, 14, 0), (20, 15, 4)), box("Pillar2", (8, 20, 0), (9, 21, 4))]
    landmarks: dict[str, list[str]] = {}
    spots = [
        (2, 5),
        (2, 25),
        (12, 15),
        (20, 2),
        (20, 28),
        (30, 5),
        (38, 15),
        (30, 25),
        (8, 12),
        (34, 22),
    ]
    for i, (x, y) in enumerate(spots):
        name = f"Sign{i}"
        boxes.append(sign(name, center=(x, y, 2.2), size=(0.6, 0.6, 0.6)))
        landmarks[f"sign_{i}"] = [name]
    dests = [
        {
            "name": "d0",
            "position": [38.0, 28.0],
            "routes": [
                {
                    "landmark": f"sign_{i}",
                    "route_duration_s": 4.0 + 2 * i,
                    "route_complexity": i % 4,
                }
                for i in range(10)
            ],
        }
    ]
    return make_scene(
        root, boxes=boxes, landmarks=landmarks, name="synthetic", base_xy=(20.0, 10.0),
        destinations=dests, eye_heights_m=(1.1, 1.25, 1.6, 1.9),
    )  # fmt: skip


def all_landmarks(scenario: Scenario, destination: str) -> list[LandmarkRequest]:
    """The destination's routes plus every other landmark (a long route): >= 10 landmarks."""
    routes = scenario.landmark_requests(destination)
    named = {r.name for r in routes}
    others = [
        LandmarkRequest(name=lm.name, route_duration_s=20.0, route_complexity=4)
        for lm in scenario.landmarks
        if lm.name not in named
    ]
    return routes + others


def table_request(
    scenario: Scenario, *, radius_m: float, resolution_m: float, search: str
) -> PlanRequest:
    """Table I's setting: the robot at its base, the visitor beside it, every landmark."""
    bx, by = scenario.spec.guide.base
    dest = scenario.spec.destinations[-1]
    return PlanRequest(
        guide=Point2(x=bx, y=by),
        visitor=Point2(x=bx + 0.8, y=by),
        destination=Point2(x=dest.position[0], y=dest.position[1]),
        landmarks=all_landmarks(scenario, dest.name),
        guide_model=GuideModel(max_range_m=radius_m),
        params=PlannerParams(resolution_m=resolution_m, search=search, t_max_s=120.0),
    )


def time_plan(planner: Planner, request: PlanRequest, runs: int) -> tuple[int, float, str, int]:
    planner.plan(request)  # warm: grids loaded, caches filled
    times, states, status, rejected = [], 0, "", 0
    for _ in range(runs):
        t0 = time.perf_counter()
        result = planner.plan(request)
        times.append(time.perf_counter() - t0)
        states, status = result.states_explored, result.status
        rejected = result.candidates_rejected
    return states, statistics.median(times), status, rejected


def random_requests(
    planner: Planner, *, resolution_m: float, n: int, seed: int
) -> list[PlanRequest]:
    """Random starts on free cells, the visitor within 3 m, a random destination and range."""
    rng = np.random.default_rng(seed)
    scenario = planner.scenario
    nav = planner.grids(resolution_m).navgrid
    iy, ix = np.nonzero(nav.free)
    X, Y = nav.centers()
    cx, cy = X[iy, ix], Y[iy, ix]
    out: list[PlanRequest] = []
    while len(out) < n:
        k = int(rng.integers(len(iy)))
        gx, gy = nav.center_of(int(iy[k]), int(ix[k]))
        near = np.hypot(cx - gx, cy - gy)
        cand = np.flatnonzero((near > 0.5) & (near < 3.0))
        if not len(cand):
            continue
        j = int(rng.choice(cand))
        vx, vy = nav.center_of(int(iy[j]), int(ix[j]))
        dest = scenario.spec.destinations[int(rng.integers(len(scenario.spec.destinations)))]
        out.append(
            PlanRequest(
                guide=Point2(x=gx, y=gy),
                visitor=Point2(x=vx, y=vy),
                destination=Point2(x=dest.position[0], y=dest.position[1]),
                landmarks=all_landmarks(scenario, dest.name),
                guide_model=GuideModel(max_range_m=float(rng.choice([5.0, 10.0, 20.0]))),
                params=PlannerParams(resolution_m=resolution_m, prefer_start=False),
            )
        )
    return out


def compare_searches(planner: Planner, requests: list[PlanRequest]) -> dict[str, Any]:
    """How often, and by how much, each propagation variant is worse than the optimum."""
    stats: dict[str, Any] = {"requests": len(requests)}
    costs: dict[str, list[float | None]] = {}
    explored: dict[str, list[int]] = {}
    rejected: list[int] = []
    for search in ("exhaustive", "propagation", "propagation_restart"):
        costs[search], explored[search] = [], []
        for req in requests:
            r = planner.plan(
                req.model_copy(update={"params": req.params.model_copy(update={"search": search})})
            )
            costs[search].append(r.cost if r.status == "ok" else None)
            explored[search].append(r.states_explored)
            if search == "exhaustive":
                rejected.append(r.candidates_rejected)
    best = costs["exhaustive"]
    solvable = [i for i, c in enumerate(best) if c is not None]
    stats["solvable"] = len(solvable)
    for search in ("propagation", "propagation_restart"):
        worse, missed, excess = 0, 0, []
        for i in solvable:
            c, b = costs[search][i], best[i]
            assert b is not None
            if c is None:
                missed += 1
            elif c > b * (1 + 1e-9):
                worse += 1
                excess.append((c - b) / b)
        stats[search] = {
            "worse": worse,
            "no_solution_where_exhaustive_found_one": missed,
            "median_excess": statistics.median(excess) if excess else 0.0,
            "max_excess": max(excess) if excess else 0.0,
            "median_states": statistics.median(explored[search]),
        }
    # the same requests with eq. (1) alone (no side-by-side window): the robot may stand in
    # front of the visitor, where its body hides the landmark, so the re-measurement works more
    alone = [
        planner.plan(
            req.model_copy(update={"params": req.params.model_copy(update={"side_by_side": False})})
        ).candidates_rejected
        for req in requests
    ]
    stats["exhaustive_without_window"] = {
        "plans_with_rejections": sum(1 for r in alone if r > 0),
        "max_rejected": max(alone, default=0),
        "mean_rejected": statistics.fmean(alone) if alone else 0.0,
    }
    stats["exhaustive"] = {
        "median_states": statistics.median(explored["exhaustive"]),
        "plans_with_rejections": sum(1 for r in rejected if r > 0),
        "max_rejected": max(rejected, default=0),
        "mean_rejected": statistics.fmean(rejected) if rejected else 0.0,
    }
    return stats


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="mall", help="mall, synthetic or a folder")
    parser.add_argument("--runs", type=int, default=5, help="timed runs per row (median)")
    parser.add_argument("--requests", type=int, default=40, help="random requests compared")
    parser.add_argument("--workers", type=int, default=2, help="processes for the grids")
    parser.add_argument("--cache-dir", type=Path, default=None, help="grid cache (default: svp's)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--precompute-resolution-m",
        type=float,
        default=0.4,
        help="resolution at which the grids' precompute is timed (from scratch)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    try:
        with tempfile.TemporaryDirectory() as tmp:
            if args.scenario == "synthetic":
                scenario = load_scenario(synthetic_scene(Path(tmp)))
            else:
                scenario = load_scenario(args.scenario)
            t0 = time.perf_counter()
            load_or_build_grids(
                scenario,
                resolution_m=args.precompute_resolution_m,
                cache_dir=Path(tmp) / "cache",
                workers=args.workers,
            )
            precompute_s = time.perf_counter() - t0
            planner = Planner(scenario, cache_dir=args.cache_dir, workers=args.workers)
            rows: list[dict[str, Any]] = []
            settings = [(r, 0.8) for r in (20.0, 10.0, 5.0)] + [(20.0, 0.2)]
            for radius, res in settings:
                for search in ("propagation", "exhaustive"):
                    req = table_request(scenario, radius_m=radius, resolution_m=res, search=search)
                    states, median_s, status, rejected = time_plan(planner, req, args.runs)
                    paper = PAPER.get(radius) if res == 0.8 else None
                    rows.append(
                        {
                            "radius_m": radius,
                            "resolution_m": res,
                            "search": search,
                            "status": status,
                            "states": states,
                            "median_s": median_s,
                            "rejected": rejected,
                            "paper_states": paper[0] if paper else None,
                            "paper_s": paper[1] if paper else None,
                        }
                    )
            comparisons = {
                res: compare_searches(
                    planner,
                    random_requests(planner, resolution_m=res, n=args.requests, seed=args.seed),
                )
                for res in (0.8, 0.4)
            }
    except (SvpError, ValueError) as exc:
        print(f"bench_planner: {exc}", file=sys.stderr)
        return 2

    if args.json:
        summary = {
            "scenario": scenario.name,
            "rows": rows,
            "precompute_s": precompute_s,
            "precompute_resolution_m": args.precompute_resolution_m,
            "comparison": {f"{r:g}": c for r, c in comparisons.items()},
        }
        print(json.dumps(summary))
        return 0
    print(f"SVP planner benchmark, scenario {scenario.name} ({len(scenario.landmarks)} landmarks)")
    print(
        f"grid precompute at {args.precompute_resolution_m:g} m, "
        f"{len(scenario.spec.grid.eye_heights_m)} eye heights: {precompute_s:.1f} s"
    )
    print(f"{'radius':>7} {'res':>5} {'search':>12} {'status':>11} {'states':>8} {'median':>10}"
          f" {'target':>15} {'rejected':>8}   {'paper states':>12} {'paper time':>10}")  # fmt: skip
    for r in rows:
        ps = f"{r['paper_states']:,}" if r["paper_states"] else "-"
        pt = f"{r['paper_s']:.2f} s" if r["paper_s"] else "-"
        target = TARGET_S.get((r["radius_m"], r["resolution_m"]))
        verdict = (
            "-"
            if target is None
            else f"{'meets' if r['median_s'] <= target else 'MISSES'} {target * 1000:g} ms"
        )
        print(
            f"{r['radius_m']:>5.0f} m {r['resolution_m']:>4.1f} {r['search']:>12} "
            f"{r['status']:>11} {r['states']:>8,} {r['median_s'] * 1000:>7.1f} ms "
            f"{verdict:>15} {r['rejected']:>8}   "
            f"{ps:>12} {pt:>10}"
        )
    for res, c in comparisons.items():
        print(f"propagation vs exhaustive over {c['requests']} random requests at {res:g} m "
              f"({c['solvable']} solvable):")  # fmt: skip
        for search in ("propagation", "propagation_restart"):
            s = c[search]
            print(
                f"  {search:>19}: worse in {s['worse']}, no solution in "
                f"{s['no_solution_where_exhaustive_found_one']}; excess cost median "
                f"{s['median_excess']:.1%}, max {s['max_excess']:.1%}; "
                f"median states {s['median_states']:,.0f}"
            )
        e = c["exhaustive"]
        print(
            f"  {'exhaustive':>19}: median states {e['median_states']:,.0f}; the ray "
            f"re-measurement rejected candidates in {e['plans_with_rejections']} of "
            f"{c['requests']} plans (mean {e['mean_rejected']:.1f}, max {e['max_rejected']})"
        )
        w = c["exhaustive_without_window"]
        print(
            f"  {'without the window':>19}: rejected candidates in {w['plans_with_rejections']} "
            f"of {c['requests']} plans (mean {w['mean_rejected']:.1f}, max {w['max_rejected']})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
