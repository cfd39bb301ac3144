"""What the planner does with a chosen state: the placement it reports, and the request-level
helpers the planner applies before searching (thresholds, cells in play, exit points); the
:class:`~svp.planner.Planner` itself is in :mod:`svp.planner`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.ndimage import binary_dilation

from svp.cache import MIN_SCORE
from svp.constraints import visitor_threshold
from svp.cost import CostTerms
from svp.errors import RequestError
from svp.models import PlanRequest, PlanResult, Point2, Pose2
from svp.search import Choice, Evaluation, Problem, SearchOutcome

#: Re-measures (guide, visitor) scores of problem landmarks at placements (the planner's ray
#: caster with both bodies): problem, guide xy (N, 2), visitor xy (N, 2), landmark indices (N,).
Measure = Callable[[Problem, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


class MeasureOnce:
    """A :data:`Measure` that casts each (guide spot, visitor spot, landmark) once per plan:
    the chosen placement's landmark, re-measured when it was a candidate, is not cast again
    for the result's list of what both see."""

    def __init__(self, measure: Measure) -> None:
        self._measure = measure
        self._known: dict[tuple[bytes, bytes, int], tuple[float, float]] = {}

    def __call__(
        self, p: Problem, guide_xy: np.ndarray, visitor_xy: np.ndarray, lm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        g = np.asarray(guide_xy, dtype=float).reshape(-1, 2)
        v = np.asarray(visitor_xy, dtype=float).reshape(-1, 2)
        lm = np.asarray(lm, dtype=np.int64).reshape(-1)
        keys = [(g[i].tobytes(), v[i].tobytes(), int(lm[i])) for i in range(len(lm))]
        todo = [i for i, key in enumerate(keys) if key not in self._known]
        if todo:
            gs, vs = self._measure(p, g[todo], v[todo], lm[todo])
            for j, i in enumerate(todo):
                self._known[keys[i]] = (float(gs[j]), float(vs[j]))
        both = np.array([self._known[key] for key in keys], dtype=float).reshape(-1, 2)
        return both[:, 0], both[:, 1]


log = logging.getLogger("svp.planner")


@dataclass(frozen=True, kw_only=True)
class Placement:
    """A chosen placement, on cell centres or (start kept) at the real positions."""

    guide_xy: np.ndarray
    visitor_xy: np.ndarray
    entry: int
    terms: CostTerms
    d_guide_m: float
    d_visitor_m: float
    rejected: int

    def result(
        self, *, measure: Measure, request: PlanRequest, ev: Evaluation, outcome: SearchOutcome
    ) -> PlanResult:
        p = ev.problem
        g_xy, v_xy = self.guide_xy, self.visitor_xy
        lm = int(p.entry_landmark[self.entry])
        center = p.landmark_center[lm]
        yaw_v = math.atan2(center[1] - v_xy[1], center[0] - v_xy[0])
        yaw_g = bisector_yaw(g_xy, v_xy, center[:2])
        # every requested landmark, re-measured here with the bodies: what both really see.
        # Landmarks the grid shows at under half the thresholds from both spots' cells cannot
        # pass once bodies are added (they only hide), and are not cast again.
        L = len(p.landmark_names)
        thr_v = visitor_threshold(p.params, p.visitor_model)
        gcell, vcell = cell_index(p, g_xy), cell_index(p, v_xy)
        flat_g = p.guide_score.reshape(L, -1)[:, gcell]
        flat_v = p.visitor_score.reshape(L, -1)[:, vcell]
        maybe = (flat_g >= 0.5 * p.params.v_min_guide) & (flat_v >= 0.5 * thr_v)
        maybe[lm] = True
        gs, vs = np.zeros(L), np.zeros(L)
        idx = np.flatnonzero(maybe)
        n = len(idx)
        gs[idx], vs[idx] = measure(p, np.tile(g_xy, (n, 1)), np.tile(v_xy, (n, 1)), idx)
        seen = (gs >= p.params.v_min_guide) & (vs >= thr_v)
        request_names = list(dict.fromkeys(lm_.name for lm_ in request.landmarks))
        visible = [n for n in request_names if seen[p.landmark_names.index(n)]]
        cost_terms = self.terms.at(0)
        cost_terms["d_guide_m"] = self.d_guide_m
        cost_terms["d_visitor_m"] = self.d_visitor_m
        cost_terms["guide_score"] = float(gs[lm])
        cost_terms["visitor_score"] = float(vs[lm])
        return PlanResult(
            status="ok",
            guide=Pose2(x=round(float(g_xy[0]), 9), y=round(float(g_xy[1]), 9), yaw=yaw_g),
            visitor=Pose2(x=round(float(v_xy[0]), 9), y=round(float(v_xy[1]), 9), yaw=yaw_v),
            landmark=p.landmark_names[lm],
            route=request.landmarks[self.entry].route,
            visible_landmarks=visible,
            cost=float(self.terms.cost[0]),
            cost_terms=cost_terms,
            # guiding (§II): the visitor is asked to walk with the robot (the authors: 0.4 m
            # or more); the robot alone taking a step beside the visitor is not guiding
            guiding=bool(self.d_visitor_m >= p.params.guiding_threshold_m),
            states_explored=outcome.states_explored,
            candidates_rejected=self.rejected,
            search=outcome.search,
        )


def cell_index(p: Problem, xy: np.ndarray) -> int:
    """Flat index of the grid cell holding a point (clipped to the grid)."""
    ny, nx = p.shape
    ix = int(np.clip(np.floor((xy[0] - p.origin_xy[0]) / p.resolution_m + 0.5), 0, nx - 1))
    iy = int(np.clip(np.floor((xy[1] - p.origin_xy[1]) / p.resolution_m + 0.5), 0, ny - 1))
    return iy * nx + ix


def cost_of_choice(ev: Evaluation, choice: Choice) -> float:
    assert choice.state is not None and choice.entry is not None
    return float(ev.terms(choice.state, choice.entry, visitor_score=choice.visitor_score).cost[0])


def check_thresholds(request: PlanRequest) -> None:
    """Thresholds below the grid's floor would read "not visible" where a landmark is faintly
    visible (cells beyond a landmark's reach of MIN_SCORE hold 0): refuse them."""
    pr = request.params
    for name, value in (
        ("params.v_min_guide", pr.v_min_guide),
        (
            "visitor threshold params.v_min_visitor / visitor_model.acuity",
            visitor_threshold(pr, request.visitor_model),
        ),
    ):
        if value < MIN_SCORE:
            raise RequestError(
                f"{name} is {value:.3g}, below {MIN_SCORE:g}, the lowest visibility score the "
                "grids measure (beyond a landmark's reach they hold 0)"
            )


def cells_in_play(
    request: PlanRequest,
    nav: Any,
    *,
    d_guide: np.ndarray,
    d_base: np.ndarray,
    d_visitor: np.ndarray,
) -> dict[str, np.ndarray]:
    """The cells a request can place each agent on: the guide within range of its base, the
    visitor on the interaction ring around those (what an off-layer eye height must measure)."""
    pr = request.params
    max_range = request.guide_model.max_range_m
    guide = (
        nav.free
        & np.isfinite(d_guide)
        & np.isfinite(d_base)
        & ((d_base < max_range) | (d_base == 0))
    )
    reach = pr.interaction_distance_m * (1.0 + pr.interaction_tolerance)
    n = int(math.ceil(reach / float(nav.resolution_m)))
    dy, dx = np.mgrid[-n : n + 1, -n : n + 1]
    disk = np.hypot(dy, dx) * float(nav.resolution_m) <= reach + 1e-9
    visitor = binary_dilation(guide, structure=disk) & nav.free & np.isfinite(d_visitor)
    return {"guide": np.asarray(guide), "visitor": np.asarray(visitor)}


def snap(nav: Any, p: Point2, who: str) -> tuple[int, int]:
    try:
        cell = nav.nearest_free(p.x, p.y)
    except RequestError as exc:
        raise RequestError(f"{who} position: {exc}") from None
    return (int(cell[0]), int(cell[1]))


def exit_point(nav: Any, x: float, y: float, d_visitor: np.ndarray) -> tuple[float, float]:
    """Where the visitor leaves the grid on the way to (x, y) (§V-A): the point itself on a free
    cell the visitor can reach, else the centre of the reachable free cell nearest it (off the
    map, in an obstacle, or on a free island no path reaches: NavGrid.exit_point's rule, reusing
    the visitor's path lengths instead of running Dijkstra again)."""
    cell = nav.cell_of(x, y)
    if cell is not None and nav.free[cell] and math.isfinite(float(d_visitor[cell])):
        return (float(x), float(y))
    X, Y = nav.centers()
    # distances scaled by the point's magnitude (the same order): a point 1e308 m off the map
    # still has a nearest cell, where squares would overflow to inf
    scale = max(1.0, abs(float(x)), abs(float(y)))
    d2 = np.where(np.isfinite(d_visitor), np.hypot((X - x) / scale, (Y - y) / scale), np.inf)
    best = int(np.argmin(d2))
    if not math.isfinite(float(d2.flat[best])):
        raise RequestError(f"destination ({x:.2f}, {y:.2f}): no free cell is reachable")
    iy, ix = divmod(best, nav.shape[1])
    cx, cy = nav.center_of(iy, ix)
    log.info(
        "destination (%.2f, %.2f) is not on floor the visitor can reach: the visitor leaves "
        "the map at (%.2f, %.2f)",
        x,
        y,
        cx,
        cy,
    )
    return (float(cx), float(cy))


def fmt(pose: Pose2 | None) -> str:
    return "-" if pose is None else f"({pose.x:.2f}, {pose.y:.2f})"


def why(result: PlanResult) -> str:
    t = result.cost_terms
    return (
        f"guiding {t.get('t_guide_s', 0.0):.1f} s, directions {t.get('t_indic_s', 0.0):.1f} s, "
        f"then {t.get('t_destination_s', 0.0):.1f} s to go, visibility deficit "
        f"{t.get('visibility_deficit', 0.0):.2f}, angle factor {t.get('angle_factor', 0.0):.2f}"
    )


def bisector_yaw(guide: np.ndarray, visitor: np.ndarray, landmark: np.ndarray) -> float:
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
