#!/usr/bin/env python3
"""Benchmark of first answers: the first plan in a running planner, each destination's first
plan, and ``svp plan`` as a fresh process (not a test: it prints figures beside targets).

* in process: a fresh child process loads the planner on a warm cache and calls ``prepare()``,
  as ``guide-agent run`` does at start, then plans every destination of the scenario in turn
  from the base (the visitor a metre beside the robot): the first of those is the running
  agent's first plan, each one a destination's first; a second round gives the warm figure;
* ``svp plan SCENARIO --destination D`` run as its own process, exec to exit, for a few
  destinations.

Targets: the first plan at most 100 ms, any destination's first at most 50 ms, ``svp plan``
at most 1 s including start-up.

    python3 tools/bench_first_plan.py [SCENARIO ...] [--cli-runs 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

FIRST_TARGET_S = 0.100
DESTINATION_TARGET_S = 0.050
CLI_TARGET_S = 1.0


def in_process(scenario_name: str) -> dict[str, Any]:
    """The figures of one scenario, measured in this process (run it in a fresh one)."""
    t0 = time.perf_counter()
    from svp.planner import Planner

    planner = Planner.from_scenario(scenario_name)
    planner.prepare()
    ready_s = time.perf_counter() - t0
    scenario = planner.scenario
    base = (scenario.base.x, scenario.base.y)
    visitor = _beside(planner, base)
    names = [d.name for d in scenario.spec.destinations]
    first: list[float] = []
    warm: list[float] = []
    outcomes: list[str] = []
    for rounds, times in ((1, first), (2, warm)):
        for name in names:
            request = planner.request_for(name, guide_xy=base, visitor_xy=visitor)
            t = time.perf_counter()
            result = planner.plan(request)
            times.append(time.perf_counter() - t)
            if rounds == 1:
                outcomes.append(result.status)
    return {
        "scenario": scenario_name,
        "destinations": len(names),
        "ok": outcomes.count("ok"),
        "prepare_s": ready_s,
        "first_plan_s": first[0],
        "destination_first_median_s": statistics.median(first),
        "destination_first_max_s": max(first[1:] or first),
        "warm_median_s": statistics.median(warm),
        "names": names,
        "guide_xy": base,
        "visitor_xy": visitor,
    }


def _beside(planner: Any, xy: tuple[float, float]) -> tuple[float, float]:
    """A free cell about a metre from ``xy``: where a visitor asking the robot stands."""
    nav = planner.grids().navgrid
    for dx, dy in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (0.7, 0.7)):
        cell = nav.cell_of(xy[0] + dx, xy[1] + dy)
        if cell is not None and nav.free[cell]:
            return (xy[0] + dx, xy[1] + dy)
    return xy


def cli_runs(
    scenario: str, names: list[str], runs: int, *, guide_xy: list[float], visitor_xy: list[float]
) -> list[float]:
    times = []
    at = ["--guide", *map(str, guide_xy), "--visitor", *map(str, visitor_xy)]
    for name in (names * runs)[:runs]:
        t0 = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "svp.cli", "plan", scenario, "--destination", name, *at],
            capture_output=True,
            text=True,
        )
        times.append(time.perf_counter() - t0)
        if done.returncode != 0:
            raise SystemExit(f"svp plan {scenario} --destination {name}: {done.stderr[-400:]}")
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=["terminal", "mall", "lab"])
    parser.add_argument("--cli-runs", type=int, default=3, help="svp plan processes timed")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--inside", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inside is not None:  # the child: one scenario, figures as JSON
        print(json.dumps(in_process(args.inside)))
        return 0
    rows = []
    for scenario in args.scenarios:
        done = subprocess.run(
            [sys.executable, __file__, "--inside", scenario], capture_output=True, text=True
        )
        if done.returncode != 0:
            raise SystemExit(f"{scenario}: {done.stderr[-600:]}")
        row = json.loads(done.stdout.splitlines()[-1])
        row["cli_s"] = cli_runs(
            scenario,
            row.pop("names"),
            max(args.cli_runs, 1),
            guide_xy=row.pop("guide_xy"),
            visitor_xy=row.pop("visitor_xy"),
        )
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        "First answers on a warm cache (targets: first plan <= 100 ms, a destination's first "
        "<= 50 ms, svp plan <= 1 s; the paper has no figure for these)"
    )
    print(
        f"{'scenario':<10}{'dest':>5}{'ok':>4}{'prepare s':>11}{'first ms':>10}"
        f"{'dest med ms':>13}{'dest max ms':>13}{'warm ms':>9}{'svp plan s':>12}"
    )
    for r in rows:
        cli = statistics.median(r["cli_s"])
        print(
            f"{r['scenario']:<10}{r['destinations']:>5}{r['ok']:>4}{r['prepare_s']:>11.2f}"
            f"{r['first_plan_s'] * 1e3:>10.1f}{r['destination_first_median_s'] * 1e3:>13.1f}"
            f"{r['destination_first_max_s'] * 1e3:>13.1f}{r['warm_median_s'] * 1e3:>9.1f}"
            f"{cli:>12.2f}"
        )
        verdicts = [
            ("first plan", r["first_plan_s"], FIRST_TARGET_S),
            ("a destination's first", r["destination_first_max_s"], DESTINATION_TARGET_S),
            ("svp plan", max(r["cli_s"]), CLI_TARGET_S),
        ]
        print(
            "          "
            + "; ".join(
                f"{what} {'meets' if value <= target else 'misses'} {target * 1e3:g} ms"
                for what, value, target in verdicts
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
