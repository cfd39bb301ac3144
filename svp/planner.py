"""The SVP planner's public API: one :class:`Planner` per scenario answers many requests.

It holds the scenario's grids (loaded lazily per resolution, cached on disk by
:mod:`svp.cache`), turns a :class:`~svp.models.PlanRequest` into a grid-agnostic
:class:`~svp.search.Problem`, runs the chosen search and writes the :class:`PlanResult`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from svp.cache import Grids, load_or_build_grids
from svp.constraints import visitor_threshold
from svp.errors import RequestError, ScenarioError
from svp.models import (
    GuideModel,
    PlannerParams,
    PlanRequest,
    PlanResult,
    Point2,
    Pose2,
    VisitorModel,
)
from svp.scenario import Scenario, load_scenario
from svp.search import Evaluation, Problem, SearchOutcome, evaluate, exhaustive, run_search

log = logging.getLogger(__name__)


def condense(exc: ValidationError) -> str:
    """A pydantic error as one line: the first problem, where it is, and how many more."""
    errors = exc.errors()
    first = errors[0]
    loc = ".".join(str(p) for p in first["loc"]) or "input"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{loc}: {first['msg']}{more}"


class Planner:
    """Answers plan requests on one scenario; safe to call from several threads."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        cache_dir: Path | str | None = None,
        backend: str = "ray",
        progress: bool = False,
        workers: int = 2,
    ) -> None:
        self.scenario = scenario
        self.workers = workers
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.backend = backend
        self.progress = progress
        self._grids: dict[float, Grids] = {}
        self._scores: dict[tuple[float, str, float], np.ndarray] = {}
        self._dest_distances: dict[tuple[float, float, float], np.ndarray] = {}
        self._centers = {lm.name: lm.center for lm in scenario.landmarks}
        self._lock = threading.Lock()

    @classmethod
    def from_scenario(cls, name_or_path: str | Path, **kwargs: Any) -> Planner:
        """A planner for a built-in scenario name or a scenario folder."""
        return cls(load_scenario(name_or_path), **kwargs)

    # --- grids -------------------------------------------------------------------------

    def resolution_for(self, params: PlannerParams) -> float:
        return float(params.resolution_m or self.scenario.spec.grid.resolution_m)

    def grids(self, resolution_m: float | None = None) -> Grids:
        """The grids at a resolution, built or read from the cache on first use."""
        res = float(resolution_m or self.scenario.spec.grid.resolution_m)
        with self._lock:
            grids = self._grids.get(res)
            if grids is None:
                grids = load_or_build_grids(
                    self.scenario,
                    resolution_m=res,
                    backend=self.backend,
                    cache_dir=self.cache_dir,
                    progress=self.progress,
                    workers=self.workers,
                )
                self._grids[res] = grids
        return grids

    # --- requests ----------------------------------------------------------------------

    def request_for(
        self,
        destination: str,
        *,
        guide_xy: tuple[float, float],
        visitor_xy: tuple[float, float],
        visitor_model: VisitorModel | None = None,
        guide_model: GuideModel | None = None,
        params: PlannerParams | None = None,
    ) -> PlanRequest:
        """A request for one of the scenario's destinations, its routes as the landmarks."""
        try:
            dest = self.scenario.destination(destination)
            landmarks = self.scenario.landmark_requests(destination)
        except ScenarioError as exc:
            raise RequestError(str(exc)) from None
        try:
            return PlanRequest(
                guide=Point2(x=guide_xy[0], y=guide_xy[1]),
                visitor=Point2(x=visitor_xy[0], y=visitor_xy[1]),
                destination=Point2(x=dest.position[0], y=dest.position[1]),
                landmarks=landmarks,
                visitor_model=visitor_model or VisitorModel(),
                guide_model=guide_model or GuideModel(),
                params=params or PlannerParams(),
            )
        except ValidationError as exc:
            raise RequestError(condense(exc)) from None

    def problem(self, request: PlanRequest) -> Problem:
        """The request on the grids: snapped starts, path lengths, scores, entries."""
        grids = self.grids(self.resolution_for(request.params))
        nav, vis = grids.navgrid, grids.visibility
        names = list(dict.fromkeys(lm.name for lm in request.landmarks))
        for name in names:
            if name not in vis.landmark_names:
                raise RequestError(
                    f"unknown landmark {name!r} (scenario {self.scenario.name!r} has: "
                    f"{', '.join(vis.landmark_names)})"
                )
        g0 = _snap(nav, request.guide, "guide")
        v0 = _snap(nav, request.visitor, "visitor")
        g0_xy, v0_xy = nav.center_of(*g0), nav.center_of(*v0)

        dest_points: list[tuple[float, float]] = []
        entry_dest: list[int] = []
        for lm in request.landmarks:
            p = (lm.destination or request.destination).as_tuple()
            if p not in dest_points:
                dest_points.append(p)
            entry_dest.append(dest_points.index(p))
        d_visitor = nav.distances_from(*v0_xy)
        d_dest = [
            self._distances_to(nav, _exit_point(nav, x, y, d_visitor)) for x, y in dest_points
        ]

        res = float(nav.resolution_m)
        gh, vh = request.guide_model.eye_height_m, request.visitor_model.eye_height_m
        guide_score = np.stack([self._score(vis, res, n, gh) for n in names])
        visitor_score = np.stack([self._score(vis, res, n, vh) for n in names])
        return Problem(
            origin_xy=(float(nav.origin_xy[0]), float(nav.origin_xy[1])),
            resolution_m=float(nav.resolution_m),
            floor_z=float(nav.floor_z),
            free=nav.free,
            d_guide_m=nav.distances_from(*g0_xy),
            d_visitor_m=d_visitor,
            d_destination_m=np.stack(d_dest),
            guide_score=guide_score,
            visitor_score=visitor_score,
            landmark_center=np.stack([self._centers[n] for n in names]),
            landmark_names=tuple(names),
            entry_landmark=np.array([names.index(lm.name) for lm in request.landmarks]),
            entry_destination=np.array(entry_dest, dtype=np.int64),
            entry_duration_s=np.array([lm.route_duration_s for lm in request.landmarks]),
            entry_complexity=np.array(
                [lm.route_complexity for lm in request.landmarks], dtype=float
            ),
            guide_start=g0,
            visitor_start=v0,
            guide_model=request.guide_model,
            visitor_model=request.visitor_model,
            params=request.params,
        )

    def _distances_to(self, nav: Any, xy: tuple[float, float]) -> np.ndarray:
        """Path lengths to a destination's exit point: scenario data, computed once and kept."""
        key = (float(nav.resolution_m), round(xy[0], 6), round(xy[1], 6))
        d = self._dest_distances.get(key)
        if d is None:
            d = nav.distances_from(*xy)
            d.setflags(write=False)
            with self._lock:
                if len(self._dest_distances) > 256:
                    self._dest_distances.clear()
                self._dest_distances[key] = d
        return d

    def _score(self, vis: Any, res: float, name: str, eye_height_m: float) -> np.ndarray:
        """A landmark's score layer at an eye height, interpolated once and kept."""
        key = (res, name, round(eye_height_m, 6))
        layer = self._scores.get(key)
        if layer is None:
            layer = vis.score(name, eye_height_m)
            layer.setflags(write=False)
            with self._lock:
                if len(self._scores) > 1024:  # many distinct heights: start over
                    self._scores.clear()
                self._scores[key] = layer
        return layer

    def plan(self, request: PlanRequest) -> PlanResult:
        """Where the guide and the visitor should stand, and which landmark to point at."""
        t0 = time.perf_counter()
        problem = self.problem(request)
        ev = evaluate(problem)
        outcome = run_search(ev, request.params.search)
        result = _result(request, ev, outcome)
        result.planning_time_s = time.perf_counter() - t0
        if result.status == "ok":
            log.info(
                "plan: point at %s%s, cost %.2f (%s), guide %s, visitor %s, %d states, %.3f s",
                result.landmark,
                f" (route {result.route})" if result.route else "",
                result.cost,
                _why(result),
                _fmt(result.guide),
                _fmt(result.visitor),
                result.states_explored,
                result.planning_time_s,
            )
        else:
            log.info("plan: no solution: %s", result.reason)
        return result


def _snap(nav: Any, p: Point2, who: str) -> tuple[int, int]:
    try:
        cell = nav.nearest_free(p.x, p.y)
    except RequestError as exc:
        raise RequestError(f"{who} position: {exc}") from None
    return (int(cell[0]), int(cell[1]))


def _exit_point(nav: Any, x: float, y: float, d_visitor: np.ndarray) -> tuple[float, float]:
    """Where the visitor leaves the grid on the way to (x, y) (§V-A): the point itself on a free
    cell, else the centre of the reachable free cell nearest it (as NavGrid.exit_point, reusing
    the visitor's path lengths instead of running Dijkstra again)."""
    cell = nav.cell_of(x, y)
    if cell is not None and nav.free[cell]:
        if not math.isfinite(float(d_visitor[cell])):
            raise RequestError(
                f"destination ({x:.2f}, {y:.2f}) cannot be reached from the visitor's position"
            )
        return (float(x), float(y))
    X, Y = nav.centers()
    d2 = np.where(np.isfinite(d_visitor), (X - x) ** 2 + (Y - y) ** 2, np.inf)
    best = int(np.argmin(d2))
    if not math.isfinite(float(d2.flat[best])):
        raise RequestError(f"destination ({x:.2f}, {y:.2f}): no free cell is reachable")
    iy, ix = divmod(best, nav.shape[1])
    cx, cy = nav.center_of(iy, ix)
    return (float(cx), float(cy))


def _fmt(pose: Pose2 | None) -> str:
    return "-" if pose is None else f"({pose.x:.2f}, {pose.y:.2f})"


def _why(result: PlanResult) -> str:
    t = result.cost_terms
    return (
        f"guiding {t.get('t_guide_s', 0.0):.1f} s, directions {t.get('t_indic_s', 0.0):.1f} s, "
        f"then {t.get('t_destination_s', 0.0):.1f} s to go, visibility deficit "
        f"{t.get('visibility_deficit', 0.0):.2f}, angle factor {t.get('angle_factor', 0.0):.2f}"
    )


def _start_state(ev: Evaluation) -> int | None:
    """The state X0 itself (both at their snapped start cells), if it is on the ring."""
    p = ev.problem
    nx = p.shape[1]
    diy = p.visitor_start[0] - p.guide_start[0]
    dix = p.visitor_start[1] - p.guide_start[1]
    k = ev.ring.index_of(diy, dix)
    if k is None:
        return None
    g0 = p.guide_start[0] * nx + p.guide_start[1]
    hit = np.flatnonzero((ev.guide_cell == g0) & (ev.offset == k))
    return int(hit[0]) if len(hit) else None


def _result(request: PlanRequest, ev: Evaluation, outcome: SearchOutcome) -> PlanResult:
    p = ev.problem
    if ev.ring.size == 0:
        return PlanResult(
            status="no_solution",
            reason=(
                f"no visitor cell is {p.params.interaction_distance_m:g} m "
                f"(+-{p.params.interaction_tolerance:.0%}) from the guide's at resolution "
                f"{p.resolution_m:g} m, beyond the {p.params.collision_distance_m:g} m "
                "collision distance: use a finer grid"
            ),
            search=outcome.search,
        )
    state, entry = outcome.state, outcome.entry
    s0 = _start_state(ev) if request.params.prefer_start else None
    if s0 is not None and np.isfinite(ev.cost[s0]):
        state, entry = s0, int(ev.entry[s0])
    if state is None or entry is None:
        reason = ev.reason()
        if outcome.search != "exhaustive":
            best = exhaustive(ev)
            if best.state is not None:
                reason = (
                    f"the {outcome.search} search explored {outcome.states_explored} states from "
                    f"the start and found no valid one (an exhaustive search finds one, cost "
                    f"{best.cost:.2f})"
                )
        return PlanResult(
            status="no_solution",
            reason=reason,
            states_explored=outcome.states_explored,
            search=outcome.search,
        )

    nx = p.shape[1]
    gcell, vcell = int(ev.guide_cell[state]), int(ev.visitor_cell[state])
    g_xy = p.cell_xy(np.array([gcell]))[0]
    v_xy = p.cell_xy(np.array([vcell]))[0]
    lm = int(p.entry_landmark[entry])
    center = p.landmark_center[lm]
    terms = ev.terms(state, entry)
    to_lm_v = center[:2] - v_xy
    yaw_v = math.atan2(to_lm_v[1], to_lm_v[0])
    yaw_g = _bisector_yaw(g_xy, v_xy, center[:2])

    thr_v = visitor_threshold(p.params, p.visitor_model)
    gs = p.guide_score.reshape(len(p.landmark_names), -1)[:, gcell]
    vs = p.visitor_score.reshape(len(p.landmark_names), -1)[:, vcell]
    seen = (gs >= p.params.v_min_guide) & (vs >= thr_v)
    request_names = list(dict.fromkeys(lm_.name for lm_ in request.landmarks))
    visible = [n for n in request_names if seen[p.landmark_names.index(n)]]

    d_v = float(p.d_visitor_m.ravel()[vcell])
    guide_moves = gcell != p.guide_start[0] * nx + p.guide_start[1]
    cost_terms = terms.at(0)
    cost_terms["d_guide_m"] = float(p.d_guide_m.ravel()[gcell])
    cost_terms["d_visitor_m"] = d_v
    cost_terms["guide_score"] = float(gs[lm])
    cost_terms["visitor_score"] = float(vs[lm])
    return PlanResult(
        status="ok",
        guide=Pose2(x=round(float(g_xy[0]), 9), y=round(float(g_xy[1]), 9), yaw=yaw_g),
        visitor=Pose2(x=round(float(v_xy[0]), 9), y=round(float(v_xy[1]), 9), yaw=yaw_v),
        landmark=p.landmark_names[lm],
        route=request.landmarks[entry].route,
        visible_landmarks=visible,
        cost=float(terms.cost[0]),
        cost_terms=cost_terms,
        guiding=bool(guide_moves or d_v >= p.params.guiding_threshold_m),
        states_explored=outcome.states_explored,
        search=outcome.search,
    )


def _bisector_yaw(guide: np.ndarray, visitor: np.ndarray, landmark: np.ndarray) -> float:
    """Heading halfway between the visitor and the landmark, so the guide can look at both."""
    a = visitor - guide
    b = landmark - guide
    na, nb = float(np.hypot(*a)), float(np.hypot(*b))
    if nb < 1e-9:
        return math.atan2(a[1], a[0])
    if na < 1e-9:
        return math.atan2(b[1], b[0])
    s = a / na + b / nb
    if float(np.hypot(*s)) < 1e-9:  # opposite directions: face sideways, both at the edges
        return math.atan2(b[1], b[0]) + math.pi / 2.0
    return math.atan2(s[1], s[0])
