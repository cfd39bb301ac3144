#!/usr/bin/env python3
"""Benchmark of site scale (issue 14): precompute time, cache size, peak memory and plan time
against floor area and landmark count (not a test: it prints figures and draws them).

Each site is measured in a child process of its own, into an empty cache folder, so its peak
RSS (``resource.getrusage``) is its own. Its children's figure (the largest pool worker) is
printed too, but on Linux a child inherits its parent's high-water mark when it is forked, so
it is never below the parent's peak at the time the pool started: read it as an upper bound.

* precompute: ``load_or_build_grids`` from nothing (navigation and visibility grids);
* cache: the file's size, the time to load it and to read one landmark's window;
* plans: ``--plans`` destinations of the scenario planned from its base, the median time.

Sites are scenario folders or names, and/or airport terminals of ``--segments N`` built by
``tools/make_terminal.py`` into a temporary folder.

    python3 tools/bench_site.py [SCENARIO ...] [--segments 1 2 4] [--resolution-m 0.8]
        [--workers 2] [--scheduler ADDRESS] [--plans 5] [--plot site.png] [--json]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

log = logging.getLogger("bench_site")


def measure(
    site: str, *, resolution_m: float, workers: int, scheduler: str | None, plans: int
) -> dict[str, Any]:
    """One site's figures, in this process (run it in a fresh one)."""
    from svp.cache import cache_key, cache_path, load_grids, load_or_build_grids
    from svp.errors import SvpError
    from svp.models import PlannerParams
    from svp.planner import Planner
    from svp.scenario import load_scenario

    scenario = load_scenario(site)
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp)
        t0 = time.perf_counter()
        grids = load_or_build_grids(
            scenario,
            resolution_m=resolution_m,
            cache_dir=cache,
            workers=workers,
            scheduler=scheduler,
        )
        precompute_s = time.perf_counter() - t0
        heights = [float(h) for h in grids.visibility.eye_heights_m]
        key = cache_key(scenario, resolution_m=resolution_m, eye_heights_m=heights, backend="ray")
        path = cache_path(scenario, key, cache)
        t0 = time.perf_counter()
        loaded = load_grids(path)
        load_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        loaded.visibility.window(0)
        window_s = time.perf_counter() - t0
        nav = grids.navgrid
        ny, nx = nav.shape
        planner = Planner(scenario, cache_dir=cache, workers=workers)
        planner.grids(resolution_m)
        times, ok = [], 0
        bx, by = scenario.spec.guide.base
        for dest in scenario.spec.destinations[:plans]:
            try:
                request = planner.request_for(
                    dest.name,
                    guide_xy=(bx, by),
                    visitor_xy=(bx + 0.75, by),
                    params=PlannerParams(resolution_m=resolution_m),
                )
                t0 = time.perf_counter()
                result = planner.plan(request)
            except SvpError as exc:
                log.warning("%s: %s: %s", scenario.name, dest.name, exc)
                continue
            times.append(time.perf_counter() - t0)
            ok += result.status == "ok"
        size_b = path.stat().st_size
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {
        "site": scenario.name,
        "resolution_m": resolution_m,
        "cells": ny * nx,
        "floor_m2": round(ny * nx * nav.resolution_m**2),
        "free_m2": round(int(nav.free.sum()) * nav.resolution_m**2),
        "landmarks": len(scenario.landmarks),
        "eye_heights": len(heights),
        "dense_mb": round(len(scenario.landmarks) * len(heights) * ny * nx * 4 / 1e6, 2),
        "windows_mb": round(loaded.visibility.nbytes / 1e6, 2),
        "precompute_s": round(precompute_s, 2),
        "cache_mb": round(size_b / 1e6, 3),
        "load_ms": round(1000 * load_s, 2),
        "first_window_ms": round(1000 * window_s, 2),
        "plans": len(times),
        "plans_ok": ok,
        "plan_median_ms": round(1000 * statistics.median(times), 1) if times else None,
        "peak_rss_mb": round(own / 1024, 1),
        "peak_rss_children_mb": round(kids / 1024, 1),
    }


def terminals(segments: list[int], tmp: Path) -> list[str]:
    """Terminal scenario folders of these sizes, built by tools/make_terminal.py."""
    out = []
    for n in segments:
        folder = tmp / f"terminal_{n}"
        subprocess.run(
            [
                sys.executable,
                str(ROOT / "tools" / "make_terminal.py"),
                str(folder),
                "--segments",
                str(n),
            ],
            check=True,
            cwd=ROOT / "tools",
        )
        out.append(str(folder))
    return out


def run_child(site: str, args: argparse.Namespace) -> dict[str, Any]:
    cmd = [
        sys.executable,
        __file__,
        "--measure",
        site,
        "--resolution-m",
        str(args.resolution_m),
        "--workers",
        str(args.workers),
        "--plans",
        str(args.plans),
    ]
    if args.scheduler:
        cmd += ["--scheduler", args.scheduler]
    done = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True)
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    area = [r["free_m2"] for r in rows]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    panels = [
        ("precompute_s", "precompute (s)"),
        ("cache_mb", "cache file (MB)"),
        ("peak_rss_mb", "peak RSS of the process (MB)"),
        ("plan_median_ms", "median plan (ms)"),
    ]
    for ax, (key, label) in zip(axes.ravel(), panels, strict=True):
        ys = [r[key] if r[key] is not None else math.nan for r in rows]
        ax.plot(area, ys, "o-")
        for r, x, y in zip(rows, area, ys, strict=True):
            ax.annotate(f"{r['landmarks']} lm", (x, y), textcoords="offset points", xytext=(4, 4))
        ax.set_xlabel("free floor (m²)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"site scale at {rows[0]['resolution_m']:g} m")
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("sites", nargs="*", help="scenario names or folders")
    ap.add_argument("--segments", type=int, nargs="*", default=[], help="terminals of N segments")
    ap.add_argument("--resolution-m", type=float, default=0.8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None, help="a dask.distributed scheduler address")
    ap.add_argument("--plans", type=int, default=5, help="destinations planned per site")
    ap.add_argument("--plot", type=Path, default=None, help="write the figures as a PNG")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--measure", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    if args.measure is not None:
        row = measure(
            args.measure,
            resolution_m=args.resolution_m,
            workers=args.workers,
            scheduler=args.scheduler,
            plans=args.plans,
        )
        print(json.dumps(row))
        return 0
    if not args.sites and not args.segments:
        ap.error("give scenarios and/or --segments")
    with tempfile.TemporaryDirectory() as tmp:
        sites = list(args.sites) + terminals(list(args.segments), Path(tmp))
        rows = [run_child(site, args) for site in sites]
    rows.sort(key=lambda r: r["free_m2"])
    if args.json:
        print(json.dumps({"rows": rows}))
    else:
        cols = [
            "site", "free_m2", "landmarks", "precompute_s", "cache_mb", "dense_mb",
            "windows_mb", "load_ms", "peak_rss_mb", "peak_rss_children_mb", "plan_median_ms",
            "plans_ok",
        ]  # fmt: skip
        print(" | ".join(cols))
        for r in rows:
            print(" | ".join(str(r[c]) for c in cols))
    if args.plot is not None:
        plot(rows, args.plot)
        print(f"plot: {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
