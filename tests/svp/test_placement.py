"""The placement's small helpers, by hand: which cells a request can use, how the robot faces
the visitor and the landmark, and how a plan is written in the log."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from svp.models import GuideModel, LandmarkRequest, PlannerParams, PlanRequest, Point2, Pose2
from svp.placement import bisector_yaw, cell_index, cells_in_play, fmt


def test_the_robot_faces_halfway_between_the_visitor_and_the_landmark() -> None:
    g = np.array([0.0, 0.0])
    # unequal distances: the bisector of the directions, not of the vectors
    assert bisector_yaw(g, np.array([2.0, 0.0]), np.array([0.0, 1.0])) == pytest.approx(math.pi / 4)
    # seen from elsewhere: the same angle, turned with the scene
    yaw = bisector_yaw(np.array([1.0, 1.0]), np.array([1.0, 4.0]), np.array([-2.0, 1.0]))
    assert yaw == pytest.approx(3 * math.pi / 4)
    # visitor and landmark on opposite sides: the robot faces sideways, both at its edges
    opposite = bisector_yaw(g, np.array([1.0, 0.0]), np.array([-3.0, 0.0]))
    assert math.cos(opposite) == pytest.approx(0.0, abs=1e-9)
    # on top of one of them: it faces the other
    assert bisector_yaw(g, np.array([0.0, 0.0]), np.array([0.0, 2.0])) == pytest.approx(math.pi / 2)
    assert bisector_yaw(g, np.array([0.0, -3.0]), np.array([0.0, 0.0])) == pytest.approx(
        -math.pi / 2
    )


def test_a_point_falls_in_the_cell_whose_centre_is_nearest() -> None:
    """Cell (iy, ix) is centred on origin + (ix, iy) r; points off the grid clip to its edge."""
    p = SimpleNamespace(shape=(3, 4), origin_xy=(10.0, 20.0), resolution_m=0.5)
    at = lambda x, y: cell_index(p, np.array([x, y]))  # noqa: E731
    assert at(10.0, 20.0) == 0
    assert at(10.5, 20.0) == 1 and at(10.0, 20.5) == 4
    assert at(10.74, 20.0) == 1 and at(10.76, 20.0) == 2  # the boundary is halfway
    assert at(11.5, 21.0) == 2 * 4 + 3  # the last cell
    assert at(99.0, 99.0) == 2 * 4 + 3 and at(-99.0, -99.0) == 0  # clipped, not wrapped


def test_the_visitor_may_stand_anywhere_within_the_ring_of_a_guide_cell() -> None:
    """One guide cell in an open 0.1 m grid; D_I 1 m, 50 % tolerance: the visitor's cells are
    those within 1.5 m of it, counted here cell by cell."""
    free = np.ones((41, 41), dtype=bool)
    d = np.zeros_like(free, dtype=float)
    d_base = np.full(free.shape, np.inf)
    d_base[20, 20] = 0.0  # only the centre is within the robot's range of its base
    nav = SimpleNamespace(free=free, resolution_m=0.1)
    request = PlanRequest(
        guide=Point2(x=0.0, y=0.0),
        visitor=Point2(x=0.0, y=0.0),
        destination=Point2(x=1.0, y=1.0),
        landmarks=[LandmarkRequest(name="l")],
        guide_model=GuideModel(max_range_m=1.0),
        params=PlannerParams(interaction_distance_m=1.0, interaction_tolerance=0.5),
    )
    cells = cells_in_play(request, nav, d_guide=d, d_base=d_base, d_visitor=d)
    assert np.flatnonzero(cells["guide"]).tolist() == [20 * 41 + 20]
    iy, ix = np.mgrid[0:41, 0:41]
    within = np.hypot(iy - 20, ix - 20) * 0.1 <= 1.5 + 1e-9
    assert np.array_equal(cells["visitor"], within)
    assert cells["visitor"][20, 35] and not cells["visitor"][20, 36]  # 1.5 m in, 1.6 m out


def test_a_robot_that_may_not_move_can_still_stand_where_it_is() -> None:
    """max_range_m 0: no path is shorter than 0, yet its base cell itself is in play."""
    free = np.ones((5, 5), dtype=bool)
    d_base = np.hypot(*np.mgrid[-2:3, -2:3]) * 0.4
    nav = SimpleNamespace(free=free, resolution_m=0.4)
    request = PlanRequest(
        guide=Point2(x=0.0, y=0.0),
        visitor=Point2(x=0.0, y=0.0),
        destination=Point2(x=1.0, y=1.0),
        landmarks=[LandmarkRequest(name="l")],
        guide_model=GuideModel(max_range_m=0.0),
    )
    zero = np.zeros_like(d_base)
    cells = cells_in_play(request, nav, d_guide=zero, d_base=d_base, d_visitor=zero)
    assert np.flatnonzero(cells["guide"]).tolist() == [2 * 5 + 2]


def test_a_plan_in_the_log_reads_as_coordinates() -> None:
    assert fmt(None) == "-"
    assert fmt(Pose2(x=1.234, y=-5.0, yaw=1.0)) == "(1.23, -5.00)"


def test_every_landmark_that_could_pass_is_re_measured_for_the_visible_list() -> None:
    """The grid scores a landmark at cell centres; the spots are not centres, so one the grid
    shows at 60 % of the threshold can pass when measured there, and is measured: the visible
    list names it. One at 40 % is not cast again (bodies only hide; a spot within the cell
    does not see more than twice what the centre does)."""
    from svp.placement import Placement
    from svp.search import evaluate, exhaustive
    from tests.svp.planner_scenes import make_problem

    params = PlannerParams(resolution_m=0.4, v_min_guide=0.5, v_min_visitor=0.5)
    free = np.ones((10, 10), dtype=bool)
    # lm1 at 60 % for both; lm2 at 40 % for the visitor only, lm3 for the guide only
    by_guide = np.stack([np.full((10, 10), v) for v in (2.0, 0.3, 2.0, 0.2)])
    by_visitor = np.stack([np.full((10, 10), v) for v in (2.0, 0.3, 0.2, 2.0)])
    p = make_problem(
        free=free,
        guide_score=by_guide,
        visitor_score=by_visitor,
        landmark_center=np.array([[2, 2, 2], [0, 2, 2], [2, 0, 2], [0, 0, 2]], dtype=float),
        guide_start=(5, 5),
        visitor_start=(5, 7),
        destination=(9, 9),
        params=params,
    )
    ev = evaluate(p)
    best = exhaustive(ev)
    assert best.state is not None and best.entry == 0
    measured: list[int] = []

    def measure(
        problem: object, g: np.ndarray, v: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        measured.extend(int(i) for i in idx)
        seen = np.array([2.0, 1.0, 1.0, 1.0])[idx]  # what the spots really see: all, well
        return seen, seen

    placement = Placement(
        guide_xy=p.cell_xy(np.array([ev.guide_cell[best.state]]))[0],
        visitor_xy=ev.visitor_xy[best.state],
        entry=0,
        terms=ev.terms(best.state, 0),
        d_guide_m=0.0,
        d_visitor_m=0.0,
        rejected=0,
    )
    request = PlanRequest(
        guide=Point2(x=2.0, y=2.0),
        visitor=Point2(x=2.8, y=2.0),
        destination=Point2(x=3.6, y=3.6),
        landmarks=[LandmarkRequest(name=n) for n in p.landmark_names],
        params=params,
    )
    result = placement.result(measure=measure, request=request, ev=ev, outcome=best)
    assert sorted(measured) == [0, 1]
    assert result.visible_landmarks == ["lm0", "lm1"]


def test_each_spot_and_landmark_is_measured_once_per_plan() -> None:
    """The chosen candidate's landmark, already re-measured, is not cast again for the result:
    a second call measures only the rows it has not seen, and answers every row as the
    measurement did."""
    from svp.placement import MeasureOnce

    asked: list[list[tuple[float, float, int]]] = []

    def measure(
        p: object, g: np.ndarray, v: np.ndarray, lm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        asked.append([(float(a[0]), float(b[0]), int(k)) for a, b, k in zip(g, v, lm, strict=True)])
        return g[:, 0] * 10 + lm, v[:, 1] * 10 + lm  # any function of the row will do

    once = MeasureOnce(measure)
    g = np.array([[1.0, 2.0], [3.0, 4.0]])
    v = np.array([[1.5, 2.5], [3.5, 4.5]])
    gs, vs = once(None, g, v, np.array([0, 1]))  # type: ignore[arg-type]
    assert gs.tolist() == [10.0, 31.0] and vs.tolist() == [25.0, 46.0]
    # the result: the first placement again, with landmarks 0 (known), 2 and 3
    gs, vs = once(None, np.tile(g[0], (3, 1)), np.tile(v[0], (3, 1)), np.array([0, 2, 3]))  # type: ignore[arg-type]
    assert gs.tolist() == [10.0, 12.0, 13.0] and vs.tolist() == [25.0, 27.0, 28.0]
    assert asked == [[(1.0, 1.5, 0), (3.0, 3.5, 1)], [(1.0, 1.5, 2), (1.0, 1.5, 3)]]
