"""Route directions computed from the building: steps along the shortest walk, then words.

The walk is the navigation grid's shortest path from where the visitor stands to the
destination, pulled taut (each leg in line of sight on free floor), so the staircase of grid
cells becomes the few straight legs a person would describe; bends under ``MIN_TURN_DEG`` are
straightened where the floor allows, the others are turns, named after the junction of the
route graph they happen at when there is one. Landmarks beside a long
leg are "passed"; the destination's landmark says on which hand the visitor arrives and, when
others of its side come first, the ordinal ("the second on your left"). The pointed landmark
anchors the first step ("walk towards this sign").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svp.navgrid import NavGrid
from svp.routes.graph import RouteGraph
from svp.routes.models import Route, RouteStep, Side
from svp.routes.words import Wording, default_wording

#: A bend of the walk smaller than this is not a turn.
MIN_TURN_DEG = 30.0
#: Two bends closer than this along the walk are said as one turn (m).
MIN_LEG_M = 2.0
#: A landmark this close beside a leg is passed (m), if the leg is at least PASS_LEG_M long.
PASS_LATERAL_M = 2.5
PASS_LEG_M = 6.0
#: Landmarks this close beside the last leg count for the arrival's ordinal (m).
ORDINAL_LATERAL_M = 3.5
#: Landmarks closer than this along the leg are one place for the ordinal (m).
ORDINAL_GAP_M = 2.0
#: A turn is named after a junction at most this far from it (m).
PLACE_RADIUS_M = 2.5


@dataclass(frozen=True, kw_only=True)
class Directions:
    """The route, its words, and what eq. (1) needs of them (T_Indic, C_Indic)."""

    route: Route
    text: str
    duration_s: float
    complexity: int


def _bearing(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))


def _turn(h_in: float, h_out: float) -> float:
    """Signed turn (rad) from heading h_in to h_out: positive is to the left."""
    return (h_out - h_in + math.pi) % (2.0 * math.pi) - math.pi


def _side(heading: float, origin: np.ndarray, point: np.ndarray) -> Side:
    d = np.asarray(point[:2], dtype=float) - origin
    cross = math.cos(heading) * d[1] - math.sin(heading) * d[0]
    return "left" if cross > 0 else "right"


def line_of_sight(navgrid: NavGrid, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the straight walk a -> b stays on free cells (sampled every tenth of a cell)."""
    n = max(2, int(math.ceil(float(np.hypot(*(b - a))) / (navgrid.resolution_m / 10.0))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return bool(np.all(navgrid.walkable(a[None, :] + t * (b - a)[None, :])))


def taut(navgrid: NavGrid, path_xy: np.ndarray) -> np.ndarray:
    """The grid path pulled taut: from each kept point, the furthest later point in plain
    line of sight (so corners remain only where walls make them)."""
    pts = np.asarray(path_xy, dtype=float)
    if len(pts) < 3:
        return pts
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = i + 1  # string pulling: go on while the next point is still in plain sight
        while j + 1 < len(pts) and line_of_sight(navgrid, pts[i], pts[j + 1]):
            j += 1
        out.append(pts[j])
        i = j
    return np.asarray(out)


def _merge_short_legs(navgrid: NavGrid, pts: np.ndarray) -> np.ndarray:
    """Two bends a short leg apart (under MIN_LEG_M) become one, at the leg's middle, where
    the floor allows: a visitor hears one turn, not "turn right, 1 metre, turn right"."""
    changed = True
    while changed and len(pts) > 3:
        changed = False
        lengths = np.hypot(*np.diff(pts, axis=0).T)
        for k in np.argsort(lengths):
            if lengths[k] >= MIN_LEG_M:
                break
            if k == 0 or k + 1 >= len(pts) - 1:
                continue  # the first and the last legs end where the visitor is and goes
            mid = 0.5 * (pts[k] + pts[k + 1])
            if line_of_sight(navgrid, pts[k - 1], mid) and line_of_sight(navgrid, mid, pts[k + 2]):
                pts = np.vstack([pts[:k], mid[None], pts[k + 2 :]])
                changed = True
                break
    return pts


def legs(navgrid: NavGrid, path_xy: np.ndarray) -> np.ndarray:
    """The walk's corners: the grid path pulled taut, bends a short leg apart merged, then
    bends under MIN_TURN_DEG dropped where the straight line past them stays on free floor
    (smallest bend first)."""
    pts = _merge_short_legs(navgrid, taut(navgrid, path_xy))
    while len(pts) > 2:
        bends = [
            (abs(_turn(_bearing(pts[i - 1], pts[i]), _bearing(pts[i], pts[i + 1]))), i)
            for i in range(1, len(pts) - 1)
        ]
        for bend, i in sorted(bends):
            if math.degrees(bend) >= MIN_TURN_DEG:
                return pts
            if line_of_sight(navgrid, pts[i - 1], pts[i + 1]):
                pts = np.delete(pts, i, axis=0)
                break
        else:
            return pts
    return pts


def compute_directions(
    *,
    navgrid: NavGrid,
    graph: RouteGraph | None,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    landmarks: dict[str, np.ndarray],
    pointed: str | None,
    destination: str,
    destination_landmark: str | None,
    places: list[tuple[float, float]] | None = None,
    wording: Wording | None = None,
    predecessors: np.ndarray | None = None,
) -> Directions:
    """Directions from ``start_xy`` to ``goal_xy`` (see the module docstring).

    ``landmarks`` maps names to centres (scenario frame) that steps may mention;
    ``destination`` is what the visitor calls the place (its title); ``places`` are where the
    other destinations are, counted for the arrival's ordinal ("the second on your left");
    ``predecessors`` (``NavGrid.predecessors_to(goal_xy)``) saves a Dijkstra per call.
    """
    words = wording or default_wording()
    if predecessors is None:
        cells = navgrid.path(start_xy, goal_xy)
    else:
        cells = navgrid.path_along(predecessors, start_xy, goal_xy)
    path = np.vstack([np.asarray(start_xy, dtype=float)[None], cells[1:-1], cells[-1:]])
    if len(cells) == 1:
        path = np.vstack([np.asarray(start_xy, dtype=float)[None], cells])
    corners = legs(navgrid, path)
    steps: list[RouteStep] = []
    headings = [_bearing(corners[i], corners[i + 1]) for i in range(len(corners) - 1)]
    lengths = [float(np.hypot(*(corners[i + 1] - corners[i]))) for i in range(len(corners) - 1)]
    if not headings:  # already there
        headings, lengths = [0.0], [0.0]
        corners = np.vstack([corners[:1], corners[:1]])
    # first leg, anchored on the pointed landmark
    first = RouteStep(
        action="straight",
        at=(float(corners[0][0]), float(corners[0][1])),
        distance_m=round(lengths[0], 2),
        heading_rad=headings[0],
        landmark=pointed,
    )
    steps.append(first)
    others = {n: c for n, c in landmarks.items() if n not in (pointed, destination_landmark)}
    for i in range(len(headings)):
        if i > 0:
            t = _turn(headings[i - 1], headings[i])
            place = graph.place_near(tuple(corners[i]), PLACE_RADIUS_M) if graph else None
            steps.append(
                RouteStep(
                    action="left" if t > 0 else "right",
                    at=(float(corners[i][0]), float(corners[i][1])),
                    distance_m=round(lengths[i], 2),
                    turn_deg=round(abs(math.degrees(t)), 1),
                    landmark=place.name if place is not None else None,
                )
            )
        passed = _passed(corners[i], headings[i], lengths[i], others)
        if passed is not None:
            name, at, pass_side = passed
            steps.append(RouteStep(action="pass", at=at, landmark=name, side=pass_side))
    end = corners[-1]
    h_last = headings[-1]
    ordinal = None
    side: Side | None
    if destination_landmark is not None and destination_landmark in landmarks:
        target = np.asarray(landmarks[destination_landmark][:2], dtype=float)
        side = _side(h_last, end, target)
    else:  # nothing marks the place (an exit of the map): the walk ends there, ahead
        target = np.asarray(goal_xy, dtype=float)
        side = None
    if places and side is not None:
        real = [
            i
            for i in range(1, len(headings))
            if abs(math.degrees(_turn(headings[i - 1], headings[i]))) >= MIN_TURN_DEG
        ]
        stretch = corners[(real[-1] if real else 0) :]
        ordinal = _ordinal(stretch, side, target, [np.asarray(p, dtype=float) for p in places])
    steps.append(
        RouteStep(
            action="arrive",
            at=(float(end[0]), float(end[1])),
            side=side,
            landmark=destination_landmark,
            ordinal=ordinal,
        )
    )
    # the path is what the words say: the legs, on free floor (each in line of sight)
    route = Route(path=[(float(x), float(y)) for x, y in corners], steps=steps)
    text = words.say(route, destination=destination, pointed=pointed, landmarks=landmarks)
    return Directions(
        route=route,
        text=text,
        duration_s=words.speaking_time_s(text),
        complexity=len(steps) - 1,  # the steps after setting off
    )


def _passed(
    start: np.ndarray, heading: float, length: float, landmarks: dict[str, np.ndarray]
) -> tuple[str, tuple[float, float], Side] | None:
    """The landmark closest beside the middle of a long leg, if any."""
    if length < PASS_LEG_M:
        return None
    u = np.array([math.cos(heading), math.sin(heading)])
    best = None
    for name, c in landmarks.items():
        d = np.asarray(c[:2], dtype=float) - start
        along = float(d @ u)
        lateral = abs(float(u[0] * d[1] - u[1] * d[0]))
        if 0.25 * length <= along <= 0.75 * length and lateral <= PASS_LATERAL_M:
            if best is None or lateral < best[0]:
                at = start + along * u
                best = (lateral, name, (float(at[0]), float(at[1])), _side(heading, start, c))
    return None if best is None else (best[1], best[2], best[3])


def _ordinal(
    stretch: np.ndarray, side: Side, target: np.ndarray, places: list[np.ndarray]
) -> int | None:
    """How many places on the arrival's side of the last straight stretch of the walk (since
    its last real turn) come up to the target, the target included."""
    seg = np.diff(stretch, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    start_along = np.concatenate([[0.0], np.cumsum(seg_len)])

    def locate(q: np.ndarray) -> tuple[float, float, Side]:
        best = (math.inf, 0.0, "right")
        for k in range(len(seg)):
            if seg_len[k] < 1e-9:
                continue
            u = seg[k] / seg_len[k]
            d = q - stretch[k]
            t = float(np.clip(d @ u, 0.0, seg_len[k]))
            lateral = float(np.hypot(*(d - t * u)))
            if lateral < best[0]:
                cross = u[0] * d[1] - u[1] * d[0]
                best = (lateral, start_along[k] + t, "left" if cross > 0 else "right")
        return best  # type: ignore[return-value]

    _, target_along, _ = locate(np.asarray(target[:2], dtype=float))
    alongs = []
    for q in places:
        lateral, along, q_side = locate(q)
        if lateral <= ORDINAL_LATERAL_M and q_side == side and along <= target_along + 0.5:
            alongs.append(along)
    # a shop's sign and front are one place: places within ORDINAL_GAP_M along count once
    alongs.sort()
    n = sum(1 for i, a in enumerate(alongs) if i == 0 or a - alongs[i - 1] > ORDINAL_GAP_M)
    return n if n >= 1 else None


#: A second landmark anchors the first turn when its centre is this close to it (m).
SECOND_LANDMARK_M = 4.0


def second_landmark_candidates(
    directions: Directions, landmarks: dict[str, np.ndarray], *, pointed: str | None
) -> tuple[int, list[str]]:
    """Where a second landmark would help and which could: the index of the first turn step,
    and the landmarks near it (nearest first), the pointed one and the arrival's excepted.
    (-1, []) when the directions have no turn."""
    steps = directions.route.steps
    turn = next((i for i, s in enumerate(steps) if s.action in ("left", "right")), -1)
    if turn < 0:
        return -1, []
    at = np.asarray(steps[turn].at, dtype=float)
    arrive = steps[-1].landmark
    near = sorted(
        (float(np.hypot(*(np.asarray(c[:2], dtype=float) - at))), name)
        for name, c in landmarks.items()
        if name not in (pointed, arrive)
    )
    return turn, [name for d, name in near if d <= SECOND_LANDMARK_M]


def anchored(
    directions: Directions,
    *,
    step: int,
    landmark: str,
    pointed: str | None,
    destination: str,
    landmarks: dict[str, np.ndarray],
    wording: Wording | None = None,
) -> Directions:
    """The same directions with turn ``step`` anchored on a second pointed landmark ("then
    turn left at that sign"), words and speaking time redone."""
    words = wording or default_wording()
    steps = list(directions.route.steps)
    steps[step] = steps[step].model_copy(update={"landmark": landmark})
    route = Route(path=directions.route.path, steps=steps)
    text = words.say(
        route, destination=destination, pointed=pointed, landmarks=landmarks, second=landmark
    )
    return Directions(
        route=route,
        text=text,
        duration_s=words.speaking_time_s(text),
        complexity=directions.complexity,
    )
