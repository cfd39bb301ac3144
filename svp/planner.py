"""The SVP planner's public API: one :class:`Planner` per scenario answers many requests."""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError
from scipy.ndimage import binary_dilation

from svp.cache import MIN_SCORE, Grids, load_or_build_grids, load_or_build_route_graph
from svp.constraints import elevation_rad, interaction_distance_ok, visitor_threshold
from svp.cost import CostWeights, eq1_cost
from svp.errors import RequestError, ScenarioError, condense
from svp.measure import Remeasurer
from svp.models import (
    GuideModel,
    PlannerParams,
    PlanRequest,
    PlanResult,
    Point2,
    VisitorModel,
)
from svp.placement import (
    Measure,
    MeasureOnce,
    Placement,
    cells_in_play,
    check_thresholds,
    cost_of_choice,
    exit_point,
    fmt,
    snap,
    why,
)
from svp.routes.directions import Directions
from svp.routes.names import spoken_names
from svp.routes.service import DirectionsService
from svp.scenario import Scenario, load_scenario
from svp.search import (
    Evaluation,
    Problem,
    SearchOutcome,
    Verifier,
    choose,
    evaluate,
    exhaustive,
    run_search,
)

log = logging.getLogger(__name__)


class Planner:
    """Answers plan requests on one scenario; safe to call from several threads.

    It holds the scenario's grids (loaded lazily per resolution, cached on disk by
    :mod:`svp.cache`), turns a :class:`~svp.models.PlanRequest` into a grid-agnostic
    :class:`~svp.search.Problem`, runs the chosen search and writes the
    :class:`~svp.models.PlanResult`.
    """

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
        self._remeasure = Remeasurer(scenario, min_score=MIN_SCORE)
        self._directions: dict[float, DirectionsService] = {}
        self._names: dict[str, str] | None = None
        self._lock = threading.Lock()

    @classmethod
    def from_scenario(cls, name_or_path: str | Path, **kwargs: Any) -> Planner:
        """A planner for a scenario.

        ``name_or_path``: a built-in scenario's name (``mall``, ``lab``, ``clinic``,
        ``terminal``) or a folder holding ``scenario.toml``; ``kwargs`` go to the constructor
        (``cache_dir``, ``backend``, ``workers``, ``progress``). Grids are built or read from the
        cache on first use (or at :meth:`prepare`). Raises ScenarioError, one line, for an
        unknown name or a malformed folder."""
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

    def prepare(self, resolution_m: float | None = None) -> None:
        """Do now what a first plan would otherwise do: the grids, the route graph and what
        directions need of the building, and the ray caster that re-measures placements (a
        process that serves visitors calls this at start, so no visitor waits for it)."""
        t0 = time.perf_counter()
        self.directions_service(resolution_m).context()
        self._remeasure.prepare()
        log.info("planner for %s prepared in %.2f s", self.scenario.name, time.perf_counter() - t0)

    def directions_service(self, resolution_m: float | None = None) -> DirectionsService:
        """Route directions over the grid at a resolution (built on first use)."""
        res = float(resolution_m or self.scenario.spec.grid.resolution_m)
        grids = self.grids(res)
        with self._lock:
            service = self._directions.get(res)
            if service is None:
                service = DirectionsService(
                    self.scenario,
                    grids.navgrid,
                    grids.visibility,
                    route_graph=lambda nav: load_or_build_route_graph(
                        self.scenario, nav, cache_dir=self.cache_dir
                    ),
                )
                self._directions[res] = service
        return service

    def spoken_names(self) -> dict[str, str]:
        """What the robot calls each landmark it may name aloud (its title, else a humane
        name; a landmark named only by an identifier is missing)."""
        with self._lock:
            if self._names is None:
                self._names = spoken_names(self.scenario.spec.landmarks)
            return self._names

    def directions(
        self,
        destination: str,
        *,
        start_xy: tuple[float, float],
        pointed: str | None,
        resolution_m: float | None = None,
    ) -> Directions:
        """Directions computed from the building, from where the visitor stands to one of the
        scenario's destinations (the pointed route's exit if it leaves the map)."""
        try:
            dest = self.scenario.destination(destination)
        except ScenarioError as exc:
            raise RequestError(str(exc)) from None
        service = self.directions_service(resolution_m)
        exits = [r.exit for r in dest.routes if r.landmark == pointed and r.exit is not None]
        x, y = exits[0] if exits else dest.position
        nav = service.navgrid
        # only "reachable or not" is read: the visitor's connected part, no search
        d_visitor = nav.distances_within(*start_xy, limit_m=0.0)
        return service.directions(
            destination=destination,
            start_xy=start_xy,
            pointed=pointed,
            goal_xy=exit_point(nav, x, y, d_visitor),
        )

    def visible_together(
        self,
        *,
        guide_xy: tuple[float, float],
        visitor_xy: tuple[float, float],
        landmarks: list[str],
        guide_model: GuideModel | None = None,
        visitor_model: VisitorModel | None = None,
        params: PlannerParams | None = None,
    ) -> list[str]:
        """The landmarks both see from where they stand, each body hiding what it hides from
        the other (re-measured with rays), best seen first."""
        gm, vm, pr = guide_model or GuideModel(), visitor_model or VisitorModel(), params
        pr = pr or PlannerParams()
        if not landmarks:
            return []
        index = np.array([self.scenario.landmark(n).index for n in landmarks])
        n = len(index)
        gs, vs = self._remeasure.pair_scores(
            guide_xy=np.tile(guide_xy, (n, 1)),
            visitor_xy=np.tile(visitor_xy, (n, 1)),
            landmarks=index,
            floor_z=self.scenario.floor_z,
            guide=gm,
            visitor=vm,
            head_clearance_m=pr.head_clearance_m,
            rays=pr.verification_rays,
        )
        thr_v = visitor_threshold(pr, vm)
        margin = np.minimum(gs / max(pr.v_min_guide, 1e-9), vs / max(thr_v, 1e-9))
        seen = [(float(m), name) for m, name in zip(margin, landmarks, strict=True) if m >= 1.0]
        return [name for _, name in sorted(seen, reverse=True)]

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
        base_xy: tuple[float, float] | None = None,
    ) -> PlanRequest:
        """A PlanRequest for one of the scenario's destinations, its routes as the landmarks.

        ``destination``: a destination's name; ``guide_xy`` and ``visitor_xy``: where the robot
        and the visitor stand now (m, scenario frame); ``visitor_model``, ``guide_model`` and
        ``params``: None for their defaults; ``base_xy``: where the robot returns after the task
        (D_max and T_Return are measured from it; None: where it stands now). Raises
        RequestError, one line, for an unknown destination or a bad value."""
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
                base=None if base_xy is None else Point2(x=base_xy[0], y=base_xy[1]),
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
        check_thresholds(request)
        g0 = snap(nav, request.guide, "guide")
        v0 = snap(nav, request.visitor, "visitor")
        g0_xy, v0_xy = nav.center_of(*g0), nav.center_of(*v0)
        # The guide's path lengths are read only on cells within D_max of the base (the range
        # constraint), so both searches stop a cell past what that can need: on a large site a
        # plan then costs what the floor around the robot costs, not the whole floor.
        reach_m = request.guide_model.max_range_m + float(nav.resolution_m)
        if request.base is None:
            d_guide = nav.distances_from(*g0_xy, limit_m=reach_m)
            d_base = d_guide
        else:
            b0 = snap(nav, request.base, "base")
            d_base = nav.distances_from(*nav.center_of(*b0), limit_m=reach_m)
            back_m = float(d_base[g0])
            if math.isfinite(back_m):
                # a cell within D_max of the base is within back_m + D_max of the guide
                d_guide = nav.distances_from(*g0_xy, limit_m=back_m + reach_m)
            else:  # the guide is out of range of its base: how far, if at all?
                d_guide = nav.distances_from(*g0_xy)
                if not math.isfinite(float(d_guide[b0])):
                    raise RequestError(
                        f"base ({request.base.x:.2f}, {request.base.y:.2f}) cannot be reached "
                        f"from the guide's position ({request.guide.x:.2f}, "
                        f"{request.guide.y:.2f})"
                    )

        dest_points: list[tuple[float, float]] = []
        entry_dest: list[int] = []
        for lm in request.landmarks:
            p = (lm.destination or request.destination).as_tuple()
            if p not in dest_points:
                dest_points.append(p)
            entry_dest.append(dest_points.index(p))
        # No placement the visitor walks longer than T_max to can be taken (T_Guide alone would
        # exceed it), so the visitor's search stops just past that walk: farther cells keep the
        # bound (over T_max, and reachable, as before) instead of their exact length.
        walk_m = request.visitor_model.speed_mps * request.params.t_max_s * (1.0 + 1e-9)
        d_visitor = nav.distances_within(*v0_xy, limit_m=walk_m + float(nav.resolution_m))
        d_dest = [self._distances_to(nav, exit_point(nav, x, y, d_visitor)) for x, y in dest_points]

        res = float(nav.resolution_m)
        gh, vh = request.guide_model.eye_height_m, request.visitor_model.eye_height_m
        needed: dict[str, np.ndarray] = {}
        generated = any(
            lm.route_duration_s is None or lm.route_complexity is None for lm in request.landmarks
        )
        if generated or not (vis.covers(gh) and vis.covers(vh)):
            needed = cells_in_play(
                request, nav, d_guide=d_guide, d_base=d_base, d_visitor=d_visitor
            )
        durations, complexities = self._route_inputs(
            request,
            nav,
            [exit_point(nav, x, y, d_visitor) for x, y in dest_points],
            entry_dest,
            needed.get("visitor"),
        )
        guide_score = np.stack(
            [self._score(vis, nav, n, gh, needed.get("guide"), request) for n in names]
        )
        visitor_score = np.stack(
            [self._score(vis, nav, n, vh, needed.get("visitor"), request) for n in names]
        )
        return Problem(
            origin_xy=(float(nav.origin_xy[0]), float(nav.origin_xy[1])),
            resolution_m=res,
            floor_z=float(nav.floor_z),
            free=nav.free,
            d_guide_m=d_guide,
            d_base_m=d_base,
            d_visitor_m=d_visitor,
            d_destination_m=np.stack(d_dest),
            guide_score=guide_score,
            visitor_score=visitor_score,
            landmark_center=np.stack([self._centers[n] for n in names]),
            landmark_names=tuple(names),
            entry_landmark=np.array([names.index(lm.name) for lm in request.landmarks]),
            entry_destination=np.array(entry_dest, dtype=np.int64),
            entry_duration_s=durations,
            entry_complexity=complexities,
            guide_start=g0,
            visitor_start=v0,
            guide_model=request.guide_model,
            visitor_model=request.visitor_model,
            params=request.params,
        )

    def _route_inputs(
        self,
        request: PlanRequest,
        nav: Any,
        goals: list[tuple[float, float]],
        entry_dest: list[int],
        visitor_cells: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """T_Indic and C_Indic of each entry: the request's numbers where it gives them, else
        those of the directions computed from the building, for every spot the visitor may
        stand at ([E, ny * nx] then; [E] when every entry has its numbers)."""
        lms = request.landmarks
        if all(lm.route_duration_s is not None and lm.route_complexity is not None for lm in lms):
            return (
                np.array([float(lm.route_duration_s or 0.0) for lm in lms]),
                np.array([float(lm.route_complexity or 0) for lm in lms]),
            )
        assert visitor_cells is not None
        service = self.directions_service(float(nav.resolution_m))
        needed = binary_dilation(visitor_cells, iterations=1) & nav.free
        name = self._destination_named(request.destination)
        n = nav.shape[0] * nav.shape[1]
        dur = np.empty((len(lms), n))
        comp = np.empty((len(lms), n))
        fields: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # one per goal, not per entry
        for e, lm in enumerate(lms):
            field = None
            if lm.route_duration_s is None or lm.route_complexity is None:
                field = fields.get(entry_dest[e])
                if field is None:
                    field = fields[entry_dest[e]] = service.indic_field(
                        goal_xy=goals[entry_dest[e]],
                        needed=needed,
                        destination=name,
                    )
            if lm.route_duration_s is None:
                assert field is not None
                dur[e] = field[0].ravel()
            else:
                dur[e] = lm.route_duration_s
            if lm.route_complexity is None:
                assert field is not None
                comp[e] = field[1].ravel()
            else:
                comp[e] = lm.route_complexity
        return dur, comp

    def _destination_named(self, point: Point2) -> str | None:
        """The scenario destination at a request's destination point, if any (for words)."""
        for d in self.scenario.spec.destinations:
            if math.dist(d.position, point.as_tuple()) < 1e-6:
                return d.name
        return None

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

    def _score(
        self,
        vis: Any,
        nav: Any,
        name: str,
        eye_height_m: float,
        needed: np.ndarray | None,
        request: PlanRequest,
    ) -> np.ndarray:
        """A landmark's score layer at an eye height: interpolated between the grid's layers
        once and kept, or, outside them, measured with rays on the cells in play."""
        res = float(nav.resolution_m)
        if not vis.covers(eye_height_m):
            assert needed is not None  # problem() computes it for heights off the layers
            X, Y = nav.centers()
            return self._remeasure.layer(
                landmark=self.scenario.landmark(name).index,
                eye_height_m=eye_height_m,
                centres_xy=np.stack([X, Y], axis=-1),
                needed=needed,
                floor_z=float(nav.floor_z),
                resolution_m=res,
                rays=request.params.verification_rays,
            )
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
        """Where the robot and the visitor should stand, and which landmark to point at.

        ``request``: positions in metres in the scenario frame, models and parameters (their
        defaults documented on the models). Returns a PlanResult: ``status`` ``ok`` with both
        poses (yaw in radians), the landmark, what both see, the cost of eq. (1) and its terms;
        or ``no_solution`` with the reason (the constraint that bound). Raises RequestError,
        one line, for a position off the map or an unknown landmark."""
        t0 = time.perf_counter()
        problem = self.problem(request)
        ev = evaluate(problem)
        outcome = run_search(ev, request.params.search)
        result = self._decide(request, ev, outcome)
        result.planning_time_s = time.perf_counter() - t0
        if result.status == "ok":
            log.info(
                "plan: point at %s%s, cost %.2f (%s), guide %s, visitor %s, %d states, "
                "%d candidates rejected by the ray re-measurement, %.3f s",
                result.landmark,
                f" (route {result.route})" if result.route else "",
                result.cost,
                why(result),
                fmt(result.guide),
                fmt(result.visitor),
                result.states_explored,
                result.candidates_rejected,
                result.planning_time_s,
            )
        else:
            log.info("plan: no solution: %s", result.reason)
        return result

    # --- deciding ----------------------------------------------------------------------

    def _measure(
        self, p: Problem, guide_xy: np.ndarray, visitor_xy: np.ndarray, lm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Re-measured (guide, visitor) scores of problem landmarks ``lm`` at these placements."""
        index = np.array([self.scenario.landmark(p.landmark_names[i]).index for i in lm])
        return self._remeasure.pair_scores(
            guide_xy=guide_xy,
            visitor_xy=visitor_xy,
            landmarks=index,
            floor_z=p.floor_z,
            guide=p.guide_model,
            visitor=p.visitor_model,
            head_clearance_m=p.params.head_clearance_m,
            rays=p.params.verification_rays,
        )

    def _visitor_spots_clear(self, p: Problem, xy: np.ndarray) -> np.ndarray:
        vm = p.visitor_model
        return self._remeasure.spots_clear(
            xy=xy,
            radius_m=vm.body_radius_m,
            floor_z=p.floor_z,
            top_m=vm.eye_height_m + p.params.head_clearance_m,
        )

    def _verifier(self, ev: Evaluation, measure: Measure) -> Verifier:
        p = ev.problem
        thr_v = visitor_threshold(p.params, p.visitor_model)

        def verify(states: np.ndarray, entries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            gs, vs = measure(
                p,
                p.cell_xy(ev.guide_cell[states]),
                ev.visitor_xy[states],
                p.entry_landmark[entries],
            )
            ok = (gs >= p.params.v_min_guide) & (vs >= thr_v)
            ok &= self._visitor_spots_clear(p, ev.visitor_xy[states])
            return ok, vs

        return verify

    def _decide(self, request: PlanRequest, ev: Evaluation, outcome: SearchOutcome) -> PlanResult:
        p = ev.problem
        if ev.ring.size == 0:
            return PlanResult(
                status="no_solution",
                reason=(
                    f"the interaction distance {p.params.interaction_distance_m:g} m brings the "
                    f"bodies closer than they may be ({p.params.collision_distance_m:g} m "
                    "collision distance, or the two body radii)"
                ),
                search=outcome.search,
            )
        measure = MeasureOnce(self._measure)
        if request.params.prefer_start:
            kept = self._start_placement(request, p, measure)
            if kept is not None:
                return kept.result(measure=measure, request=request, ev=ev, outcome=outcome)
        choice = choose(
            ev,
            outcome,
            self._verifier(ev, measure),
            max_candidates=request.params.max_verified_candidates,
        )
        if choice.state is None or choice.entry is None:
            reason = ev.reason(remeasured=choice.remeasured)
            if outcome.search != "exhaustive":
                full = exhaustive(ev)
                best = choose(
                    ev,
                    full,
                    self._verifier(ev, measure),
                    max_candidates=request.params.max_verified_candidates,
                )
                if best.state is not None and best.entry is not None:
                    found = cost_of_choice(ev, best)
                    reason = (
                        f"the {outcome.search} search explored {outcome.states_explored} states "
                        f"from the start and found no valid one, but an exhaustive search finds "
                        f"one (cost {found:.2f}): use search 'exhaustive'"
                    )
            return PlanResult(
                status="no_solution",
                reason=reason,
                states_explored=outcome.states_explored,
                candidates_rejected=choice.rejected,
                search=outcome.search,
            )
        state, entry = choice.state, choice.entry
        placement = Placement(
            guide_xy=p.cell_xy(np.array([ev.guide_cell[state]]))[0],
            visitor_xy=ev.visitor_xy[state],
            entry=entry,
            terms=ev.terms(state, entry, visitor_score=choice.visitor_score),
            d_guide_m=float(p.d_guide_m.ravel()[ev.guide_cell[state]]),
            d_visitor_m=float(p.d_visitor_m.ravel()[ev.visitor_cell[state]]),
            rejected=choice.rejected,
        )
        return placement.result(measure=measure, request=request, ev=ev, outcome=outcome)

    def _start_placement(
        self, request: PlanRequest, p: Problem, measure: Measure
    ) -> Placement | None:
        """The current positions, as they are, when they already are a valid placement: every
        constraint checked at the real positions, visibility re-measured with the bodies."""
        pr, gm, vm = p.params, p.guide_model, p.visitor_model
        g = np.array(request.guide.as_tuple())
        v = np.array(request.visitor.as_tuple())
        dist = float(np.hypot(*(v - g)))
        if not interaction_distance_ok(dist, params=pr, guide=gm, visitor=vm):
            return None
        gcell = p.guide_start[0] * p.shape[1] + p.guide_start[1]
        vcell = p.visitor_start[0] * p.shape[1] + p.visitor_start[1]
        d_base = float(p.d_base_m.ravel()[gcell])
        if not (d_base < gm.max_range_m or d_base == 0.0):
            return None
        E = len(p.entry_landmark)
        lm = p.entry_landmark
        gs, vs = measure(p, np.tile(g, (E, 1)), np.tile(v, (E, 1)), lm)
        w = CostWeights.from_models(params=pr, guide=gm, visitor=vm)
        geye = np.tile([g[0], g[1], p.floor_z + gm.eye_height_m], (E, 1))
        veye = np.tile([v[0], v[1], p.floor_z + vm.eye_height_m], (E, 1))
        centers = p.landmark_center[lm]
        d_dest = p.d_destination_m.reshape(len(p.d_destination_m), -1)[p.entry_destination, vcell]
        terms = eq1_cost(
            w=w,
            d_guide_m=np.zeros(E),
            d_visitor_m=np.zeros(E),
            d_destination_m=d_dest,
            d_return_m=np.full(E, d_base),
            route_duration_s=p.route_at(np.arange(E), np.full(E, vcell))[0],
            route_complexity=p.route_at(np.arange(E), np.full(E, vcell))[1],
            visitor_score=vs * vm.acuity,
            guide_eye=geye,
            visitor_eye=veye,
            landmark_center=centers,
        )
        t_task = terms.t_return_s + terms.t_indic_s
        valid = (
            (gs >= pr.v_min_guide)
            & (vs >= visitor_threshold(pr, vm))
            & (elevation_rad(geye, centers) <= gm.max_pointing_elevation_rad)
            & (t_task < pr.t_max_s)
            & np.isfinite(d_dest)
        )
        if pr.side_by_side:
            valid &= (
                np.abs(terms.a2_rad - pr.side_by_side_angle_rad) <= pr.side_by_side_tolerance_rad
            )
        valid &= self._visitor_spots_clear(p, v[None, :])[0]
        if not valid.any():
            log.info("plan: the start is not a valid placement, looking for one")
            return None
        e = int(np.flatnonzero(valid)[np.argmin(terms.cost[valid])])
        one = eq1_cost(
            w=w,
            d_guide_m=np.zeros(1),
            d_visitor_m=np.zeros(1),
            d_destination_m=d_dest[[e]],
            d_return_m=np.full(1, d_base),
            route_duration_s=p.route_at(np.array([e]), np.array([vcell]))[0],
            route_complexity=p.route_at(np.array([e]), np.array([vcell]))[1],
            visitor_score=vs[[e]] * vm.acuity,
            guide_eye=geye[[e]],
            visitor_eye=veye[[e]],
            landmark_center=centers[[e]],
        )
        log.info("plan: the start is already a valid placement, kept (prefer_start)")
        return Placement(
            guide_xy=g, visitor_xy=v, entry=e, terms=one, d_guide_m=0.0, d_visitor_m=0.0, rejected=0
        )
