"""Draw a scenario's floor plan from its mesh: ``python3 tools/draw_floorplan.py SCENARIO OUT.png``.

The mesh cut 1 m above the floor (walls, blocks, counters), every landmark's footprint in
orange, the destinations as dots and the robot's base as a star: a small top-down picture
for the scenario's description (``scenarios/README.md``). No grid is computed.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from matplotlib.figure import Figure

from svp.errors import ScenarioError
from svp.pictures.maps import (
    GUIDE_COLOUR,
    LANDMARK_COLOUR,
    add_scale_bar,
    draw_floor_plan,
    landmark_footprint,
    setup_map_axes,
)
from svp.scenario import Scenario, load_scenario

log = logging.getLogger("draw_floorplan")


def floorplan_figure(scenario: Scenario, *, width_in: float = 9.0) -> Figure:
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    aspect = (ymax - ymin) / max(xmax - xmin, 1.0)
    fig = Figure(figsize=(width_in, width_in * aspect + 0.9), dpi=100, layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    draw_floor_plan(ax, scenario, None)
    for lm in scenario.landmarks:
        foot = landmark_footprint(lm.mesh)
        ax.fill(foot[:, 0], foot[:, 1], color=LANDMARK_COLOUR, lw=1.5, zorder=4)
    ax.plot([], [], color=LANDMARK_COLOUR, lw=3, label=f"{len(scenario.landmarks)} landmarks")
    dests = scenario.spec.destinations
    ax.scatter(
        [d.position[0] for d in dests],
        [d.position[1] for d in dests],
        s=6,
        color="#7b3294",
        zorder=5,
        label=f"{len(dests)} destinations",
    )
    base = scenario.base
    ax.scatter([base.x], [base.y], s=90, marker="*", color=GUIDE_COLOUR, zorder=6, label="base")
    span = setup_map_axes(ax, scenario, None)
    add_scale_bar(ax, span)
    fig.legend(loc="outside lower center", ncols=4, fontsize=8, frameon=False)
    ax.set_title(f"{scenario.name}: floor plan, cut 1 m above the floor", fontsize=9)
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="a built-in scenario name or a scenario folder")
    parser.add_argument("out", type=Path, help="the PNG to write")
    parser.add_argument("--width-in", type=float, default=9.0, help="figure width (inches)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"draw_floorplan: {exc}", file=sys.stderr)
        return 2
    fig = floorplan_figure(scenario, width_in=args.width_in)
    try:
        fig.savefig(args.out, metadata={"Software": None})
    except OSError as exc:
        print(f"draw_floorplan: cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    log.info("wrote %s", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
