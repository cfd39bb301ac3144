"""Route directions computed from the building: the walk, its decision points, then words, so
the robot can tell a visitor the way from where they stand (:func:`compute_directions`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from svp.navgrid import NavGrid
from svp.routes.anchors import SeenFrom, choose_anchor
from svp.routes.decisions import (
    MIN_TURN_DEG,
    Manoeuvre,
    Walk,
    bearing,
    cells_at,
    junctions_on,
    manoeuvres,
    side_of,
    turn_between,
)
from svp.routes.graph import RouteGraph
from svp.routes.models import Route, RouteStep, Side
from svp.routes.words import Wording, default_wording

#: Two bends closer than this along the walk are pulled into one where the floor allows (m).
MIN_LEG_M = 2.0
#: A titled landmark this close beside a leg is passed (m), if the leg is at least PASS_LEG_M.
PASS_LATERAL_M = 3.0
PASS_LEG_M = 12.0
#: A destination's landmark within this of straight on at the walk's end is "straight ahead".
AHEAD_DEG = 30.0
#: What a visitor remembers: at most this many steps (set off, turns, passes, arrival) ...
MAX_STEPS = 6
#: ... and this many words.
MAX_WORDS = 60
#: Landmarks this close beside the last leg count for the arrival's ordinal (m).
ORDINAL_LATERAL_M = 3.5
#: Landmarks closer than this along the leg are one place for the ordinal (m).
ORDINAL_GAP_M = 2.0


@dataclass(frozen=True, kw_only=True)
class Directions:
    """The route, its words, and what eq. (1) needs of them (T_Indic, C_Indic)."""

    route: Route
    text: str
    duration_s: float
    complexity: int


@dataclass(frozen=True, kw_only=True)
class RouteContext:
    """What directions over one building are made of: its floor, its route graph, and what
    the robot may say of its landmarks."""

    navgrid: NavGrid
    graph: RouteGraph
    centres: Mapping[str, np.ndarray]  # landmark name -> centre (scenario frame)
    names: Mapping[str, str]  # landmark name -> what the robot calls it (said landmarks only)
    titled: set[str]  # landmarks with a title
    seen_from: SeenFrom | None = None  # visibility from the visitor's eyes along the walk
    places: tuple[tuple[float, float], ...] = ()  # the destinations, for arrival ordinals
    marks: frozenset[str] = frozenset()  # landmarks that mark a destination (its door, front)
    ambiguous: frozenset[str] = frozenset()  # landmarks said like another one nearby
    wording: Wording | None = None


def line_of_sight(navgrid: NavGrid, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the straight walk a -> b stays on free cells (sampled every tenth of a cell).

    Each sample is judged by the one cell it rounds to, so a sample on a cell's edge needs that
    cell free: never more lenient than ``NavGrid.walkable`` (which takes any cell an edge
    touches), and a few times cheaper, as string pulling asks it often."""
    n = max(2, int(math.ceil(float(np.hypot(*(b - a))) / (navgrid.resolution_m / 10.0))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    iy, ix, inside = cells_at(navgrid, a[None, :] + t * (b - a)[None, :])
    return bool(inside.all() and navgrid.free[iy, ix].all())


def taut(navgrid: NavGrid, path_xy: np.ndarray) -> np.ndarray:
    """The grid path pulled taut: from each kept point, the furthest later point in plain
    line of sight (so corners remain only where walls make them)."""
    pts = np.asarray(path_xy, dtype=float)
    if len(pts) < 3:
        return pts
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        # string pulling: the furthest later point in plain sight, found by galloping ahead
        # then halving back (a few sight checks per leg rather than one per grid point)
        j, step = i + 1, 1
        while j + step < len(pts) and line_of_sight(navgrid, pts[i], pts[j + step]):
            j += step
            step *= 2
        while step > 1:
            step //= 2
            if j + step < len(pts) and line_of_sight(navgrid, pts[i], pts[j + step]):
                j += step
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
            (abs(turn_between(bearing(pts[i - 1], pts[i]), bearing(pts[i], pts[i + 1]))), i)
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
    ctx: RouteContext,
    *,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    pointed: str | None,
    destination: str,
    destination_landmark: str | None,
    predecessors: np.ndarray | None = None,
) -> Directions:
    """Directions from ``start_xy`` to ``goal_xy``.

    The walk is the navigation grid's shortest path from where the visitor stands to the
    destination, pulled taut (each leg in line of sight on free floor), so the staircase of grid
    cells becomes the few straight legs a person would describe. Its decision points
    (:mod:`svp.routes.decisions`: junctions of the route graph and corners of at least 45
    degrees) are the only places a turn is said; each is told by a landmark seen on the way
    there (:mod:`svp.routes.anchors`), else by the end of the way ("at the end of the
    corridor"), else by counting ("the second corridor on your left"), else by the distance to
    it. The pointed landmark anchors the first step ("walk towards this sign"); the
    destination's landmark says on which hand the visitor arrives and, when others of its side
    come first, the ordinal ("the second on your left"). At most ``MAX_STEPS`` steps and
    ``MAX_WORDS`` words: a longer way is told up to a decision point where the visitor asks
    again (docs/directions.md says why).

    ``destination`` is what the visitor calls the place (its title); ``destination_landmark``
    marks it (its door, its front); ``predecessors`` (``NavGrid.predecessors_to(goal_xy)``)
    saves a Dijkstra per call.
    """
    nav = ctx.navgrid
    if predecessors is None:
        cells = nav.path(start_xy, goal_xy)
    else:
        cells = nav.path_along(predecessors, start_xy, goal_xy)
    path = np.vstack([np.asarray(start_xy, dtype=float)[None], cells[1:-1], cells[-1:]])
    if len(cells) == 1:
        path = np.vstack([np.asarray(start_xy, dtype=float)[None], cells])
    corners = legs(nav, path)  # at least the start and the goal
    walk = Walk.of(corners)
    moves = manoeuvres(walk, junctions_on(walk, ctx.graph, nav), nav, ctx.graph)
    named = {n for n in (pointed, destination_landmark) if n is not None}
    unusable = ctx.ambiguous
    anchors: list[str | None] = []
    for m in moves:
        a = choose_anchor(
            walk=walk,
            s=m.s,
            centres=ctx.centres,
            names=ctx.names,
            titled=ctx.titled,
            seen_from=ctx.seen_from,
            exclude=named,
            # another place's door plate only where the way itself tells nothing
            unusable=unusable | (set(ctx.marks) if m.ordinal or m.at_end else set()),
            marks=ctx.marks,
        )
        anchors.append(a)
        if a is not None:
            named.add(a)
    words = ctx.wording or default_wording()

    def told(keep: int, with_passes: bool) -> tuple[Route, str]:
        steps = _steps(
            ctx,
            walk=walk,
            moves=moves,
            anchors=anchors,
            keep=keep,
            pointed=pointed,
            destination_landmark=destination_landmark,
            goal_xy=goal_xy,
            named=named if with_passes else None,
        )
        route = Route(path=[(float(x), float(y)) for x, y in corners], steps=steps)
        return route, words.say(
            route, destination=destination, pointed=pointed, centres=ctx.centres, names=ctx.names
        )

    # too many words: passes go first, then the way is told a decision shorter
    keep, with_passes = min(len(moves), MAX_STEPS - 2), True  # set off, turns, arrive or ask
    route, text = told(keep, with_passes)
    while len(text.split()) > MAX_WORDS and (with_passes or keep > 1):
        if with_passes:
            with_passes = False
        else:
            keep -= 1
        route, text = told(keep, with_passes)
    return Directions(
        route=route,
        text=text,
        duration_s=words.speaking_time_s(text),
        complexity=len(route.steps) - 1,  # the steps after setting off
    )


def _steps(
    ctx: RouteContext,
    *,
    walk: Walk,
    moves: list[Manoeuvre],
    anchors: list[str | None],
    keep: int,
    pointed: str | None,
    destination_landmark: str | None,
    goal_xy: tuple[float, float],
    named: set[str] | None,
) -> list[RouteStep]:
    """The steps of the walk told up to its ``keep``-th manoeuvre (all of them: to the end),
    with landmarks passed on long legs when ``named`` (those already said) is given."""
    told = moves[:keep]
    asked = moves[keep] if keep < len(moves) else None
    ends = [m.s for m in told] + [asked.s if asked is not None else walk.length_m]
    corners = walk.corners
    h0 = bearing(corners[0], corners[1])
    steps = [
        RouteStep(
            action="straight",
            at=(float(corners[0][0]), float(corners[0][1])),
            distance_m=round(ends[0], 2),
            heading_rad=h0,
            landmark=pointed,
        )
    ]
    budget = MAX_STEPS - 2 - len(told)  # passes left beside setting off and the last step
    said = set(named) if named is not None else set()
    starts = [0.0] + [m.s for m in told]
    for i, (s0, s1) in enumerate(zip(starts, ends, strict=True)):
        if i > 0:
            m, a = told[i - 1], anchors[i - 1]
            steps.append(
                RouteStep(
                    action="left" if m.turn_rad > 0 else "right",
                    at=(float(m.at[0]), float(m.at[1])),
                    distance_m=round(s1 - s0, 2),
                    turn_deg=round(abs(math.degrees(m.turn_rad)), 1),
                    landmark=a,
                    ordinal=m.ordinal,
                    way=m.way,
                    at_end=m.at_end,
                )
            )
        if named is not None and budget > 0 and s1 - s0 >= PASS_LEG_M:
            passed = _passed(ctx, walk, s0, s1, said)
            if passed is not None:
                name, at, pass_side = passed
                said.add(name)
                budget -= 1
                steps.append(RouteStep(action="pass", at=at, landmark=name, side=pass_side))
    if asked is not None:
        k = moves.index(asked)
        steps.append(
            RouteStep(
                action="ask",
                at=(float(asked.at[0]), float(asked.at[1])),
                landmark=anchors[k],
            )
        )
        return steps
    end = corners[-1]
    h_last = bearing(corners[-2], corners[-1])
    ordinal = None
    side: Side | None
    if destination_landmark is not None and destination_landmark in ctx.centres:
        target = np.asarray(ctx.centres[destination_landmark][:2], dtype=float)
        off = turn_between(h_last, bearing(end, target)) if np.hypot(*(target - end)) > 0.3 else 0
        side = None if abs(math.degrees(off)) <= AHEAD_DEG else side_of(h_last, end, target)
    else:  # nothing marks the place (an exit of the map): the walk ends there, ahead
        target = np.asarray(goal_xy, dtype=float)
        side = None
    if ctx.places and side is not None:
        last = told[-1].s if told else 0.0
        stretch = np.vstack([walk.point_at(last)[None], corners[walk.corner_s > last + 1e-9]])
        ordinal = _ordinal(stretch, side, target, [np.asarray(p, dtype=float) for p in ctx.places])
    steps.append(
        RouteStep(
            action="arrive",
            at=(float(end[0]), float(end[1])),
            side=side,
            landmark=destination_landmark,
            ordinal=ordinal,
        )
    )
    return steps


def _passed(
    ctx: RouteContext, walk: Walk, s0: float, s1: float, said: set[str]
) -> tuple[str, tuple[float, float], Side] | None:
    """A titled landmark seen beside the middle half of the leg from s0 to s1, not yet said."""
    if ctx.seen_from is None:
        return None
    lo, hi = s0 + 0.25 * (s1 - s0), s0 + 0.75 * (s1 - s0)
    stretch = walk.points[(walk.s >= s0) & (walk.s <= hi)]
    best = None
    mid = np.vstack([walk.point_at(lo), walk.point_at(hi)])
    box_lo, box_hi = mid.min(axis=0) - PASS_LATERAL_M, mid.max(axis=0) + PASS_LATERAL_M
    for name in sorted(ctx.titled):
        if name in said or name not in ctx.names or name in ctx.marks:
            continue
        c = np.asarray(ctx.centres[name][:2], dtype=float)
        if np.any(c < box_lo) or np.any(c > box_hi):
            continue
        s, lateral = walk.nearest_s(c)
        if not (lo <= s <= hi) or lateral > PASS_LATERAL_M:
            continue
        score = float(np.max(ctx.seen_from(name, stretch))) if len(stretch) else 0.0
        if score < 0.5:
            continue
        if best is None or score > best[0]:
            at = walk.point_at(s)
            h = walk.heading(s - 1.0, s + 1.0)
            best = (score, name, (float(at[0]), float(at[1])), side_of(h, at, c))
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
    first = seg[0] / max(float(seg_len[0]), 1e-9) if len(seg) else np.zeros(2)
    for q in places:
        if len(seg) and float((np.asarray(q[:2], dtype=float) - stretch[0]) @ first) < 0.0:
            continue  # behind where the stretch starts: passed before the last turn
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
    directions: Directions,
    landmarks: Mapping[str, np.ndarray],
    *,
    pointed: str | None,
    names: Mapping[str, str],
) -> tuple[int, list[str]]:
    """Where a second landmark would help and which could: the index of the first turn step,
    and the landmarks near it that the robot can name (the turn's own anchor first, then
    nearest first), none said at another step. (-1, []) when the directions have no turn."""
    steps = directions.route.steps
    turn = next((i for i, s in enumerate(steps) if s.action in ("left", "right")), -1)
    if turn < 0:
        return -1, []
    at = np.asarray(steps[turn].at, dtype=float)
    said = {s.landmark for i, s in enumerate(steps) if i != turn and s.landmark} | {pointed}
    near = sorted(
        (float(np.hypot(*(np.asarray(c[:2], dtype=float) - at))), name)
        for name, c in landmarks.items()
        if name not in said and name in names
    )
    out = [name for d, name in near if d <= SECOND_LANDMARK_M]
    own = steps[turn].landmark
    if own in out:
        out.remove(own)
        out.insert(0, own)
    return turn, out


def anchored(
    directions: Directions,
    *,
    step: int,
    landmark: str,
    pointed: str | None,
    destination: str,
    centres: Mapping[str, np.ndarray],
    names: Mapping[str, str],
    wording: Wording | None = None,
) -> Directions:
    """The same directions with turn ``step`` anchored on a second pointed landmark ("then
    turn left at that sign"), words and speaking time redone."""
    words = wording or default_wording()
    steps = list(directions.route.steps)
    steps[step] = steps[step].model_copy(update={"landmark": landmark})
    route = Route(path=directions.route.path, steps=steps)
    text = words.say(
        route,
        destination=destination,
        pointed=pointed,
        centres=centres,
        names=names,
        second=landmark,
    )
    return Directions(
        route=route,
        text=text,
        duration_s=words.speaking_time_s(text),
        complexity=directions.complexity,
    )
