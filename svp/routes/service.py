"""Directions for a scenario's destinations, and T_Indic / C_Indic for every spot in play, so
eq. (1) can weigh, for each candidate placement, the directions the visitor would be given there.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import numpy as np
from scipy.ndimage import distance_transform_edt

from svp.errors import SvpError
from svp.navgrid import NavGrid
from svp.routes.anchors import ambiguous
from svp.routes.decisions import cells_at
from svp.routes.directions import Directions, RouteContext, compute_directions
from svp.routes.graph import RouteGraph, build_route_graph
from svp.routes.names import spoken_names
from svp.scenario import DestinationSpec, Scenario
from svp.visibility import VisibilityGrid

log = logging.getLogger(__name__)

#: A destination's landmark is one of its routes' landmarks this close to it (m).
DESTINATION_LANDMARK_M = 3.0
#: About how many representative spots a plan's T_Indic/C_Indic are computed from (each spot in
#: play takes its nearest one's): a destination's first plan stays bounded on a floor of any
#: size.
CELLS_PER_CALL = 10
#: Representative spots are at least this far apart (m).
LATTICE_M = 1.6
#: The visitor's eye height landmarks are judged from on the way (m): an adult's.
ROUTE_EYE_HEIGHT_M = 1.6
#: Goals whose shortest-path tree and directions are kept (oldest forgotten first).
MAX_GOALS = 64


class DirectionsService:
    """Route directions over one scenario's navigation grid (thread-safe). With the
    visibility grid, the landmarks named at decision points are those the visitor sees on the
    way there; without it, only the pointed one and the destination's are named.

    One per navigation grid: it builds the route graph once, keeps a shortest-path tree per
    destination, and caches the directions' duration and step count per (destination, cell):
    the paper's T_Indic(l, X), C_Indic(l, X) for each candidate placement.
    """

    def __init__(
        self,
        scenario: Scenario,
        navgrid: NavGrid,
        visibility: VisibilityGrid | None = None,
        *,
        route_graph: Callable[[NavGrid], RouteGraph] = build_route_graph,
    ) -> None:
        self.scenario = scenario
        self._route_graph = route_graph  # built, or read from a cache (svp.cache)
        self.navgrid = navgrid
        self.visibility = visibility
        self.landmarks = {lm.name: lm.center for lm in scenario.landmarks}
        #: what the robot calls each landmark it may name aloud
        self.names = spoken_names(scenario.spec.landmarks)
        self.titled = {ls.name for ls in scenario.spec.landmarks if ls.title}
        self._seen: dict[str, tuple[int, int, np.ndarray]] = {}  # row, col, window of scores
        self._graph: RouteGraph | None = None
        self._context: RouteContext | None = None
        self._trees: dict[tuple[float, float], np.ndarray] = {}
        self._fields: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._lock = threading.Lock()

    @property
    def graph(self) -> RouteGraph:
        with self._lock:
            if self._graph is None:
                self._graph = self._route_graph(self.navgrid)
            return self._graph

    def seen_from(self, landmark: str, points: np.ndarray) -> np.ndarray:
        """Visibility scores of a landmark from an adult's eyes at floor points [n, 2]."""
        vis = self.visibility
        if vis is None or landmark not in vis.landmark_names:
            return np.zeros(len(points))
        kept = self._seen.get(landmark)
        if kept is None:
            h = min(max(ROUTE_EYE_HEIGHT_M, vis.eye_heights_m[0]), vis.eye_heights_m[-1])
            layer = vis.score(landmark, h)
            rows, cols = np.nonzero(layer)
            if len(rows):  # only the window where it is seen at all (site-scale memory)
                r0, c0 = int(rows.min()), int(cols.min())
                window = layer[r0 : int(rows.max()) + 1, c0 : int(cols.max()) + 1]
                kept = (r0, c0, window.astype(np.float32))
            else:
                kept = (0, 0, np.zeros((0, 0), dtype=np.float32))
            with self._lock:
                self._seen[landmark] = kept
        r0, c0, window = kept
        iy, ix, _ = cells_at(self.navgrid, points)
        iy, ix = iy - r0, ix - c0
        inside = (iy >= 0) & (iy < window.shape[0]) & (ix >= 0) & (ix < window.shape[1])
        out = np.zeros(len(points))
        out[inside] = window[iy[inside], ix[inside]]
        return out

    def context(self) -> RouteContext:
        """What directions over this building are made of (made once)."""
        with self._lock:
            ctx = self._context
        if ctx is None:
            ctx = self._make_context()
            with self._lock:
                self._context = ctx
        return ctx

    def _make_context(self) -> RouteContext:
        return RouteContext(
            navgrid=self.navgrid,
            graph=self.graph,
            centres=self.landmarks,
            names=self.names,
            titled=self.titled,
            seen_from=self.seen_from if self.visibility is not None else None,
            places=tuple(self.places()),
            marks=frozenset(
                lm
                for lm in (self.destination_landmark(d) for d in self.scenario.spec.destinations)
                if lm is not None
            ),
            ambiguous=frozenset(ambiguous(self.names, self.landmarks)),
        )

    def destination_landmark(self, dest: DestinationSpec) -> str | None:
        """The landmark that marks the destination itself (its shop front, its door)."""
        best, best_d = None, DESTINATION_LANDMARK_M
        for r in dest.routes:
            c = self.landmarks.get(r.landmark)
            if c is not None:
                d = math.dist((float(c[0]), float(c[1])), dest.position)
                if d <= best_d:
                    best, best_d = r.landmark, d
        return best

    def places(self) -> list[tuple[float, float]]:
        """Where each destination is, as a visitor passing sees it (its landmark, else it)."""
        out = []
        for d in self.scenario.spec.destinations:
            lm = self.destination_landmark(d)
            c = self.landmarks[lm] if lm is not None else d.position
            out.append((float(c[0]), float(c[1])))
        return out

    def _tree(self, goal_xy: tuple[float, float]) -> np.ndarray:
        key = (round(goal_xy[0], 6), round(goal_xy[1], 6))
        with self._lock:
            tree = self._trees.get(key)
        if tree is None:
            tree = self.navgrid.predecessors_to(goal_xy)
            with self._lock:
                if len(self._trees) >= MAX_GOALS:
                    self._trees.pop(next(iter(self._trees)))
                self._trees[key] = tree
        return tree

    def directions(
        self,
        *,
        destination: str,
        start_xy: tuple[float, float],
        pointed: str | None,
        goal_xy: tuple[float, float] | None = None,
    ) -> Directions:
        """Directions from ``start_xy`` to a scenario destination (or ``goal_xy``, where the
        visitor leaves the map on the way there)."""
        dest = self.scenario.destination(destination)
        goal = goal_xy or dest.position
        return compute_directions(
            self.context(),
            start_xy=start_xy,
            goal_xy=goal,
            pointed=pointed,
            destination=dest.spoken,
            destination_landmark=self.destination_landmark(dest),
            predecessors=self._tree(goal),
        )

    def indic_field(
        self,
        *,
        goal_xy: tuple[float, float],
        needed: np.ndarray,
        destination: str | None,
        budget: int = CELLS_PER_CALL,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(T_Indic s, C_Indic) float [ny, nx] of the directions from each ``needed`` cell to
        ``goal_xy``; inf elsewhere.

        The directions are computed from representative spots: the free cells of a lattice
        over the needed cells, at least ``LATTICE_M`` apart and coarse enough that about
        ``budget`` of them fall among the needed cells; each needed cell takes its nearest
        representative's values. The spacing depends only on how many cells are needed and a
        representative's directions only on where it is, so the same request gets the same
        field whatever was asked before (representatives already computed for this goal are
        reused), and a plan's time stays bounded however wide its range.
        """
        nav = self.navgrid
        shape = nav.shape
        t_out, c_out = np.full(shape, np.inf), np.full(shape, np.inf)
        want = np.asarray(needed, dtype=bool) & nav.free
        cells = np.argwhere(want)
        if not len(cells):
            return t_out, c_out
        res = float(nav.resolution_m)
        step = max(
            1,
            int(round(LATTICE_M / res)),
            int(math.ceil(math.sqrt(len(cells) / max(budget, 1)))),
        )
        lo = np.maximum((cells.min(axis=0) // step) * step - step, 0)
        hi = np.minimum(cells.max(axis=0) + step + 1, np.array(shape))
        box = (slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1])))
        iy, ix = np.mgrid[box]
        lattice = (iy % step == 0) & (ix % step == 0) & nav.free[box]
        if not lattice.any():  # a sliver of floor between lattice lines: its first cell
            lattice = np.zeros_like(lattice)
            lattice[cells[0][0] - lo[0], cells[0][1] - lo[1]] = True
        _, (ny, nx) = distance_transform_edt(~lattice, return_indices=True)
        sub = want[box]
        rep_y = ny[sub] + lo[0]
        rep_x = nx[sub] + lo[1]
        reps = np.unique(np.stack([rep_y, rep_x], axis=1), axis=0)
        key = (round(goal_xy[0], 6), round(goal_xy[1], 6))
        with self._lock:
            t_s, c, done = self._fields.get(
                key,
                (np.full(shape, np.inf), np.full(shape, np.inf), np.zeros(shape, dtype=bool)),
            )
        todo = reps[~done[reps[:, 0], reps[:, 1]]]
        if len(todo):
            t0 = time.perf_counter()
            t_s, c, done = t_s.copy(), c.copy(), done.copy()
            tree = self._tree(goal_xy)
            dest = self.scenario.destination(destination) if destination else None
            spoken = dest.spoken if dest else "destination"
            dest_lm = self.destination_landmark(dest) if dest else None
            ctx = self.context()
            for ry, rx in todo:
                xy = nav.center_of(int(ry), int(rx))
                done[ry, rx] = True
                try:
                    d = compute_directions(
                        ctx,
                        start_xy=xy,
                        goal_xy=goal_xy,
                        pointed=None,
                        destination=spoken,
                        destination_landmark=dest_lm,
                        predecessors=tree,
                    )
                except SvpError:  # unreachable: stays inf
                    continue
                t_s[ry, rx], c[ry, rx] = d.duration_s, d.complexity
            with self._lock:
                if len(self._fields) >= MAX_GOALS:  # a bounded cache, whatever is asked
                    self._fields.pop(next(iter(self._fields)))
                self._fields[key] = (t_s, c, done)
            log.info(
                "directions to (%.1f, %.1f) from %d spots %d cells apart in %.3f s "
                "(T_Indic, C_Indic)",
                goal_xy[0],
                goal_xy[1],
                len(todo),
                step,
                time.perf_counter() - t0,
            )
        t_out[want] = t_s[rep_y, rep_x]
        c_out[want] = c[rep_y, rep_x]
        return t_out, c_out
