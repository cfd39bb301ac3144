"""The operator's top-down map of a scenario: walls, where the robot cannot stand, places."""

from __future__ import annotations

import logging

import numpy as np
from shapely.geometry import LineString

from guide_agent.kiosk.models import XY, FloorPlan, Place
from svp.cache import load_or_build_navgrid
from svp.errors import SvpError
from svp.navgrid import NavGrid
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Height of the cut that draws the walls (above counters' feet, below most signs).
CUT_HEIGHT_M = 1.0
#: Paths are simplified to this tolerance (metres) before they are drawn.
PATH_TOLERANCE_M = 0.1


Rect = tuple[float, float, float, float]


def _r(v: float) -> float:
    return round(float(v), 3)


def wall_segments(scenario: Scenario, *, cut_height_m: float) -> list[Rect]:
    """Segments (x0, y0, x1, y1) of the mesh cut at ``cut_height_m`` above the floor."""
    section = scenario.mesh.section(
        plane_origin=[0.0, 0.0, scenario.floor_z + cut_height_m], plane_normal=[0.0, 0.0, 1.0]
    )
    if section is None:
        return []
    points = np.asarray(section.vertices)[:, :2]
    out: list[Rect] = []
    for entity in section.entities:
        idx = np.asarray(entity.points)
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            (x0, y0), (x1, y1) = points[a], points[b]
            out.append((_r(x0), _r(y0), _r(x1), _r(y1)))
    return out


def blocked_runs(navgrid: NavGrid) -> list[Rect]:
    """Rectangles (x, y, width, height) covering the grid's blocked cells, one per run in a row."""
    res = navgrid.resolution_m
    x0, y0, _, _ = navgrid.bounds_xy
    out: list[Rect] = []
    for iy, row in enumerate(np.asarray(navgrid.free)):
        blocked = np.concatenate([[False], ~row, [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(blocked))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            out.append((_r(x0 + start * res), _r(y0 + iy * res), _r((stop - start) * res), _r(res)))
    return out


class FloorMap:
    """The map of one scenario (``plan``) and the navigation grid its paths are drawn on.

    Walls are the mesh cut by a horizontal plane at :data:`CUT_HEIGHT_M` above the floor (crisp
    lines, railings and counters included); the navigation grid (read from the planner's cache,
    built from the mesh when missing) gives the cells where the robot cannot stand, drawn as
    runs of cells per row, and the paths of a plan (shortest paths on free floor, simplified).
    """

    def __init__(self, scenario: Scenario, *, navgrid: NavGrid | None = None) -> None:
        self.scenario = scenario
        if navgrid is None:
            try:
                navgrid = load_or_build_navgrid(scenario)
            except (SvpError, ValueError) as exc:  # the map still has its walls
                log.warning("no navigation grid for the operator's map: %s", exc)
        self.navgrid = navgrid
        xmin, ymin, xmax, ymax = scenario.bounds_xy
        base = scenario.base
        self.plan = FloorPlan(
            scenario=scenario.name,
            bounds=(xmin, ymin, xmax, ymax),
            cut_height_m=CUT_HEIGHT_M,
            walls=wall_segments(scenario, cut_height_m=CUT_HEIGHT_M),
            blocked=[] if navgrid is None else blocked_runs(navgrid),
            base=XY(x=base.x, y=base.y),
            destinations=[
                Place(name=d.name, title=d.spoken, x=d.position[0], y=d.position[1])
                for d in scenario.spec.destinations
            ],
            landmarks=[self._landmark_place(lm.name) for lm in scenario.landmarks],
        )

    def _landmark_place(self, name: str) -> Place:
        center = self.scenario.landmark(name).center
        title = self.scenario.landmark_title(name) or name
        return Place(name=name, title=title, x=float(center[0]), y=float(center[1]))

    def landmark_xy(self, name: str) -> XY | None:
        try:
            center = self.scenario.landmark(name).center
        except SvpError:
            return None
        return XY(x=float(center[0]), y=float(center[1]))

    def path(
        self, start: tuple[float, float], goal: tuple[float, float]
    ) -> list[tuple[float, float]]:
        """A shortest path on free floor from ``start`` to ``goal``, simplified; the straight
        line when there is no grid or no path."""
        line = [start, goal]
        if self.navgrid is not None:
            try:
                cells = self.navgrid.path(start, goal)
                line = [start, *((float(x), float(y)) for x, y in cells[1:-1]), goal]
            except (SvpError, ValueError) as exc:
                log.debug("no path from %s to %s: %s", start, goal, exc)
        if len(line) > 2:
            line = list(LineString(line).simplify(PATH_TOLERANCE_M).coords)
        return [(round(float(x), 3), round(float(y), 3)) for x, y in line]
