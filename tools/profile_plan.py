#!/usr/bin/env python3
"""Flame graphs of where a plan's time goes, sampled by py-spy (not a test: it draws SVGs).

Two runs, each drawn as ``{out}/flame-{what}-{label}.svg``:

* ``svp-plan``: ``svp plan terminal --destination D`` as a fresh process, exec to exit: the
  imports, the scenario, the grids and one plan;
* ``table1``: the Table I plan (the mall, 0.8 m, range 20 m, propagation) repeated in one
  process, after a first untimed plan: the search and its exact checks alone.

``--tree PATH`` profiles another checkout of this repository (its own code, this venv's
packages): ``git worktree add /tmp/before COMMIT`` then ``--tree /tmp/before --label before``
draws the same graphs for an older commit on the same machine.

    python3 tools/profile_plan.py [--label after] [--tree .] [--out docs/img] [--rate 1000]
    (needs py-spy: pip install -e '.[bench]')
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The Table I plan, repeated: what the ``table1`` graph samples.
TABLE1_LOOP = """
import sys
sys.path.insert(0, "tools")
from bench_planner import table_request
from svp.planner import Planner
from svp.scenario import load_scenario
scenario = load_scenario("mall")
planner = Planner(scenario)
request = table_request(scenario, radius_m=20.0, resolution_m=0.8, search="propagation")
planner.plan(request)
for _ in range({plans}):
    planner.plan(request)
"""


def record(py_spy: str, argv: list[str], *, out: Path, cwd: Path, rate: int) -> None:
    done = subprocess.run(
        [py_spy, "record", "--rate", str(rate), "--format", "flamegraph", "-o", str(out)]
        + ["--", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0 or not out.is_file():
        raise SystemExit(f"py-spy failed on {argv[:4]}: {done.stderr[-800:]}")
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--label", default="after", help="suffix of the SVG names")
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout to profile")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    parser.add_argument("--rate", type=int, default=1000, help="samples per second")
    parser.add_argument("--plans", type=int, default=300, help="Table I plans sampled")
    args = parser.parse_args()
    py_spy = shutil.which("py-spy") or str(Path(sys.executable).parent / "py-spy")
    if not Path(py_spy).is_file():
        raise SystemExit("py-spy is not installed: pip install -e '.[bench]'")
    tree, args.out = args.tree.resolve(), args.out.resolve()
    args.out.mkdir(parents=True, exist_ok=True)
    plan = [sys.executable, "-m", "svp.cli", "plan", "terminal", "--destination", "security"]
    plan += ["--guide", "150.0", "11.0", "--visitor", "151.0", "11.0"]  # at the base
    subprocess.run(plan, cwd=tree, capture_output=True, check=True)  # a warm cache first
    record(
        py_spy, plan, out=args.out / f"flame-svp-plan-{args.label}.svg", cwd=tree, rate=args.rate
    )
    loop = [sys.executable, "-c", TABLE1_LOOP.format(plans=args.plans)]
    record(py_spy, loop, out=args.out / f"flame-table1-{args.label}.svg", cwd=tree, rate=args.rate)
    return 0


if __name__ == "__main__":
    sys.exit(main())
