"""What RViz shows of a plan (``svp/markers``): both placements as the bodies the planner
used, the landmark's box, the pointing triangle and the route.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from guide_agent.ros2.convert import header, pose
from guide_msgs.messages import TaskPlan
from svp.errors import ScenarioError
from svp.scenario import Scenario

GUIDE_RGBA = (0.20, 0.45, 0.85, 0.8)
VISITOR_RGBA = (0.20, 0.70, 0.30, 0.8)
LANDMARK_RGBA = (0.95, 0.75, 0.10, 0.5)
POINTING_RGBA = (0.90, 0.30, 0.20, 1.0)
ROUTE_RGBA = (0.55, 0.25, 0.75, 1.0)


def _color(rgba: tuple[float, float, float, float]) -> ColorRGBA:
    return ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _marker(
    *, ns: str, marker_id: int, kind: int, frame_id: str, now_s: float, rgba: tuple[float, ...]
) -> Marker:
    m = Marker(header=header(frame_id, now_s), ns=ns, id=marker_id, type=kind)
    m.action = Marker.ADD
    m.color = _color((rgba[0], rgba[1], rgba[2], rgba[3]))
    m.pose.orientation.w = 1.0
    return m


def _body(
    *,
    ns: str,
    x: float,
    y: float,
    yaw: float,
    floor_z: float,
    eye_height_m: float,
    radius_m: float,
    rgba: tuple[float, float, float, float],
    frame_id: str,
    now_s: float,
) -> list[Marker]:
    common = {"frame_id": frame_id, "now_s": now_s, "rgba": rgba}
    body = _marker(ns=ns, marker_id=0, kind=Marker.CYLINDER, **common)  # type: ignore[arg-type]
    body.pose = pose(x, y, floor_z + eye_height_m / 2.0)
    body.scale = Vector3(x=2 * radius_m, y=2 * radius_m, z=eye_height_m)
    arrow = _marker(ns=ns, marker_id=1, kind=Marker.ARROW, **common)  # type: ignore[arg-type]
    arrow.pose = pose(x, y, floor_z + eye_height_m, yaw)
    arrow.scale = Vector3(x=0.6, y=0.08, z=0.08)
    return [body, arrow]


def _point(xyz: Sequence[float]) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def plan_markers(
    plan: TaskPlan, *, scenario: Scenario, frame_id: str, now_s: float
) -> MarkerArray | None:
    """The markers of a plan with a placement (None for a plan without one).

    Namespaces name the parts, so a display or a test can pick one: ``guide`` and ``visitor``
    (id 0: the body, a cylinder as tall as the eye; id 1: an arrow along the heading),
    ``landmark`` (id 0: its bounding box, id 1: its name), ``pointing`` (the triangle from the
    robot's eye to the landmark's centre to the visitor's eye) and ``route``. Each plan's array
    starts with DELETEALL, so what RViz shows is always the last plan.
    """
    result, request = plan.result, plan.request
    if result.guide is None or result.visitor is None or result.landmark is None:
        return None
    floor_z = scenario.floor_z
    clear = Marker(header=header(frame_id, now_s), action=Marker.DELETEALL)
    markers = [clear]
    g, v = result.guide, result.visitor
    gm, vm = request.guide_model, request.visitor_model
    for ns, placement, eye_height_m, radius_m, rgba in (
        ("guide", g, gm.eye_height_m, gm.body_radius_m, GUIDE_RGBA),
        ("visitor", v, vm.eye_height_m, vm.body_radius_m, VISITOR_RGBA),
    ):
        markers += _body(
            ns=ns,
            x=placement.x,
            y=placement.y,
            yaw=placement.yaw,
            floor_z=floor_z,
            eye_height_m=eye_height_m,
            radius_m=radius_m,
            rgba=rgba,
            frame_id=frame_id,
            now_s=now_s,
        )
    try:
        landmark = scenario.landmark(result.landmark)
    except ScenarioError:  # a plan from another scenario: the bodies only
        landmark = None
    if landmark is not None:
        lo, hi = np.asarray(landmark.mesh.bounds, dtype=float)
        centre = (lo + hi) / 2.0
        common = {"frame_id": frame_id, "now_s": now_s, "rgba": LANDMARK_RGBA}
        box = _marker(ns="landmark", marker_id=0, kind=Marker.CUBE, **common)  # type: ignore[arg-type]
        box.pose = pose(*centre)
        ex, ey, ez = (float(max(e, 0.02)) for e in hi - lo)
        box.scale = Vector3(x=ex, y=ey, z=ez)
        label = _marker(
            ns="landmark",
            marker_id=1,
            kind=Marker.TEXT_VIEW_FACING,
            frame_id=frame_id,
            now_s=now_s,
            rgba=(0.1, 0.1, 0.1, 1.0),
        )
        label.pose = pose(centre[0], centre[1], hi[2] + 0.3)
        label.scale.z = 0.3
        label.text = scenario.landmark_title(landmark.name) or landmark.name
        triangle = _marker(
            ns="pointing",
            marker_id=0,
            kind=Marker.LINE_STRIP,
            frame_id=frame_id,
            now_s=now_s,
            rgba=POINTING_RGBA,
        )
        guide_eye = (g.x, g.y, floor_z + gm.eye_height_m)
        visitor_eye = (v.x, v.y, floor_z + vm.eye_height_m)
        triangle.points = [_point(p) for p in (guide_eye, centre, visitor_eye, guide_eye)]
        triangle.scale.x = 0.04
        markers += [box, label, triangle]
    return MarkerArray(markers=markers)


def route_markers(
    points: Sequence[tuple[float, float]], *, floor_z: float, frame_id: str, now_s: float
) -> MarkerArray:
    """The route the directions describe, a line a little above the floor."""
    line = _marker(
        ns="route",
        marker_id=0,
        kind=Marker.LINE_STRIP,
        frame_id=frame_id,
        now_s=now_s,
        rgba=ROUTE_RGBA,
    )
    line.points = [_point((x, y, floor_z + 0.05)) for x, y in points]
    line.scale.x = 0.08
    return MarkerArray(markers=[line])
