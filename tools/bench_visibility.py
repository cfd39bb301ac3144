"""Benchmark of the grids' precompute: a synthetic 40 x 30 m mall floor with walls and 10
landmarks, its navigation grid and its ray-cast visibility grid (3 eye heights).

Prints the precompute times, the rays cast and rays/s, and the Dijkstra time per source.
Target (issue 2): visibility grid at 0.4 m, 3 eye heights, 10 landmarks in <= 60 s on 2 cores.

    python3 tools/bench_visibility.py [--resolution 0.4] [--workers 2] [--json]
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from svp.navgrid import build_navgrid  # noqa: E402
from svp.scenario import load_scenario  # noqa: E402
from svp.visibility import build_visibility_grid, views_within_reach  # noqa: E402
from tests.svp.scenes import Box, box, floor_box, make_scene, sign, wall_with_door  # noqa: E402

EYE_HEIGHTS_M = (1.1, 1.5, 1.9)


def mall_boxes() -> tuple[list[Box], dict[str, list[str]]]:
    """A central hall, two corridors behind walls with doors, shops, signs and pillars."""
    boxes: list[Box] = [floor_box(0.0, 0.0, 40.0, 30.0)]
    t = 0.1
    # outer walls
    boxes += [
        box("Outer_s", (0.0, 0.0, 0.0), (40.0, t, 4.0)),
        box("Outer_n", (0.0, 30.0 - t, 0.0), (40.0, 30.0, 4.0)),
        box("Outer_w", (0.0, 0.0, 0.0), (t, 30.0, 4.0)),
        box("Outer_e", (40.0 - t, 0.0, 0.0), (40.0, 30.0, 4.0)),
    ]
    # two corridor walls along y with doors, and a row of shops between the corridors
    boxes += wall_with_door(
        "WallA", x=14.0, y0=0.0, y1=30.0, door_y0=13.0, door_y1=17.0, height_m=4.0
    )
    boxes += wall_with_door(
        "WallB", x=26.0, y0=0.0, y1=30.0, door_y0=5.0, door_y1=9.0, height_m=4.0
    )
    for i, (y0, y1) in enumerate(((2.0, 9.0), (11.0, 19.0), (21.0, 28.0))):
        boxes.append(box(f"ShopBlock_{i}", (18.0, y0, 0.0), (22.0, y1, 3.5)))
    # pillars in the hall
    for i, (x, y) in enumerate(((5.0, 8.0), (5.0, 22.0), (10.0, 15.0))):
        boxes.append(box(f"Pillar_{i}", (x - 0.3, y - 0.3, 0.0), (x + 0.3, y + 0.3, 4.0)))
    landmarks: dict[str, list[str]] = {}
    specs = [
        # name, centre, size: from a 0.15 m sign to 7 x 3 m shop fronts
        ("SignSmall", (13.9, 8.0, 1.6), (0.02, 0.15, 0.15)),
        ("SignA", (13.9, 20.0, 2.4), (0.05, 1.0, 0.6)),
        ("SignB", (26.1, 20.0, 2.4), (0.05, 1.0, 0.6)),
        ("Hanging", (7.0, 15.0, 2.8), (0.05, 1.5, 0.5)),
        ("FrontA", (17.9, 5.5, 1.5), (0.05, 7.0, 3.0)),
        ("FrontB", (22.1, 15.0, 1.5), (0.05, 7.0, 3.0)),
        ("FrontC", (17.9, 24.5, 1.5), (0.05, 7.0, 3.0)),
        ("Exit", (39.8, 15.0, 2.5), (0.05, 1.2, 0.4)),
        ("Info", (3.0, 3.0, 1.2), (0.6, 0.6, 2.4)),
        ("Clock", (32.0, 29.8, 3.0), (0.8, 0.05, 0.8)),
    ]
    for name, c, s in specs:
        boxes.append(sign(name, center=c, size=s))
        landmarks[name.lower()] = [name]
    return boxes, landmarks


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=float, default=0.4, help="grid resolution (m)")
    ap.add_argument("--workers", type=int, default=2, help="processes for the visibility grid")
    ap.add_argument("--rays", type=int, default=1024, help="rays per landmark and view")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("-v", "--verbose", action="store_true", help="log what the builders do")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)

    with tempfile.TemporaryDirectory() as tmp:
        boxes, landmarks = mall_boxes()
        root = make_scene(Path(tmp), boxes=boxes, landmarks=landmarks, name="bench_mall")
        scenario = load_scenario(root)
        _ = scenario.mesh, scenario.face_landmarks

        t0 = time.perf_counter()
        nav = build_navgrid(scenario, resolution_m=args.resolution)
        nav_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        vis = build_visibility_grid(
            scenario,
            nav,
            eye_heights_m=EYE_HEIGHTS_M,
            rays_per_landmark=args.rays,
            workers=args.workers,
        )
        vis_s = time.perf_counter() - t0
        views = views_within_reach(scenario, nav, eye_heights_m=EYE_HEIGHTS_M)
        rays = views * args.rays

        # Dijkstra from one source at 0.8 m (the paper's Table I resolution) and at ours
        dijkstra_ms: dict[str, float] = {}
        for res in (0.8, args.resolution):
            g = build_navgrid(scenario, resolution_m=res)
            g.distances_from(2.0, 2.0)  # builds the graph once
            times = []
            for x in (2.0, 10.0, 30.0, 36.0, 24.0):
                t = time.perf_counter()
                g.distances_from(x, 27.0)
                times.append(time.perf_counter() - t)
            dijkstra_ms[f"{res:g}"] = 1000.0 * statistics.median(times)

    L, E = len(vis.landmark_names), len(vis.eye_heights_m)
    free = int(nav.free.sum())
    result = {
        "floor_m": [40.0, 30.0],
        "resolution_m": args.resolution,
        "cells": nav.shape[0] * nav.shape[1],
        "free_cells": free,
        "landmarks": L,
        "eye_heights": E,
        "workers": args.workers,
        "rays_per_view": args.rays,
        "navgrid_s": round(nav_s, 3),
        "visibility_s": round(vis_s, 3),
        "views_cast": views,
        "views_total": L * E * free,
        "rays": rays,
        "rays_per_s": round(rays / vis_s),
        "dijkstra_ms": {k: round(v, 3) for k, v in dijkstra_ms.items()},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"floor 40 x 30 m at {args.resolution:g} m: {result['cells']} cells, {free} free")
        print(f"navigation grid:  {nav_s:6.2f} s")
        print(
            f"visibility grid:  {vis_s:6.2f} s  ({L} landmarks x {E} eye heights, "
            f"{args.workers} worker(s), {args.rays} rays a view; target <= 60 s on 2 cores)"
        )
        print(
            f"views cast:       {views} of {L * E * free} (the rest beyond each landmark's reach)"
        )
        print(f"rays:             {rays:.3g} in {vis_s:.2f} s = {rays / vis_s:.3g} rays/s")
        for k, v in dijkstra_ms.items():
            print(f"Dijkstra at {k} m: {v:.2f} ms per source (median of 5)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
