"""The pointing triangle's angles (paper Fig. 2): a1 at the landmark, a2 at the visitor, a3 at
the guide, measured in 3-D and drawn as arcs in the corners of the plan's triangle."""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Arc

from svp.cost import triangle_angles
from svp.models import PlannerParams, PlanRequest, PlanResult
from svp.pictures.labels import Label
from svp.pictures.maps import POINTED_COLOUR
from svp.scenario import Scenario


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
CORNERS = ("landmark", "visitor", "guide")


def draw_triangle_angles(
    ax: Axes,
    corners_xy: Sequence[tuple[float, float]],
    angles: TriangleAngles,
    *,
    at: Collection[str] = CORNERS,
) -> list[Label]:
    """An arc in each corner named in ``at`` (of ``corners_xy``: landmark, visitor, guide, on
    the map) and its label to place; the values are the 3-D angles, the arcs their corners."""
    pts = np.asarray(corners_xy, dtype=float)
    labels = []
    for i, (name, text) in enumerate(zip(CORNERS, angles.texts(), strict=True)):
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
