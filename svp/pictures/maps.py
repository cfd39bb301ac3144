"""The top-down map the plan and the slice share: the floor plan cut from the mesh, blocked
cells, landmark footprints, axes in metres with a scale bar, and the maps' colours."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh
from matplotlib import colors as mcolors
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from svp.navgrid import NavGrid
from svp.pictures.labels import Label
from svp.scenario import Scenario

#: Height above the floor of the cut that draws the floor plan (walls, not tables or signs).
FLOOR_PLAN_CUT_M = 1.0

GUIDE_COLOUR = "#1f5fbf"
VISITOR_COLOUR = "#1a9641"
POINTED_COLOUR = "#d7191c"
LANDMARK_COLOUR = "#e08a00"
#: The route directions the visitor is given: its legs and numbered steps.
ROUTE_COLOUR = "#7b3294"
BLOCKED_COLOUR = "#c8c8c8"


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


def add_scale_bar(ax: Axes, span_m: float) -> None:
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


def setup_map_axes(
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


def map_figure(scenario: Scenario) -> tuple[Figure, Axes]:
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    aspect = max(ymax - ymin, 1.0) / max(xmax - xmin, 1.0)
    width_in = 9.0
    map_width_in = 8.0
    height_in = float(np.clip(map_width_in * aspect + 1.5, 4.5, 11.0))
    fig = Figure(figsize=(width_in, height_in), dpi=110, layout="constrained")
    return fig, fig.add_subplot(1, 1, 1)
