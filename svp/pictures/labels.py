"""Labels on a map, placed last where they overlap no other label nor the map's markers, so
every name on a picture can be read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox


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


def halo(width: float = 3.0) -> list[Any]:
    """A white stroke around a text, so it reads over lines and colours."""
    return [patheffects.withStroke(linewidth=width, foreground="white")]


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
                    path_effects=None if label.boxed else halo(),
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


def finish_with_labels(fig: Figure, panels: Sequence[tuple[Axes, Sequence[Label]]]) -> None:
    """Lay the figure out, freeze that layout, then place the labels where they fit.

    Placement needs the figure's final layout, so the figure is drawn once and that layout
    frozen before each axes' labels are placed.
    """
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    for ax, labels in panels:
        place_labels(fig, ax, labels)
