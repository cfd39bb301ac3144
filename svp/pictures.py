"""Pictures of a plan, so people can judge it by looking (paper Fig. 3, 4, 5 and 9).

* ``visitor_views.png`` / ``guide_views.png``: what the visitor (the robot) sees from its
  initial and its planned position, looking at the pointed landmark, with the landmark's
  silhouette outlined (a colour render with lights; the outline comes from a segmentation
  render of the same camera). The other agent stands in both renders as the planner models
  it, a cylinder from the floor to ``head_clearance_m`` above its eyes, so the outline loses
  what the body hides; the score under each view is the planner's measurement (rays, that
  cylinder stopping them), in visibility units, beside the threshold it must reach.
* ``plan.png``: the top-down plan: floor plan cut from the mesh at 1 m, blocked cells, both
  start positions, both placements with headings, the pointing triangle with its three 3-D
  angles (a1 at the landmark, a2 at the visitor, a3 at the guide; a2 against the side-by-side
  window when it is on), the guiding paths, the route directions the visitor is given (the
  legs of :mod:`svp.routes` from the planned placement to the destination or the pointed
  route's exit, each step numbered where it happens, the numbered steps' words under the
  map), the landmarks labelled, a legend and a scale in metres.
* ``slice_<landmark>_<height>.png``: one landmark's visibility grid at one eye height over the
  floor plan, transparent where the landmark is not visible, with a colour bar.

``svp render`` (``add_arguments`` / ``run``) writes them; :func:`write_plan_pictures` is the
API the guide agent's demo calls for each task. Drawing uses matplotlib's Agg canvas through
``Figure`` objects (no pyplot state), so it runs headless and in threads.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import sys
import textwrap
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import trimesh
from matplotlib import colors as mcolors
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure
from matplotlib.patches import Arc, Circle, FancyArrowPatch, Polygon, Rectangle
from matplotlib.transforms import Bbox
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
from pydantic import ValidationError

from svp.bodies import Cylinders
from svp.cost import triangle_angles
from svp.errors import RequestError, SvpError, condense
from svp.models import VISIBILITY_UNIT_SR, PlannerParams, PlanRequest, PlanResult
from svp.navgrid import NavGrid
from svp.raycast import SceneRaycaster
from svp.render import (
    RenderUnavailableError,
    SceneArrays,
    SegmentationRenderer,
    camera_pose,
    import_pyrender,
    render_scene,
)
from svp.routes.directions import Directions
from svp.routes.models import RouteStep
from svp.routes.service import DirectionsService
from svp.routes.words import default_wording
from svp.scenario import DestinationSpec, Scenario, load_scenario

log = logging.getLogger(__name__)

#: Margin around the agents in the plan's close-up (m).
CLOSE_UP_MARGIN_M = 2.0
#: Height above the floor of the cut that draws the floor plan (walls, not tables or signs).
FLOOR_PLAN_CUT_M = 1.0
#: Size of a perspective view (4:3, like a camera).
VIEW_WIDTH_PX = 640
VIEW_HEIGHT_PX = 480
#: Narrowest and widest vertical field of view of a perspective view.
MIN_YFOV_RAD = math.radians(50.0)
MAX_YFOV_RAD = math.radians(90.0)

GUIDE_COLOUR = "#1f5fbf"
VISITOR_COLOUR = "#1a9641"
POINTED_COLOUR = "#d7191c"
LANDMARK_COLOUR = "#e08a00"
#: The route directions the visitor is given: its legs and numbered steps.
ROUTE_COLOUR = "#7b3294"
OUTLINE_COLOUR = "#ffe600"
BLOCKED_COLOUR = "#c8c8c8"
#: trimesh's colour for a mesh nobody coloured: such nodes get a colour by role instead.
TRIMESH_DEFAULT_RGBA = (102, 102, 102, 255)
FLOOR_RGBA = (0.80, 0.74, 0.62, 1.0)
WALL_RGBA = (0.86, 0.86, 0.84, 1.0)
#: Cost terms named in the plan's title (the rest stay in the PlanResult).
PLAN_TITLE_TERMS = (
    "t_guide_s",
    "t_indic_s",
    "t_destination_s",
    "t_return_s",
    "visitor_score",
    "guide_score",
)
LANDMARK_PALETTE = ("#e6550d", "#3182bd", "#31a354", "#756bb1", "#de2d26", "#fd8d3c", "#6baed6")


# ---------------------------------------------------------------------------------------------
# Floor plan and landmarks, shared by the plan and the slice


def floor_plan_segments(scenario: Scenario, *, cut_m: float = FLOOR_PLAN_CUT_M) -> np.ndarray:
    """float[n, 2, 2]: the mesh cut by the horizontal plane ``cut_m`` above the floor."""
    z = scenario.floor_z + cut_m
    lines = trimesh.intersections.mesh_plane(
        scenario.mesh, plane_normal=[0.0, 0.0, 1.0], plane_origin=[0.0, 0.0, z]
    )
    if len(lines) == 0:
        return np.zeros((0, 2, 2))
    return np.asarray(lines)[:, :, :2]


def landmark_footprint(mesh: trimesh.Trimesh) -> np.ndarray:
    """float[k, 2]: convex hull of the landmark seen from above (a thin sign gives a sliver)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(mesh.vertices)[:, :2]
    try:
        hull = ConvexHull(pts)
        return np.asarray(pts[hull.vertices])
    except (QhullError, ValueError):  # degenerate: all points on a line
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def _grid_extent(navgrid: NavGrid) -> tuple[float, float, float, float]:
    xmin, ymin, xmax, ymax = navgrid.bounds_xy
    return (xmin, xmax, ymin, ymax)


def _halo(width: float = 3.0) -> list[Any]:
    return [patheffects.withStroke(linewidth=width, foreground="white")]


def draw_floor_plan(ax: Axes, scenario: Scenario, navgrid: NavGrid | None) -> None:
    """Blocked cells in light grey, the 1 m cut of the mesh in black."""
    if navgrid is not None:
        blocked = np.ma.masked_where(navgrid.free, np.ones(navgrid.shape))
        ax.imshow(
            blocked,
            origin="lower",
            extent=_grid_extent(navgrid),
            cmap=mcolors.ListedColormap([BLOCKED_COLOUR]),
            alpha=0.55,
            interpolation="nearest",
            zorder=0,
        )
        # an image has no legend entry: an empty patch of its colour stands for it
        ax.add_patch(
            Rectangle((0, 0), 0, 0, facecolor=BLOCKED_COLOUR, alpha=0.55, label="no room to stand")
        )
    segs = floor_plan_segments(scenario)
    if len(segs):
        ax.add_collection(
            LineCollection(
                list(segs),
                colors="#202020",
                linewidths=1.2,
                zorder=2,
                label=f"walls, cut {FLOOR_PLAN_CUT_M:g} m above the floor",
            )
        )


def draw_landmarks(ax: Axes, scenario: Scenario, *, pointed: str | None) -> list[Label]:
    """Every landmark's footprint, the pointed one in red; their labels, to place last."""
    labels: list[Label] = []
    for lm in scenario.landmarks:
        colour = POINTED_COLOUR if lm.name == pointed else LANDMARK_COLOUR
        foot = landmark_footprint(lm.mesh)
        ax.add_patch(
            Polygon(foot, closed=True, facecolor=colour, edgecolor=colour, lw=2.0, zorder=4)
        )
        c = lm.center
        label = Label(
            text=lm.name, x=float(c[0]), y=float(c[1]), colour=colour, bold=lm.name == pointed
        )
        if lm.name == pointed:
            labels.insert(0, label)  # placed first: it gets the best spot
        else:
            labels.append(label)
    return labels


@dataclass(frozen=True, kw_only=True)
class Label:
    """A text to put next to a point of a map."""

    text: str
    x: float
    y: float
    colour: str
    bold: bool = False
    #: drawn in a circle of its colour (a route step's number)
    boxed: bool = False
    #: the text artist's gid, so the picture's parts can be found again
    gid: str | None = None


#: Where a label may go around its point: (dx, dy) in points, horizontal and vertical anchor.
_LABEL_SPOTS: tuple[tuple[float, float, str, str], ...] = (
    (6, 6, "left", "bottom"),
    (-6, 6, "right", "bottom"),
    (6, -6, "left", "top"),
    (-6, -6, "right", "top"),
    (0, 9, "center", "bottom"),
    (0, -9, "center", "top"),
    (10, 0, "left", "center"),
    (-10, 0, "right", "center"),
)


def place_labels(fig: Figure, ax: Axes, labels: Sequence[Label]) -> None:
    """Put each label at the first spot around its point that overlaps no label placed before.

    Needs the figure laid out (drawn once) so text extents are final; a label that finds no
    free spot near its point goes farther, with a leader line. The axes' markers (scatter
    points: the agents, the destination, the route's steps) are avoided too.
    """
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    placed: list[Any] = _marker_boxes(fig, ax)
    x0, x1 = sorted(ax.get_xlim())
    y0, y1 = sorted(ax.get_ylim())
    for label in labels:
        if not (x0 <= label.x <= x1 and y0 <= label.y <= y1):
            continue
        best: Any = None
        best_overlap = math.inf
        # a number in a circle stands off further, so the circle leaves its point visible
        spread = 2.0 if label.boxed else 1.0
        for scale in (1.0, 3.0):
            for dx, dy, ha, va in _LABEL_SPOTS:
                text = ax.annotate(
                    label.text,
                    xy=(label.x, label.y),
                    xytext=(dx * scale * spread, dy * scale * spread),
                    textcoords="offset points",
                    ha=ha,
                    va=va,
                    fontsize=8.5 if not label.bold else 9.5,
                    color=label.colour,
                    fontweight="bold" if label.bold else "normal",
                    path_effects=None if label.boxed else _halo(),
                    bbox=(
                        {
                            "boxstyle": "circle,pad=0.2",
                            "facecolor": "white",
                            "edgecolor": label.colour,
                            "lw": 1.2,
                        }
                        if label.boxed
                        else None
                    ),
                    zorder=11,
                    gid=label.gid,
                    arrowprops=(
                        {"arrowstyle": "-", "color": label.colour, "lw": 0.7}
                        if scale > 1.0
                        else None
                    ),
                )
                box = text.get_window_extent(renderer)
                patch = text.get_bbox_patch()
                if patch is not None:  # the circle is part of what must not overlap
                    text.update_bbox_position_size(renderer)
                    box = Bbox.union([box, patch.get_window_extent(renderer)])
                box = box.padded(1.5)
                overlap = sum(_area(box, other) for other in placed)
                if overlap < best_overlap:
                    if best is not None:
                        best[0].remove()
                    best, best_overlap = (text, box), overlap
                else:
                    text.remove()
                if best_overlap == 0.0:
                    break
            if best_overlap == 0.0:
                break
        assert best is not None
        placed.append(best[1])


def _marker_boxes(fig: Figure, ax: Axes) -> list[Bbox]:
    """Display boxes of the axes' scatter markers in view, for labels to stay off them."""
    boxes = []
    view = ax.bbox
    for coll in ax.collections:
        if not isinstance(coll, PathCollection):
            continue
        offsets = np.asarray(coll.get_offsets(), dtype=float).reshape(-1, 2)
        if not len(offsets):
            continue
        pts = coll.get_offset_transform().transform(offsets)
        sizes = np.broadcast_to(np.asarray(coll.get_sizes(), dtype=float), (len(pts),))
        radii = np.sqrt(sizes) / 2.0 * fig.dpi / 72.0
        for (x, y), r in zip(pts, radii, strict=True):
            if view.x0 <= x <= view.x1 and view.y0 <= y <= view.y1:
                boxes.append(Bbox.from_extents(x - r, y - r, x + r, y + r))
    return boxes


def _area(a: Any, b: Any) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return float(w * h) if w > 0 and h > 0 else 0.0


def _add_scale_bar(ax: Axes, span_m: float) -> None:
    length = _nice_length(span_m / 5.0)
    bar = AnchoredSizeBar(
        ax.transData,
        length,
        f"{length:g} m",
        loc="lower left",
        pad=0.4,
        color="black",
        frameon=True,
        size_vertical=span_m / 200.0,
    )
    ax.add_artist(bar)


def _nice_length(x: float) -> float:
    """1, 2 or 5 times a power of ten, not above ``x``."""
    if x <= 0:
        return 1.0
    p = 10.0 ** math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * p <= x:
            return m * p
    return p


def _setup_map_axes(
    ax: Axes,
    scenario: Scenario,
    navgrid: NavGrid | None,
    include: Sequence[tuple[float, float]] = (),
) -> float:
    """Limits over the map (and the points to ``include``, e.g. a destination off the map)."""
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    if navgrid is not None:
        gx0, gy0, gx1, gy1 = navgrid.bounds_xy
        xmin, ymin, xmax, ymax = min(xmin, gx0), min(ymin, gy0), max(xmax, gx1), max(ymax, gy1)
    for x, y in include:
        xmin, ymin, xmax, ymax = min(xmin, x), min(ymin, y), max(xmax, x), max(ymax, y)
    pad = 0.03 * max(xmax - xmin, ymax - ymin, 1.0)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="#e8e8e8", lw=0.5)
    ax.set_axisbelow(True)
    return max(xmax - xmin, ymax - ymin)


def _map_figure(scenario: Scenario) -> tuple[Figure, Axes]:
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    aspect = max(ymax - ymin, 1.0) / max(xmax - xmin, 1.0)
    width_in = 9.0
    map_width_in = 8.0
    height_in = float(np.clip(map_width_in * aspect + 1.5, 4.5, 11.0))
    fig = Figure(figsize=(width_in, height_in), dpi=110, layout="constrained")
    return fig, fig.add_subplot(1, 1, 1)


# ---------------------------------------------------------------------------------------------
# The top-down plan (paper Fig. 5)


def _safe_path(
    navgrid: NavGrid | None, start: tuple[float, float], goal: tuple[float, float]
) -> np.ndarray | None:
    """The navgrid's shortest path from start to goal (None, logged, when there is none).

    A goal off the free floor (a destination where the visitor leaves the map) is reached
    through the grid's exit point towards it, then a straight last leg.
    """
    if navgrid is None:
        return np.array([start, goal])
    try:
        try:
            path = navgrid.path(start, goal)
        except RequestError:
            exit_xy = navgrid.exit_point(goal[0], goal[1], from_xy=start)
            path = navgrid.path(start, exit_xy)
    except RequestError as exc:
        log.warning("no path drawn: %s", exc)
        return None
    return np.vstack([start, path, goal])


@dataclass(frozen=True, kw_only=True)
class PlanRoute:
    """The route directions the visitor is given at the planned placement (:mod:`svp.routes`):
    from there to the destination, or to where the pointed route leaves the map."""

    #: the scenario destination the request is for
    destination: DestinationSpec
    #: the landmark the robot points at (the directions' first step refers to it)
    pointed: str | None
    #: where the visitor heads for: the destination or the route's exit, as planned
    goal_xy: tuple[float, float]
    directions: Directions
    #: the words of each step, in the order of ``directions.route.steps``
    words: tuple[str, ...]

    @property
    def path(self) -> list[tuple[float, float]]:
        return self.directions.route.path

    @property
    def steps(self) -> list[RouteStep]:
        return self.directions.route.steps

    def caption(self) -> list[str]:
        """The numbered steps' words, one line each ("1. Walk towards ...")."""
        return [f"{i}. {w}" for i, w in enumerate(self.words, start=1)]


def _same_point(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return math.dist(a, b) < 1e-6


def scenario_destination(
    scenario: Scenario, request: PlanRequest, result: PlanResult
) -> tuple[DestinationSpec, tuple[float, float]] | None:
    """The scenario destination a request is for, and the point the plan heads for.

    The point is the chosen landmark's ``destination`` (its route's exit) or the request's
    destination; the scenario destination is the one at the request's destination point,
    else one with a route leaving the map at that point (None when none matches: a request
    made by hand for a point of its own).
    """
    chosen = _chosen_route(request, result)
    target = request.destination.as_tuple()
    goal = chosen.destination.as_tuple() if chosen is not None and chosen.destination else target
    dests = scenario.spec.destinations
    for d in dests:
        if _same_point(d.position, target):
            return d, goal
    for d in dests:
        if _same_point(d.position, goal) or any(
            r.exit is not None and _same_point(r.exit, goal) for r in d.routes
        ):
            return d, goal
    return None


def plan_route(
    scenario: Scenario,
    navgrid: NavGrid | None,
    request: PlanRequest,
    result: PlanResult,
    *,
    service: DirectionsService | None = None,
) -> PlanRoute | None:
    """The directions the visitor is given from the planned placement, computed from the
    building; None (logged at INFO) when the plan has no placement, the request's destination
    is none of the scenario's, or no directions can be computed. Never raises for those."""
    if result.status != "ok" or result.visitor is None:
        return None
    if navgrid is None:
        log.info("no route drawn: no navigation grid")
        return None
    found = scenario_destination(scenario, request, result)
    if found is None:
        x, y = request.destination.as_tuple()
        log.info(
            "no route drawn: the request's destination (%.2f, %.2f) is none of the "
            "destinations of scenario %r",
            x,
            y,
            scenario.name,
        )
        return None
    dest, point = found
    start = result.visitor.as_tuple()
    pointed = result.landmark
    try:
        svc = service if service is not None else DirectionsService(scenario, navgrid)
        goal = navgrid.exit_point(point[0], point[1], from_xy=start)
        directions = svc.directions(
            destination=dest.name, start_xy=start, pointed=pointed, goal_xy=goal
        )
        wording = default_wording()
        words = tuple(
            wording.step(s, destination=dest.spoken, pointed=pointed, landmarks=svc.landmarks)
            for s in directions.route.steps
        )
    except (SvpError, ValueError) as exc:  # RequestError is both
        log.info("no route drawn to %s: %s", dest.name, _one_line(exc))
        return None
    return PlanRoute(
        destination=dest, pointed=pointed, goal_xy=goal, directions=directions, words=words
    )


#: gid of the route's line and of its steps' numbers on the plan.
ROUTE_GID = "route"
ROUTE_STEP_GID = "route-step"


def draw_route(
    ax: Axes, route: PlanRoute, *, destination_xy: tuple[float, float] | None = None
) -> list[Label]:
    """The route's legs (its ``path``, as given), a dot at each step and the steps' numbers
    as labels to place (1 where the visitor sets off, then each turn, pass and the arrival,
    each at its step's ``at``). A dotted last bit joins the route's end to
    ``destination_xy`` when the route stops short of it (where the visitor leaves the map)."""
    path = np.asarray(route.path, dtype=float).reshape(-1, 2)
    ax.plot(
        path[:, 0],
        path[:, 1],
        color=ROUTE_COLOUR,
        lw=2.2,
        solid_capstyle="round",
        path_effects=[patheffects.Stroke(linewidth=4.4, foreground="white"), patheffects.Normal()],
        zorder=5,
        gid=ROUTE_GID,
        label="directions computed from the building (steps numbered)",
    )
    if (
        destination_xy is not None
        and len(path)
        and not _same_point((float(path[-1, 0]), float(path[-1, 1])), destination_xy)
    ):
        ax.plot(
            [path[-1, 0], destination_xy[0]],
            [path[-1, 1], destination_xy[1]],
            color=ROUTE_COLOUR,
            lw=1.2,
            ls=":",
            zorder=5,
        )
    at = np.array([s.at for s in route.steps], dtype=float).reshape(-1, 2)
    ax.scatter(
        at[:, 0],
        at[:, 1],
        s=22,
        marker="o",
        facecolor="white",
        edgecolor=ROUTE_COLOUR,
        lw=1.4,
        zorder=7,
    )
    return [
        Label(
            text=str(i),
            x=float(s.at[0]),
            y=float(s.at[1]),
            colour=ROUTE_COLOUR,
            bold=True,
            boxed=True,
            gid=ROUTE_STEP_GID,
        )
        for i, s in enumerate(route.steps, start=1)
    ]


def _heading_arrow(ax: Axes, x: float, y: float, yaw: float, colour: str, length_m: float) -> None:
    ax.add_patch(
        FancyArrowPatch(
            (x, y),
            (x + length_m * math.cos(yaw), y + length_m * math.sin(yaw)),
            arrowstyle="-|>",
            mutation_scale=14,
            color=colour,
            lw=2.0,
            zorder=8,
        )
    )


@dataclass(frozen=True, kw_only=True)
class TriangleAngles:
    """The pointing triangle's angles (paper Fig. 2), 3-D, between the eyes at their heights
    and the landmark's centre: a1 at the landmark, a2 at the visitor, a3 at the guide."""

    deg: tuple[float, float, float]
    #: (centre, half-width) of the side-by-side window on a2 in degrees; None when it is off
    window_deg: tuple[float, float] | None

    @property
    def shown_deg(self) -> tuple[int, int, int]:
        """Whole degrees that still sum to 180 (largest remainders rounded up)."""
        floors = [math.floor(a) for a in self.deg]
        short = int(round(180.0 - sum(floors)))
        order = sorted(range(3), key=lambda i: self.deg[i] - floors[i], reverse=True)
        for i in order[: max(0, min(3, short))]:
            floors[i] += 1
        return (floors[0], floors[1], floors[2])

    @property
    def a2_in_window(self) -> bool | None:
        if self.window_deg is None:
            return None
        centre, tolerance = self.window_deg
        return abs(self.deg[1] - centre) <= tolerance + 1e-9

    def texts(self) -> tuple[str, str, str]:
        """The labels, e.g. "a1 34°", "a2 82° (in window 80±15°)", "a3 64°"."""
        a1, a2, a3 = self.shown_deg
        second = f"a2 {a2}°"
        if self.window_deg is not None:
            where = "in" if self.a2_in_window else "outside"
            centre, tolerance = self.window_deg
            second += f" ({where} window {centre:.0f}±{tolerance:.0f}°)"
        return (f"a1 {a1}°", second, f"a3 {a3}°")


def pointing_triangle_angles(
    scenario: Scenario, request: PlanRequest, result: PlanResult
) -> TriangleAngles | None:
    """The angles of the planned placement's pointing triangle (None without a placement)."""
    if result.status != "ok" or result.guide is None or result.visitor is None:
        return None
    if result.landmark is None:
        return None
    floor = scenario.floor_z
    guide_eye = np.array([result.guide.x, result.guide.y, floor + request.guide_model.eye_height_m])
    visitor_eye = np.array(
        [result.visitor.x, result.visitor.y, floor + request.visitor_model.eye_height_m]
    )
    centre = scenario.landmark(result.landmark).center
    a1, a2, a3 = (float(np.degrees(a)) for a in triangle_angles(guide_eye, visitor_eye, centre))
    params: PlannerParams = request.params
    window = None
    if getattr(params, "side_by_side", True):
        window = (
            math.degrees(getattr(params, "side_by_side_angle_rad", math.radians(80.0))),
            math.degrees(getattr(params, "side_by_side_tolerance_rad", math.radians(15.0))),
        )
    return TriangleAngles(deg=(a1, a2, a3), window_deg=window)


#: The triangle's corners in TriangleAngles order.
_CORNERS = ("landmark", "visitor", "guide")


def draw_triangle_angles(
    ax: Axes,
    corners_xy: Sequence[tuple[float, float]],
    angles: TriangleAngles,
    *,
    at: Collection[str] = _CORNERS,
) -> list[Label]:
    """An arc in each corner named in ``at`` (of ``corners_xy``: landmark, visitor, guide, on
    the map) and its label to place; the values are the 3-D angles, the arcs their corners."""
    pts = np.asarray(corners_xy, dtype=float)
    labels = []
    for i, (name, text) in enumerate(zip(_CORNERS, angles.texts(), strict=True)):
        if name not in at:
            continue
        others = pts[[j for j in range(3) if j != i]] - pts[i]
        lengths = np.linalg.norm(others, axis=1)
        if lengths.min() < 1e-6:
            continue
        t = np.degrees(np.arctan2(others[:, 1], others[:, 0]))
        sweep = (t[1] - t[0]) % 360.0
        start = t[0] if sweep <= 180.0 else t[1]
        sweep = sweep if sweep <= 180.0 else 360.0 - sweep
        radius = 0.3 * float(lengths.min())
        ax.add_patch(
            Arc(
                (float(pts[i, 0]), float(pts[i, 1])),
                2.0 * radius,
                2.0 * radius,
                theta1=float(start),
                theta2=float(start + sweep),
                color=POINTED_COLOUR,
                lw=1.6,
                zorder=8,
            )
        )
        mid = math.radians(float(start + sweep / 2.0))
        outside = i == 1 and angles.a2_in_window is False
        labels.append(
            Label(
                text=text,
                x=float(pts[i, 0] + radius * math.cos(mid)),
                y=float(pts[i, 1] + radius * math.sin(mid)),
                colour=POINTED_COLOUR,
                bold=outside,
            )
        )
    return labels


def draw_plan(
    ax: Axes,
    *,
    scenario: Scenario,
    navgrid: NavGrid | None,
    request: PlanRequest,
    result: PlanResult,
    arrow_m: float | None = None,
    angles_at: Collection[str] = _CORNERS,
    route: PlanRoute | None | Literal["auto"] = "auto",
) -> list[Label]:
    """Everything of the plan on one map axes; returns the labels to place last (landmarks,
    the pointing triangle's angles at the corners named in ``angles_at``, the route's step
    numbers).

    ``route``: the directions the visitor is given (:func:`plan_route`), drawn instead of the
    plain way to the destination; "auto" computes them on ``navgrid``, None draws none.
    """
    g0, v0 = request.guide.as_tuple(), request.visitor.as_tuple()
    dest = request.destination.as_tuple()
    chosen = _chosen_route(request, result)
    if chosen is not None and chosen.destination is not None:
        dest = chosen.destination.as_tuple()
    span = _setup_map_axes(ax, scenario, navgrid, include=(g0, v0, dest))
    draw_floor_plan(ax, scenario, navgrid)
    pointed = result.landmark
    labels = draw_landmarks(ax, scenario, pointed=pointed)
    arrow_m = max(0.5, span / 40.0) if arrow_m is None else arrow_m

    ok = result.status == "ok" and result.guide is not None and result.visitor is not None
    if ok:
        assert result.guide is not None and result.visitor is not None
        gp, vp = result.guide.as_tuple(), result.visitor.as_tuple()
        guide_path = _safe_path(navgrid, g0, gp)
        visitor_path = _safe_path(navgrid, v0, vp)
        if route == "auto":
            route = plan_route(scenario, navgrid, request, result)
        remaining = _safe_path(navgrid, vp, dest) if route is None else None
        back = _safe_path(navgrid, gp, g0)
        if back is not None:
            ax.plot(
                *back.T,
                color=GUIDE_COLOUR,
                lw=1.0,
                ls=":",
                alpha=0.8,
                zorder=5,
                label="guide returns",
            )
        if remaining is not None:
            ax.plot(
                *remaining.T,
                color=VISITOR_COLOUR,
                lw=1.8,
                ls="--",
                zorder=5,
                label="visitor's way to the destination",
            )
        route_labels = [] if route is None else draw_route(ax, route, destination_xy=dest)
        if guide_path is not None:
            ax.plot(*guide_path.T, color=GUIDE_COLOUR, lw=2.5, zorder=6, label="guide's path")
        if visitor_path is not None:
            ax.plot(
                *visitor_path.T,
                color=VISITOR_COLOUR,
                lw=2.5,
                zorder=6,
                label="visitor's path (guided)" if result.guiding else "visitor's path",
            )
        first = 1 if labels and labels[0].text == pointed else 0
        labels[first:first] = route_labels  # after the pointed landmark (and its angles)
        if pointed is not None:
            c = scenario.landmark(pointed).center
            tri = np.array([gp, vp, (c[0], c[1])])
            ax.add_patch(
                Polygon(
                    tri,
                    closed=True,
                    facecolor=POINTED_COLOUR,
                    alpha=0.12,
                    edgecolor="none",
                    zorder=3,
                )
            )
            ax.add_patch(
                Polygon(
                    tri,
                    closed=True,
                    fill=False,
                    edgecolor=POINTED_COLOUR,
                    lw=1.2,
                    ls="--",
                    zorder=3,
                    label=f"pointing triangle ({pointed})",
                )
            )
            angles = pointing_triangle_angles(scenario, request, result)
            if angles is not None:
                angle_labels = draw_triangle_angles(
                    ax, [(float(c[0]), float(c[1])), vp, gp], angles, at=angles_at
                )
                labels[first:first] = angle_labels  # right after the pointed landmark
        ax.scatter(
            *gp,
            s=110,
            marker="s",
            color=GUIDE_COLOUR,
            edgecolor="black",
            zorder=9,
            label="guide placement",
        )
        ax.scatter(
            *vp,
            s=110,
            marker="o",
            color=VISITOR_COLOUR,
            edgecolor="black",
            zorder=9,
            label="visitor placement",
        )
        _heading_arrow(ax, gp[0], gp[1], result.guide.yaw, GUIDE_COLOUR, arrow_m)
        _heading_arrow(ax, vp[0], vp[1], result.visitor.yaw, VISITOR_COLOUR, arrow_m)
    ax.scatter(
        *g0,
        s=110,
        marker="s",
        facecolor="white",
        edgecolor=GUIDE_COLOUR,
        lw=2.0,
        zorder=9,
        label="guide start",
    )
    ax.scatter(
        *v0,
        s=110,
        marker="o",
        facecolor="white",
        edgecolor=VISITOR_COLOUR,
        lw=2.0,
        zorder=9,
        label="visitor start",
    )
    ax.scatter(*dest, s=260, marker="*", color="black", zorder=9, label="destination")
    return labels


def close_up_box(
    scenario: Scenario, request: PlanRequest, result: PlanResult
) -> tuple[float, float, float, float] | None:
    """(xmin, ymin, xmax, ymax) around the agents (and the pointed landmark when near), or
    None when that region is not much smaller than the map (no close-up needed)."""
    pts = [request.guide.as_tuple(), request.visitor.as_tuple()]
    if result.guide is not None and result.visitor is not None:
        pts += [result.guide.as_tuple(), result.visitor.as_tuple()]
    xy = np.asarray(pts)
    if result.landmark is not None:
        c = scenario.landmark(result.landmark).center[:2]
        if float(np.linalg.norm(c - xy[-1])) < 8.0:
            xy = np.vstack([xy, c])
    margin = CLOSE_UP_MARGIN_M
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    side = float(max(hi - lo))
    mid = (lo + hi) / 2.0
    lo, hi = mid - side / 2.0, mid + side / 2.0
    bx0, by0, bx1, by1 = scenario.bounds_xy
    if side > 0.45 * max(bx1 - bx0, by1 - by0):
        return None
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def write_plan_picture(
    path: Path,
    *,
    scenario: Scenario,
    navgrid: NavGrid | None,
    request: PlanRequest,
    result: PlanResult,
) -> Path:
    """Fig. 5: the plan over the whole map, and a close-up on the agents when the map is big;
    the route directions the visitor is given drawn on both, their numbered steps' words
    under the maps."""
    box = close_up_box(scenario, request, result)
    route = plan_route(scenario, navgrid, request, result)
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    aspect = max(ymax - ymin, 1.0) / max(xmax - xmin, 1.0)
    map_w_in = 8.5
    height_in = float(np.clip(map_w_in * aspect + 2.2, 5.0, 12.0))
    width_in = map_w_in + (height_in - 1.5 if box is not None else 0.0) + 0.6
    caption = [] if route is None else _route_caption(route, width_in)
    fig_h_in = height_in + ROUTE_CAPTION_LINE_IN * len(caption)  # the maps keep their size
    fig = Figure(figsize=(width_in, fig_h_in), dpi=110, layout="constrained")
    if box is None:
        axes = [fig.add_subplot(1, 1, 1)]
    else:
        grid = fig.add_gridspec(1, 2, width_ratios=[map_w_in, height_in - 1.5])
        axes = [fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])]
    span = max(xmax - xmin, ymax - ymin)
    panels: list[tuple[Axes, list[Label]]] = []
    labels = draw_plan(
        axes[0],
        scenario=scenario,
        navgrid=navgrid,
        request=request,
        result=result,
        angles_at=_CORNERS if box is None else _corners_outside(scenario, result, box),
        route=route,
    )
    _add_scale_bar(axes[0], span)
    panels.append((axes[0], labels))
    if box is not None:
        close = axes[1]
        side = box[2] - box[0]
        labels = draw_plan(
            close,
            scenario=scenario,
            navgrid=navgrid,
            request=request,
            result=result,
            arrow_m=side / 10.0,
            route=route,
        )
        close.set_xlim(box[0], box[2])
        close.set_ylim(box[1], box[3])
        close.set_title("close-up", fontsize=10)
        _add_scale_bar(close, side)
        axes[0].add_patch(
            Polygon(
                [(box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3])],
                closed=True,
                fill=False,
                edgecolor="black",
                lw=1.0,
                ls=(0, (4, 3)),
                zorder=12,
            )
        )
        panels.append((close, labels))
    handles, names = axes[0].get_legend_handles_labels()
    # the numbered steps' words head the legend (laid out with it, under the maps)
    legend = fig.legend(
        handles,
        names,
        loc="outside lower center",
        ncols=4,
        fontsize=9,
        frameon=False,
        title="\n".join(caption) + "\n" if caption else None,  # a blank line before the keys
        title_fontsize=ROUTE_CAPTION_PT,
        alignment="left",
    )
    if caption:
        legend.get_title().set_gid(ROUTE_CAPTION_GID)
    fig.suptitle(
        _plan_title(request, result, pointing_triangle_angles(scenario, request, result)),
        fontsize=11,
    )
    _finish_with_labels(fig, panels)
    fig.savefig(path, bbox_inches="tight")
    return path


#: The route's words under the plan: font size (points), height of a line (inches), and the
#: gid of their text.
ROUTE_CAPTION_PT = 9.0
ROUTE_CAPTION_LINE_IN = 0.17
ROUTE_CAPTION_GID = "route-caption"


def _route_caption(route: PlanRoute, width_in: float) -> list[str]:
    """The caption's lines: a heading, then each numbered step, wrapped to the figure."""
    chars = max(40, int(width_in * 72.0 / (ROUTE_CAPTION_PT * 0.55)) - 4)
    d = route.directions
    dest = route.destination
    named = dest.name.replace("_", " ").lower() in dest.spoken.lower()
    where = dest.spoken if named else f"{dest.spoken} ({dest.name})"
    towards = f", pointing at {route.pointed}" if route.pointed else ""
    after = f"{d.complexity} step{'' if d.complexity == 1 else 's'} after setting off"
    heading = (
        f"Directions computed from the building, to {where}{towards} "
        f"(about {d.duration_s:.0f} s to say; {after}):"
    )
    lines = textwrap.wrap(heading, chars) or [heading]
    for i, text in enumerate(route.words, start=1):
        lines += textwrap.wrap(
            text, chars, initial_indent=f"{i:>2}. ", subsequent_indent="    "
        ) or [f"{i:>2}."]
    return lines


def _finish_with_labels(fig: Figure, panels: Sequence[tuple[Axes, Sequence[Label]]]) -> None:
    """Lay the figure out, freeze that layout, then place the labels where they fit."""
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    for ax, labels in panels:
        place_labels(fig, ax, labels)


def _chosen_route(request: PlanRequest, result: PlanResult) -> Any:
    for lm in request.landmarks:
        if lm.name == result.landmark and lm.route == result.route:
            return lm
    return None


def _corners_outside(
    scenario: Scenario, result: PlanResult, box: tuple[float, float, float, float]
) -> list[str]:
    """The triangle's corners that a close-up over ``box`` does not show."""
    if result.guide is None or result.visitor is None or result.landmark is None:
        return []
    c = scenario.landmark(result.landmark).center
    corners = ((float(c[0]), float(c[1])), result.visitor.as_tuple(), result.guide.as_tuple())
    return [
        name
        for name, (x, y) in zip(_CORNERS, corners, strict=True)
        if not (box[0] <= x <= box[2] and box[1] <= y <= box[3])
    ]


def _plan_title(
    request: PlanRequest, result: PlanResult, angles: TriangleAngles | None = None
) -> str:
    if result.status != "ok":
        reason = result.reason or "no reason given"
        return f"No solution: {_wrap(reason, 90)}"
    shown = [k for k in PLAN_TITLE_TERMS if k in result.cost_terms] or list(result.cost_terms)
    terms = ", ".join(f"{k} {result.cost_terms[k]:.1f}" for k in shown)
    guiding = "guiding" if result.guiding else "no guiding"
    cost = f"{result.cost:.2f}" if result.cost is not None else "?"
    title = f"Point at {result.landmark} ({guiding}); cost {cost}\n{_wrap(terms, 130)}"
    if angles is not None:
        a1, a2, a3 = angles.texts()
        title += (
            f"\npointing triangle: {a1} at the landmark, {a2} at the visitor, {a3} at the guide"
        )
    return title


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.wrap(text, width)) or text


# ---------------------------------------------------------------------------------------------
# Perspective views (paper Fig. 4 and 9)


@dataclass(frozen=True, kw_only=True)
class Body:
    """Another agent as the planner models it (:mod:`svp.bodies`): a solid cylinder from the
    floor to ``head_clearance_m`` above its eyes, hiding what lies behind it."""

    x: float
    y: float
    radius_m: float
    eye_height_m: float
    head_clearance_m: float
    rgba: tuple[float, float, float, float]

    @property
    def height_m(self) -> float:
        """Top of the cylinder above the floor."""
        return self.eye_height_m + self.head_clearance_m

    def blocker(self, floor_z: float) -> Cylinders:
        """The planner's cylinder of this body (one row)."""
        return Cylinders.standing(
            xy=np.array([[self.x, self.y]]),
            radius_m=self.radius_m,
            floor_z=floor_z,
            eye_height_m=self.eye_height_m,
            head_clearance_m=self.head_clearance_m,
        )

    def mesh(self, floor_z: float, *, z0: float = 0.0, z1: float | None = None) -> trimesh.Trimesh:
        """The cylinder (or its slice between ``z0`` and ``z1`` above the floor) as triangles:
        64 sides, within 0.12 % of the true radius."""
        top = self.height_m if z1 is None else z1
        c = trimesh.creation.cylinder(radius=self.radius_m, height=top - z0, sections=64)
        c.apply_translation([self.x, self.y, floor_z + (z0 + top) / 2.0])
        return c


@dataclass(frozen=True, kw_only=True)
class View:
    """One perspective: where the eyes are and what the picture says about it."""

    title: str
    eye: np.ndarray  # float[3]
    bodies: tuple[Body, ...]
    #: the score the planner asks of these eyes (None: not said)
    threshold: float | None = None


def _uniform_colour(mesh: trimesh.Trimesh) -> tuple[float, float, float, float] | None:
    """The mesh's own colour when it has one (not trimesh's default grey), as RGBA in [0, 1]."""
    visual = mesh.visual
    rgba: np.ndarray | None = None
    if isinstance(visual, trimesh.visual.ColorVisuals):
        if visual.kind is None:
            return None
        rgba = np.asarray(visual.face_colors, dtype=float).mean(axis=0)
    else:
        material = getattr(visual, "material", None)
        factor = getattr(material, "baseColorFactor", None)
        if factor is None:
            main = getattr(material, "main_color", None)
            factor = main
        if factor is not None:
            rgba = np.asarray(factor, dtype=float)
    if rgba is None:
        return None
    if rgba.max() > 1.0:
        rgba = rgba / 255.0
    if np.allclose(rgba * 255.0, TRIMESH_DEFAULT_RGBA, atol=1.5):
        return None
    return (float(rgba[0]), float(rgba[1]), float(rgba[2]), 1.0)


def _role_colours(scenario: Scenario) -> dict[str, tuple[float, float, float, float]]:
    """A colour for each mesh node: its own, else floor / wall / a landmark palette colour."""
    # Scenario.mesh is the nodes concatenated in order: each node's first face tells its
    # landmarks; a node of several landmarks (a group and its members) takes the first's colour
    faces = scenario.face_landmarks
    owner: dict[str, int] = {}
    first_face = 0
    for node, mesh in scenario.node_meshes.items():
        group = int(faces.face_group[first_face]) if len(mesh.faces) else -1
        holders = np.flatnonzero(faces.groups[group]) if group >= 0 else np.zeros(0, int)
        if len(holders):
            owner[node] = int(holders[0])
        first_face += len(mesh.faces)
    out: dict[str, tuple[float, float, float, float]] = {}
    for node, mesh in scenario.node_meshes.items():
        own = _uniform_colour(mesh)
        if node not in owner and float(mesh.bounds[1, 2]) <= scenario.floor_z + 0.05:
            out[node] = FLOOR_RGBA  # always: a floor the colour of the walls hides the corners
        elif own is not None:
            out[node] = own
        elif node in owner:
            out[node] = mcolors.to_rgba(LANDMARK_PALETTE[owner[node] % len(LANDMARK_PALETTE)])
        else:
            out[node] = WALL_RGBA
    return out


class ViewRenderer:
    """Colour and segmentation renders of the scenario from given eyes (one GL context each)."""

    def __init__(
        self, scenario: Scenario, *, width_px: int = VIEW_WIDTH_PX, height_px: int = VIEW_HEIGHT_PX
    ) -> None:
        self._pyrender = import_pyrender()
        self.scenario = scenario
        self.width_px = width_px
        self.height_px = height_px
        self._arrays = SceneArrays.from_scenario(scenario)
        self._static_meshes = self._merged_by_colour()
        self._seg: dict[float, SegmentationRenderer] = {}  # by field of view

    def _merged_by_colour(self) -> list[Any]:
        """One pyrender mesh per colour: per-node overhead dominates the render time."""
        pr = self._pyrender
        groups: dict[tuple[float, ...], list[trimesh.Trimesh]] = {}
        for node, rgba in _role_colours(self.scenario).items():
            groups.setdefault(tuple(round(c, 3) for c in rgba), []).append(
                self.scenario.node_meshes[node]
            )
        meshes = []
        for key, parts in groups.items():
            merged = trimesh.util.concatenate(
                [trimesh.Trimesh(p.vertices, p.faces, process=False) for p in parts]
            )
            material = pr.MetallicRoughnessMaterial(
                baseColorFactor=key, metallicFactor=0.0, roughnessFactor=0.9, doubleSided=True
            )
            meshes.append(pr.Mesh.from_trimesh(merged, material=material, smooth=False))
        return meshes

    def _body_mesh(self, body: Body) -> Any:
        """The body's cylinder in its colour, with a light band at its eyes (same outline)."""
        pr = self._pyrender
        floor = self.scenario.floor_z
        band = min(0.04, body.head_clearance_m, body.eye_height_m / 2.0)
        cuts = [0.0, body.eye_height_m - band, body.eye_height_m + band, body.height_m]
        light = tuple(0.55 + 0.45 * c for c in body.rgba[:3]) + (1.0,)
        primitives = []
        for k, (z0, z1) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
            if z1 - z0 < 1e-6:
                continue
            material = pr.MetallicRoughnessMaterial(
                baseColorFactor=light if k == 1 else body.rgba,
                metallicFactor=0.0,
                roughnessFactor=0.7,
            )
            part = body.mesh(floor, z0=z0, z1=z1)
            primitives += pr.Mesh.from_trimesh(part, material=material, smooth=False).primitives
        return pr.Mesh(primitives=primitives)

    def fov_for(self, eye: np.ndarray, target_index: int) -> float:
        """A vertical field of view that holds the whole landmark, between 50° and 90°."""
        lm = self.scenario.landmarks[target_index]
        offsets = np.asarray(lm.mesh.vertices) - eye
        axis = lm.center - eye
        axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
        cosines = offsets @ axis / np.maximum(np.linalg.norm(offsets, axis=1), 1e-9)
        half = float(np.arccos(np.clip(cosines.min(), -1.0, 1.0)))
        return float(np.clip(2.6 * half, MIN_YFOV_RAD, MAX_YFOV_RAD))

    def render(
        self, *, eye: np.ndarray, target_index: int, bodies: Sequence[Body]
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(rgb uint8[h, w, 3], landmark mask bool[h, w], yfov) looking at the landmark.

        The bodies stand in both renders: the mask is what of the landmark these eyes see
        with the other agent's cylinder hiding what lies behind it, as the planner counts it.
        """
        pr = self._pyrender
        lm = self.scenario.landmarks[target_index]
        yfov = round(self.fov_for(eye, target_index), 4)
        pose = camera_pose(eye, lm.center - eye, np.array([0.0, 0.0, 1.0]))
        scene = pr.Scene(bg_color=(0.78, 0.86, 0.95, 1.0), ambient_light=(0.45, 0.45, 0.45))
        for mesh in self._static_meshes:
            scene.add(mesh)
        for body in bodies:
            scene.add(self._body_mesh(body))
        extent = float(np.ptp(self.scenario.mesh.vertices, axis=0).max())
        camera = pr.PerspectiveCamera(
            yfov=yfov,
            aspectRatio=self.width_px / self.height_px,
            znear=0.05,
            zfar=max(10.0, 4.0 * extent),
        )
        scene.add(camera, pose=pose)
        # two soft sun lights and ambient: no light at the eyes, which would burn near walls
        for direction, intensity in (((-0.4, -0.6, -1.0), 1.6), ((0.6, 0.3, -0.5), 0.7)):
            d = np.asarray(direction) / np.linalg.norm(direction)
            light_pose = camera_pose(np.zeros(3), d, np.array([0.0, 0.0, 1.0]))
            scene.add(pr.DirectionalLight(color=np.ones(3), intensity=intensity), pose=light_pose)
        rgb = render_scene(
            scene,
            width_px=self.width_px,
            height_px=self.height_px,
            flags=pr.RenderFlags.SKIP_CULL_FACES,
        )
        seg = self._seg.get(yfov)
        if seg is None:
            seg = SegmentationRenderer(
                arrays=self._arrays,
                width_px=self.width_px,
                height_px=self.height_px,
                yfov_rad=yfov,
                znear_m=0.05,
            )
            self._seg[yfov] = seg
        mask = seg.render_landmark_mask(
            pose, target_index, occluders=[b.mesh(self.scenario.floor_z) for b in bodies]
        )
        return np.asarray(rgb), mask, yfov


def _project(
    points: np.ndarray, pose: np.ndarray, *, yfov: float, width_px: int, height_px: int
) -> np.ndarray:
    """Pixel (col, row) of scenario points in a camera posed as ``pose``; NaN behind it."""
    world_to_cam = np.linalg.inv(pose)
    p = (world_to_cam[:3, :3] @ points.T).T + world_to_cam[:3, 3]
    f = (height_px / 2.0) / math.tan(yfov / 2.0)
    z = -p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        col = width_px / 2.0 + f * p[:, 0] / z
        row = height_px / 2.0 - f * p[:, 1] / z
    out = np.column_stack([col, row])
    out[z <= 1e-6] = np.nan
    return out


def draw_view(
    ax: Axes,
    *,
    rgb: np.ndarray,
    mask: np.ndarray,
    title: str,
    landmark_name: str,
    hidden_box_px: np.ndarray | None,
) -> None:
    """The colour view with the landmark's silhouette outlined (or its hidden place marked)."""
    ax.imshow(rgb, interpolation="bilinear")
    h, w = mask.shape
    if mask.any():
        m = mask.astype(float)
        ax.contour(m, levels=[0.5], colors=["black"], linewidths=4.5)
        ax.contour(m, levels=[0.5], colors=[OUTLINE_COLOUR], linewidths=2.2)
        rows, cols = np.nonzero(mask)
        label_xy = (float(cols.mean()), float(rows.min()) - 8.0)
        label = landmark_name
    else:
        label = f"{landmark_name}: hidden"
        if hidden_box_px is not None and np.isfinite(hidden_box_px).all():
            (c0, r0), (c1, r1) = hidden_box_px.min(axis=0), hidden_box_px.max(axis=0)
            ax.add_patch(
                Polygon(
                    [(c0, r0), (c1, r0), (c1, r1), (c0, r1)],
                    closed=True,
                    fill=False,
                    edgecolor=OUTLINE_COLOUR,
                    lw=2.0,
                    ls="--",
                )
            )
            label_xy = (float(c0 + c1) / 2.0, float(r0) - 8.0)
        else:
            label_xy = (w / 2.0, h / 2.0)
    ax.text(
        float(np.clip(label_xy[0], 40, w - 40)),
        float(np.clip(label_xy[1], 14, h - 6)),
        label,
        color="black",
        fontsize=10,
        ha="center",
        va="bottom",
        fontweight="bold",
        bbox={"boxstyle": "round,pad=0.2", "facecolor": OUTLINE_COLOUR, "alpha": 0.9},
    )
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=10)


#: Rays of a view's score when the request does not say (PlannerParams.verification_rays).
VIEW_SCORE_RAYS = 1024


def view_solid_angle_sr(
    raycaster: SceneRaycaster, view: View, landmark_index: int, *, floor_z: float, rays: int
) -> float:
    """The landmark's visible solid angle (sr) from the view's eyes, as the planner measures
    it: the same rays, each body in the view a cylinder stopping them (one at most)."""
    if len(view.bodies) > 1:
        raise ValueError("a view's score counts one body at most")
    blockers = view.bodies[0].blocker(floor_z) if view.bodies else None
    eye = np.asarray(view.eye, dtype=float).reshape(1, 3)
    return float(
        raycaster.landmark_solid_angles(eye, landmark_index, rays=rays, blockers=blockers)[0]
    )


def _score_text(sr: float, view: View, body_name: str | None) -> str:
    text = f"visibility {sr / VISIBILITY_UNIT_SR:.2f} ({sr:.4f} sr)"
    if body_name is not None:
        text += f", {body_name}'s body as occluder"
    if view.threshold is not None:
        text += f"; needs ≥ {view.threshold:.2f}"
    return text


def write_views_picture(
    path: Path,
    *,
    views_renderer: ViewRenderer,
    raycaster: SceneRaycaster,
    views: Sequence[View],
    landmark_index: int,
    heading: str,
    body_name: str | None = None,
    rays: int = VIEW_SCORE_RAYS,
) -> Path:
    """One row of perspective views toward the landmark, side by side; each view's score is
    measured with ``rays`` rays, its body (``body_name``: whose) occluding."""
    name = views_renderer.scenario.landmarks[landmark_index].name
    fig = Figure(figsize=(6.4 * len(views), 5.6), dpi=100, layout="constrained")
    for k, view in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1)
        rgb, mask, yfov = views_renderer.render(
            eye=view.eye, target_index=landmark_index, bodies=view.bodies
        )
        lm = views_renderer.scenario.landmarks[landmark_index]
        pose = camera_pose(view.eye, lm.center - view.eye, np.array([0.0, 0.0, 1.0]))
        box = _project(
            np.asarray(trimesh.bounds.corners(lm.mesh.bounds)),
            pose,
            yfov=yfov,
            width_px=views_renderer.width_px,
            height_px=views_renderer.height_px,
        )
        sr = view_solid_angle_sr(
            raycaster,
            view,
            landmark_index,
            floor_z=views_renderer.scenario.floor_z,
            rays=rays,
        )
        title = f"{view.title}\n{_score_text(sr, view, body_name if view.bodies else None)}"
        draw_view(ax, rgb=rgb, mask=mask, title=title, landmark_name=name, hidden_box_px=box)
    fig.suptitle(heading, fontsize=12)
    fig.savefig(path, bbox_inches="tight")
    return path


# ---------------------------------------------------------------------------------------------
# The slice of a visibility grid (paper Fig. 3)


def slice_scores(visgrid: Any, landmark: str, eye_height_m: float) -> tuple[np.ndarray, str]:
    """Visibility score float[ny, nx] of one landmark at one eye height, and how it was got.

    Between two layers of the grid the score is interpolated linearly; outside them it is an
    error (the grid does not know).
    """
    names = list(visgrid.landmark_names)
    if landmark not in names:
        raise RequestError(f"unknown landmark {landmark!r} (known: {', '.join(sorted(names))})")
    li = names.index(landmark)
    heights = np.asarray(visgrid.eye_heights_m, dtype=float)
    sr = np.asarray(visgrid.solid_angle_sr[li], dtype=float)
    close = np.flatnonzero(np.isclose(heights, eye_height_m, atol=1e-6))
    if len(close):
        return sr[int(close[0])] / VISIBILITY_UNIT_SR, f"{eye_height_m:g} m"
    if not heights[0] < eye_height_m < heights[-1]:
        raise RequestError(
            f"eye height {eye_height_m:g} m is outside the grid's layers "
            f"({', '.join(f'{h:g}' for h in heights)} m)"
        )
    hi = int(np.searchsorted(heights, eye_height_m))
    lo = hi - 1
    t = (eye_height_m - heights[lo]) / (heights[hi] - heights[lo])
    scores = ((1.0 - t) * sr[lo] + t * sr[hi]) / VISIBILITY_UNIT_SR
    return scores, f"{eye_height_m:g} m (between the {heights[lo]:g} and {heights[hi]:g} m layers)"


def write_slice_picture(
    path: Path,
    *,
    scenario: Scenario,
    navgrid: NavGrid,
    visgrid: Any,
    landmark: str,
    eye_height_m: float,
) -> Path:
    """Fig. 3: where a landmark is visible from, at one eye height, over the floor plan."""
    scores, how = slice_scores(visgrid, landmark, eye_height_m)
    fig, ax = _map_figure(scenario)
    span = _setup_map_axes(ax, scenario, navgrid)
    draw_floor_plan(ax, scenario, navgrid)
    visible = scores > 0.0
    res = float(visgrid.resolution_m)
    ox, oy = visgrid.origin_xy
    ny, nx = scores.shape
    extent = (ox - res / 2, ox + (nx - 0.5) * res, oy - res / 2, oy + (ny - 0.5) * res)
    if visible.any():
        vmax = float(scores[visible].max())
        vmin = float(min(max(scores[visible].min(), 1e-3), vmax / 1.0001))
        norm: mcolors.Normalize = mcolors.LogNorm(vmin=vmin, vmax=vmax)
        image = ax.imshow(
            np.ma.masked_where(~visible, scores),
            origin="lower",
            extent=extent,
            cmap="viridis",
            norm=norm,
            interpolation="nearest",
            alpha=0.9,
            zorder=1,
        )
        bar = fig.colorbar(image, ax=ax, shrink=0.8, pad=0.02)
        bar.set_label(
            f"visibility score (log scale; 1 = a 10°×10° patch, {VISIBILITY_UNIT_SR:.4f} sr)"
        )
    labels = draw_landmarks(ax, scenario, pointed=landmark)
    lm = scenario.landmark(landmark)
    c = lm.center
    # the paper's white ring and arrow, the arrow coming from the middle of the map
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    towards = np.array([(xmin + xmax) / 2.0 - c[0], (ymin + ymax) / 2.0 - c[1]])
    towards = towards / max(float(np.linalg.norm(towards)), 1e-9)
    ring_m = 0.55 * float(np.ptp(lm.mesh.vertices[:, :2], axis=0).max()) + 0.02 * span
    tail_m = ring_m + 0.1 * span
    tail = (c[0] + tail_m * towards[0], c[1] + tail_m * towards[1])
    ax.add_patch(Circle((c[0], c[1]), ring_m, fill=False, edgecolor="white", lw=2.5, zorder=10))
    ax.add_patch(Circle((c[0], c[1]), ring_m, fill=False, edgecolor="black", lw=0.8, zorder=10))
    for colour, width in (("white", 4.0), ("black", 1.6)):  # readable on any background
        ax.annotate(
            "",
            xy=(c[0] + ring_m * towards[0], c[1] + ring_m * towards[1]),
            xytext=tail,
            arrowprops={"arrowstyle": "-|>", "color": colour, "lw": width},
            zorder=10,
        )
    _add_scale_bar(ax, span)
    backend = getattr(visgrid, "backend", "?")
    seen = int(visible.sum())
    ax.set_title(
        f"Visibility of {landmark} (centre {c[2]:.1f} m high) from eye height {how}\n"
        f"{seen} cells see it; transparent: not visible; {backend} backend",
        fontsize=11,
    )
    _finish_with_labels(fig, [(ax, labels)])
    fig.savefig(path, bbox_inches="tight")
    return path


# ---------------------------------------------------------------------------------------------
# Public API


def _landmark_for_views(request: PlanRequest, result: PlanResult) -> str:
    return result.landmark if result.landmark is not None else request.landmarks[0].name


def _views(
    scenario: Scenario, request: PlanRequest, result: PlanResult
) -> tuple[list[View], list[View]]:
    """The visitor's and the guide's views: initial and, with a solution, planned."""
    vm, gm = request.visitor_model, request.guide_model
    floor = scenario.floor_z
    clearance = request.params.head_clearance_m
    visitor_rgba = (0.10, 0.59, 0.25, 1.0)
    guide_rgba = (0.12, 0.37, 0.75, 1.0)
    visitor_needs = request.params.v_min_visitor / vm.acuity
    guide_needs = request.params.v_min_guide

    def guide_body(x: float, y: float) -> Body:
        return Body(
            x=x,
            y=y,
            radius_m=gm.body_radius_m,
            eye_height_m=gm.eye_height_m,
            head_clearance_m=clearance,
            rgba=guide_rgba,
        )

    def visitor_body(x: float, y: float) -> Body:
        return Body(
            x=x,
            y=y,
            radius_m=vm.body_radius_m,
            eye_height_m=vm.eye_height_m,
            head_clearance_m=clearance,
            rgba=visitor_rgba,
        )

    g0, v0 = request.guide, request.visitor
    visitor_views = [
        View(
            title=f"visitor, initial position ({v0.x:.1f}, {v0.y:.1f}), eyes {vm.eye_height_m:g} m",
            eye=np.array([v0.x, v0.y, floor + vm.eye_height_m]),
            bodies=(guide_body(g0.x, g0.y),),
            threshold=visitor_needs,
        )
    ]
    guide_views = [
        View(
            title=f"robot, initial position ({g0.x:.1f}, {g0.y:.1f}), eyes {gm.eye_height_m:g} m",
            eye=np.array([g0.x, g0.y, floor + gm.eye_height_m]),
            bodies=(visitor_body(v0.x, v0.y),),
            threshold=guide_needs,
        )
    ]
    if result.status == "ok" and result.guide is not None and result.visitor is not None:
        g, v = result.guide, result.visitor
        visitor_views.append(
            View(
                title=f"visitor, planned position ({v.x:.1f}, {v.y:.1f})",
                eye=np.array([v.x, v.y, floor + vm.eye_height_m]),
                bodies=(guide_body(g.x, g.y),),
                threshold=visitor_needs,
            )
        )
        guide_views.append(
            View(
                title=f"robot, planned position ({g.x:.1f}, {g.y:.1f})",
                eye=np.array([g.x, g.y, floor + gm.eye_height_m]),
                bodies=(visitor_body(v.x, v.y),),
                threshold=guide_needs,
            )
        )
    return visitor_views, guide_views


def write_plan_pictures(
    scenario: Scenario,
    request: PlanRequest,
    result: PlanResult,
    out_dir: Path | str,
    *,
    navgrid: NavGrid | None = None,
) -> list[Path]:
    """Write the plan's pictures under ``out_dir`` and return their paths.

    ``plan.png`` always; ``visitor_views.png`` and ``guide_views.png`` when an OpenGL context
    can be made (otherwise one warning says what to install). Without ``navgrid`` the plan is
    drawn on the scenario's cached navigation grid.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if navgrid is None:
        navgrid = _navgrid_for(scenario, request)
    written: list[Path] = []
    written.append(
        write_plan_picture(
            out / "plan.png", scenario=scenario, navgrid=navgrid, request=request, result=result
        )
    )

    name = _landmark_for_views(request, result)
    index = scenario.landmark(name).index
    visitor_views, guide_views = _views(scenario, request, result)
    try:
        views_renderer = ViewRenderer(scenario)
        raycaster = SceneRaycaster(scenario)
        rays = int(getattr(request.params, "verification_rays", VIEW_SCORE_RAYS))
        for file, views, who, other in (
            ("visitor_views.png", visitor_views, "the visitor", "robot"),
            ("guide_views.png", guide_views, "the robot", "visitor"),
        ):
            written.append(
                write_views_picture(
                    out / file,
                    views_renderer=views_renderer,
                    raycaster=raycaster,
                    views=views,
                    landmark_index=index,
                    heading=f"What {who} sees looking at {name} (outlined)\n"
                    f"The {other} drawn as the planner models it: a cylinder hiding what "
                    "is behind it",
                    body_name=other,
                    rays=rays,
                )
            )
    except RenderUnavailableError as exc:
        log.warning("perspective views not drawn: %s", exc)
    return written


def _navgrid_for(scenario: Scenario, request: PlanRequest) -> NavGrid:
    from svp.cache import load_or_build_grids

    return load_or_build_grids(scenario, resolution_m=request.params.resolution_m).navgrid


# ---------------------------------------------------------------------------------------------
# ``svp render``


def add_arguments(parser: argparse.ArgumentParser) -> None:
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


def _read_request(source: str) -> PlanRequest:
    try:
        text = sys.stdin.read() if source == "-" else Path(source).read_text()
    except OSError as exc:
        raise RequestError(f"cannot read request {source}: {exc.strerror or exc}") from exc
    try:
        return PlanRequest.model_validate_json(text)
    except ValidationError as exc:
        raise RequestError(f"request {source}: {condense(exc, where='request')}") from exc


def _slice_file_name(landmark: str, eye_height_m: float) -> str:
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", landmark)
    return f"slice_{safe}_{eye_height_m:.2f}m.png"


def run(args: argparse.Namespace) -> int:
    """``svp render``: write the pictures and print their paths; bad input exits 2."""
    try:
        paths = _run(args)
    except (SvpError, ValueError, OSError) as exc:
        print(f"svp render: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _run(args: argparse.Namespace) -> list[Path]:
    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise RequestError(f"--out {out} exists and is not a folder")
    from svp.planner import Planner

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
                out / _slice_file_name(args.slice, h),
                scenario=scenario,
                navgrid=grids.navgrid,
                visgrid=grids.visibility,
                landmark=args.slice,
                eye_height_m=h,
            )
        ]
    if args.eye_height_m is not None:
        raise RequestError("--eye-height-m goes with --slice")
    request = _read_request(args.request)
    result = planner.plan(request)
    navgrid = planner.grids(planner.resolution_for(request.params)).navgrid
    return write_plan_pictures(scenario, request, result, out, navgrid=navgrid)
