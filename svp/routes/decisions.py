"""The decision points of a walk: where a visitor must choose, and what they are told there,
so the directions name an action only where a choice is made (:func:`manoeuvres`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from svp.navgrid import NavGrid
from svp.routes.graph import RouteGraph
from svp.routes.models import Side, WayKind

#: A turn said at a junction is at least this (deg); a bend with no other way to take is never
#: said below CORNER_DEG.
MIN_TURN_DEG = 30.0
CORNER_DEG = 45.0
#: Bends closer than this along the walk are one manoeuvre (m).
MANOEUVRE_M = 3.0
#: Junctions of the route graph closer than this along the walk are one decision point (m).
JUNCTION_MERGE_M = 2.0
#: A corner this close along the walk to a junction is that junction's turn (m).
JUNCTION_MATCH_M = 2.5
#: A way's direction is read this far along it (m).
PROBE_M = 2.5
#: A way at least this far (deg) from straight on is to a side; within it, ahead.
SIDE_MIN_DEG = 30.0
#: A way is a corridor where its clearance (half width, less the walker's radius) stays under
#: this (m), else a hall.
CORRIDOR_MAX_CLEARANCE_M = 1.6
#: A way through an opening whose clearance is at most this is a door (m).
DOOR_MAX_CLEARANCE_M = 0.45
#: What kind of way the visitor is in before a turn is judged over this much of the walk (m).
APPROACH_M = 6.0
#: The walk is sampled this finely (m).
SAMPLE_M = 0.25
#: Ordinals beyond this are not counted aloud ("the sixth corridor" helps nobody).
MAX_ORDINAL = 4


def bearing(a: np.ndarray, b: np.ndarray) -> float:
    """Heading from a to b (rad, from +x counter-clockwise)."""
    return math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))


def turn_between(h_in: float, h_out: float) -> float:
    """Signed turn (rad) from heading h_in to h_out: positive is to the left."""
    return (h_out - h_in + math.pi) % (2.0 * math.pi) - math.pi


def side_of(heading: float, origin: np.ndarray, point: np.ndarray) -> Side:
    """Which hand ``point`` is on for someone at ``origin`` facing ``heading``."""
    d = np.asarray(point[:2], dtype=float) - np.asarray(origin[:2], dtype=float)
    cross = math.cos(heading) * d[1] - math.sin(heading) * d[0]
    return "left" if cross > 0 else "right"


@dataclass(frozen=True, kw_only=True)
class Walk:
    """The walk's corners (its taut legs) and the walk sampled every ``SAMPLE_M``."""

    corners: np.ndarray  # [k, 2]
    corner_s: np.ndarray  # [k] arc length of each corner (m)
    points: np.ndarray  # [n, 2]
    s: np.ndarray  # [n] arc length of each sample (m)

    @classmethod
    def of(cls, corners: np.ndarray) -> Walk:
        c = np.asarray(corners, dtype=float).reshape(-1, 2)
        seg = np.hypot(*np.diff(c, axis=0).T) if len(c) > 1 else np.zeros(0)
        cs = np.concatenate([[0.0], np.cumsum(seg)])
        n = max(2, int(math.ceil(float(cs[-1]) / SAMPLE_M)) + 1)
        s = np.linspace(0.0, float(cs[-1]), n)
        pts = np.stack([np.interp(s, cs, c[:, 0]), np.interp(s, cs, c[:, 1])], axis=1)
        return cls(corners=c, corner_s=cs, points=pts, s=s)

    @property
    def length_m(self) -> float:
        return float(self.corner_s[-1])

    def point_at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length_m)
        return np.array(
            [
                np.interp(s, self.corner_s, self.corners[:, 0]),
                np.interp(s, self.corner_s, self.corners[:, 1]),
            ]
        )

    def heading(self, s0: float, s1: float) -> float:
        """Heading from the walk's point at s0 to its point at s1 (clamped to the walk)."""
        a, b = self.point_at(s0), self.point_at(s1)
        if float(np.hypot(*(b - a))) < 1e-6:
            return 0.0
        return bearing(a, b)

    def nearest_s(self, xy: np.ndarray) -> tuple[float, float]:
        """(arc length, distance) of the walk's sample nearest ``xy``."""
        d = np.hypot(*(self.points - np.asarray(xy[:2], dtype=float)).T)
        i = int(np.argmin(d))
        return float(self.s[i]), float(d[i])


@dataclass(kw_only=True)
class Junction:
    """A junction the walk goes through, with the ways it does not take. What kind each way
    is (corridor, door, hall) is read from the floor only when asked."""

    s: float  # along the walk (m)
    xy: np.ndarray
    clearance_m: float
    turn_rad: float  # how the walk turns here (+ left)
    ahead: bool  # another way goes on straight
    #: side -> the polylines of the ways on that side not taken
    side_ways: dict[Side, list[np.ndarray]]
    taken_way: np.ndarray
    _kinds: dict[int, WayKind] = field(default_factory=dict, repr=False)

    def kind(self, line: np.ndarray, graph: RouteGraph, navgrid: NavGrid) -> WayKind:
        k = self._kinds.get(id(line))
        if k is None:
            k = self._kinds[id(line)] = _kind(graph, navgrid, line)
        return k

    def taken(self, graph: RouteGraph, navgrid: NavGrid) -> WayKind:
        return self.kind(self.taken_way, graph, navgrid)

    def has_way(self, side: Side, kind: WayKind, graph: RouteGraph, navgrid: NavGrid) -> bool:
        """Whether a way of that kind leaves on that side."""
        return any(self.kind(line, graph, navgrid) == kind for line in self.side_ways[side])


@dataclass(frozen=True, kw_only=True)
class Manoeuvre:
    """A turn the visitor is told: where, how much, and what tells them where it is."""

    s: float
    at: np.ndarray
    turn_rad: float
    junction: Junction | None
    way: WayKind  # the kind of way taken (a junction) or ending (a corner)
    at_end: bool  # the way straight on ends here
    ordinal: int | None  # the n-th way of its kind on that side since the last manoeuvre

    @property
    def side(self) -> Side:
        return "left" if self.turn_rad > 0 else "right"


def cells_at(navgrid: NavGrid, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(iy, ix, inside): the grid cell each point [n, 2] rounds to, and whether it is on the
    grid (a point on a cell's edge goes to one cell: the strict reading, for sight lines)."""
    res = float(navgrid.resolution_m)
    ix = np.rint((pts[:, 0] - navgrid.origin_xy[0]) / res).astype(np.int64)
    iy = np.rint((pts[:, 1] - navgrid.origin_xy[1]) / res).astype(np.int64)
    ny, nx = navgrid.shape
    return iy, ix, (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)


def _clearance(graph: RouteGraph, navgrid: NavGrid, pts: np.ndarray) -> np.ndarray:
    """Clearance (m) at each point (0 off the grid)."""
    iy, ix, ok = cells_at(navgrid, pts)
    out = np.zeros(len(pts))
    out[ok] = graph.clearance_m[iy[ok], ix[ok]]
    return out


def _kind(graph: RouteGraph, navgrid: NavGrid, line: np.ndarray) -> WayKind:
    """A way's kind from its clearance over its first ``PROBE_M`` (past the junction's own
    open floor)."""
    seg = np.hypot(*np.diff(line, axis=0).T) if len(line) > 1 else np.zeros(0)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    near = line[(along >= 0.5) & (along <= PROBE_M + 0.5)]
    if not len(near):
        near = line[-1:]
    c = _clearance(graph, navgrid, near)
    if float(c.min()) <= DOOR_MAX_CLEARANCE_M + 1e-9:
        return "door"
    return "corridor" if float(c.max()) <= CORRIDOR_MAX_CLEARANCE_M else "hall"


def _probe(line: np.ndarray) -> np.ndarray:
    """The point ``PROBE_M`` along a polyline (its end if shorter)."""
    seg = np.hypot(*np.diff(line, axis=0).T) if len(line) > 1 else np.zeros(0)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    t = min(PROBE_M, float(along[-1]))
    return np.array([np.interp(t, along, line[:, 0]), np.interp(t, along, line[:, 1])])


def junctions_on(walk: Walk, graph: RouteGraph, navgrid: NavGrid) -> list[Junction]:
    """The route graph's junctions the walk goes through, in walking order, each with the ways
    it leaves on either hand (close junctions merged: a crossing is often two on a skeleton)."""
    res = float(navgrid.resolution_m)
    found: list[tuple[float, int]] = []
    places = graph.junctions
    if places:
        xy = np.array([p.xy for p in places], dtype=float)
        lo = walk.points.min(axis=0) - 4.0
        hi = walk.points.max(axis=0) + 4.0
        near = np.nonzero(np.all((xy >= lo) & (xy <= hi), axis=1))[0]
        if len(near):
            # each junction's nearest sample of the walk, all at once
            dist, k = cKDTree(walk.points).query(xy[near])
            clear = _clearance(graph, navgrid, xy[near])
            for j, d, i, c in zip(near, dist, k, clear, strict=True):
                s = float(walk.s[int(i)])
                if d <= max(1.0, float(c) + res) and 0.5 < s < walk.length_m - 0.5:
                    found.append((s, places[int(j)].id))
    found.sort()
    clusters: list[list[tuple[float, int]]] = []
    for s, pid in found:
        if clusters and s - clusters[-1][-1][0] <= JUNCTION_MERGE_M:
            clusters[-1].append((s, pid))
        else:
            clusters.append([(s, pid)])
    out = []
    for cl in clusters:
        ids = {pid for _, pid in cl}
        s = float(np.mean([s for s, _ in cl]))
        h_in = walk.heading(s - PROBE_M, s) if s > 1.0 else walk.heading(0.0, s + PROBE_M)
        h_out = walk.heading(s, s + PROBE_M)
        ways: list[tuple[float, np.ndarray]] = []
        for pid in ids:
            here = np.asarray(graph.places[pid].xy)
            for line, probe in graph.ways(pid, _probe):
                far = line[-1]
                if any(
                    q != pid and math.dist(graph.places[q].xy, (far[0], far[1])) < 1e-6 for q in ids
                ):
                    continue  # between two nodes of one crossing
                ways.append((turn_between(h_in, bearing(here, probe)), line))
        if not ways:
            continue
        turn = turn_between(h_in, h_out)
        taken = min(range(len(ways)), key=lambda i: abs(turn_between(ways[i][0], turn)))
        back = min(range(len(ways)), key=lambda i: abs(turn_between(ways[i][0], math.pi)))
        side_ways: dict[Side, list[np.ndarray]] = {"left": [], "right": []}
        ahead = False
        for i, (rel, line) in enumerate(ways):
            if i in (taken, back):
                continue
            deg = math.degrees(rel)
            if abs(deg) < SIDE_MIN_DEG:
                ahead = True
            elif SIDE_MIN_DEG <= deg <= 180.0 - SIDE_MIN_DEG:
                side_ways["left"].append(line)
            elif -180.0 + SIDE_MIN_DEG <= deg <= -SIDE_MIN_DEG:
                side_ways["right"].append(line)
        xy = walk.point_at(s)
        out.append(
            Junction(
                s=s,
                xy=xy,
                clearance_m=float(_clearance(graph, navgrid, xy[None])[0]),
                turn_rad=turn,
                ahead=ahead,
                side_ways=side_ways,
                taken_way=ways[taken][1],
            )
        )
    return out


def _blocked_ahead(navgrid: NavGrid, at: np.ndarray, heading: float, reach_m: float) -> bool:
    u = np.array([math.cos(heading), math.sin(heading)])
    n = max(2, int(math.ceil(reach_m / (navgrid.resolution_m / 4.0))) + 1)
    t = np.linspace(0.0, reach_m, n)[:, None]
    return not bool(np.all(navgrid.walkable(at[None, :] + t * u[None, :])))


def manoeuvres(
    walk: Walk, junctions: list[Junction], navgrid: NavGrid, graph: RouteGraph
) -> list[Manoeuvre]:
    """The turns a visitor is told, in walking order.

    Route descriptions that people follow name actions only where a choice is made (Denis'
    skeletal descriptions): at a *junction*, where the walkable space branches (a node of
    degree 3 or more of the route graph), or at a *corner*, where the way itself turns by at
    least ``CORNER_DEG`` (in an open hall, where other ways are open all round,
    ``MIN_TURN_DEG``). Between them the visitor follows the way. A bend under ``MIN_TURN_DEG``
    with no other way to take is never said, and bends a few metres apart are one manoeuvre
    (Klippel's wayfinding choremes: a jog through a doorway is one "turn", not two). Ways passed
    on the turn's side are counted ("the second corridor on your left": numerical chunking).
    """
    corners, cs = walk.corners, walk.corner_s
    # bends of the taut walk, grouped when a few metres apart
    groups: list[list[tuple[float, float, int]]] = []  # (s, turn, corner index)
    for i in range(1, len(corners) - 1):
        t = turn_between(bearing(corners[i - 1], corners[i]), bearing(corners[i], corners[i + 1]))
        if groups and cs[i] - groups[-1][-1][0] < MANOEUVRE_M:
            groups[-1].append((float(cs[i]), t, i))
        else:
            groups.append([(float(cs[i]), t, i)])
    found: list[tuple[float, float, Junction | None, int | None]] = []  # (s, turn, junction)
    used: set[int] = set()
    for g in groups:
        total = sum(t for _, t, _ in g)
        s_lo, s_hi = g[0][0], g[-1][0]
        near = [j for j in junctions if s_lo - JUNCTION_MATCH_M <= j.s <= s_hi + JUNCTION_MATCH_M]
        if near:
            mid = 0.5 * (s_lo + s_hi)
            at_j = min(near, key=lambda k: abs(k.s - mid))
            used.add(id(at_j))
            if abs(math.degrees(total)) >= MIN_TURN_DEG:
                rep = max(g, key=lambda e: abs(e[1]))
                found.append((rep[0], total, at_j, rep[2]))
            continue
        # a bend in an open hall is a decision (other ways are open all round); in a
        # corridor only a corner is
        rep = max(g, key=lambda e: abs(e[1]))
        approach = walk.points[(walk.s >= rep[0] - APPROACH_M) & (walk.s <= rep[0] - 0.5)]
        in_hall = (
            bool(len(approach))
            and float(np.max(_clearance(graph, navgrid, approach))) > CORRIDOR_MAX_CLEARANCE_M
        )  # open floor anywhere on the way there
        if abs(math.degrees(total)) >= (MIN_TURN_DEG if in_hall else CORNER_DEG):
            found.append((rep[0], total, None, rep[2]))
    # a junction where the walk leaves a straighter way for one at least MIN_TURN_DEG off
    for jn in junctions:
        if id(jn) in used or abs(math.degrees(jn.turn_rad)) < MIN_TURN_DEG:
            continue
        found.append((jn.s, jn.turn_rad, jn, None))
    found.sort(key=lambda e: e[0])
    out: list[Manoeuvre] = []
    prev_s = 0.0
    for s, turn, j, corner in found:
        at = corners[corner] if corner is not None else walk.point_at(s)
        h_in = walk.heading(max(prev_s, s - PROBE_M), s) if s > 0.5 else walk.heading(0, s + 1)
        # the way walked just before: a corridor or a hall
        stretch = walk.points[(walk.s >= max(prev_s, s - APPROACH_M)) & (walk.s <= s - 0.5)]
        wide = len(stretch) and float(np.median(_clearance(graph, navgrid, stretch))) > (
            CORRIDOR_MAX_CLEARANCE_M
        )
        here: WayKind = "hall" if wide else "corridor"
        reach = 1.5 + (j.clearance_m if j is not None else 0.0) + float(navgrid.resolution_m)
        at_end = _blocked_ahead(navgrid, np.asarray(at, dtype=float), h_in, reach) and not (
            j is not None and j.ahead
        )
        ordinal = None
        way: WayKind = here
        if j is not None:
            way = j.taken(graph, navgrid)
            side: Side = "left" if turn > 0 else "right"
            if here == "corridor" and way in ("corridor", "door"):
                passed = [
                    k
                    for k in junctions
                    if prev_s + 0.5 < k.s < j.s - 0.5 and k.has_way(side, way, graph, navgrid)
                ]
                n = len(passed) + 1
                ordinal = n if n <= MAX_ORDINAL else None
        out.append(
            Manoeuvre(
                s=s,
                at=np.asarray(at, dtype=float),
                turn_rad=turn,
                junction=j,
                way=here if at_end else way,
                at_end=at_end,
                ordinal=ordinal,
            )
        )
        prev_s = s
    return out
