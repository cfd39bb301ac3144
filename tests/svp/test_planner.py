"""The planner on small scenes built in code, with assertions on its choices; a property test
re-checks every ``ok`` answer from the mesh (SceneRaycaster and plain geometry, not the grid)."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from svp.errors import RequestError
from svp.models import (
    VISIBILITY_UNIT_SR,
    GuideModel,
    LandmarkRequest,
    PlannerParams,
    PlanRequest,
    PlanResult,
    Point2,
    VisitorModel,
)
from svp.planner import Planner
from svp.raycast import NOTHING, OTHER_GEOMETRY, SceneRaycaster
from tests.svp.scenes import box, caster_with_bodies, floor_box, make_scene, sign


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("grid_cache")


@pytest.fixture(scope="module")
def wall_planner(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Planner:
    """12 x 8 m; a wall at x = 6 from y = 0 to 6 hides sign B (x = 11.5) from the west half.

    A second sign, A, hangs on the west side: seen from the start but its route is long.
    """
    root = make_scene(
        tmp_path_factory.mktemp("wall"),
        boxes=[
            floor_box(0, 0, 12, 8),
            box("Wall", (5.95, 0, 0), (6.05, 6.0, 2.5)),
            sign("SignB", center=(11.5, 2.0, 2.0), size=(0.05, 1.2, 0.8)),
            sign("SignA", center=(0.5, 4.0, 2.0), size=(0.05, 1.2, 0.8)),
        ],
        landmarks={"sign_b": ["SignB"], "sign_a": ["SignA"]},
        destinations=[
            {
                "name": "shop_b",
                "position": [11.5, 1.0],
                "routes": [{"landmark": "sign_b", "route_duration_s": 5.0, "route_complexity": 1}],
            }
        ],
    )
    return Planner.from_scenario(root, cache_dir=cache_dir, workers=1)


@pytest.fixture(scope="module")
def window_planner(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Planner:
    """A wall at x = 6 with a window (sill 1.2 m, top 2.0 m) over a low counter in the east
    room; the door at the north end opens on a corridor, so the counter is seen from the west
    room only through the window, over the sill."""
    root = make_scene(
        tmp_path_factory.mktemp("window"),
        boxes=[
            floor_box(0, 0, 12, 8),
            box("WallLow", (5.95, 0, 0), (6.05, 6.4, 1.2)),
            box("WallTop", (5.95, 0, 2.0), (6.05, 6.4, 2.6)),
            box("WallS", (5.95, 0, 1.2), (6.05, 2.0, 2.0)),
            box("WallN", (5.95, 6.0, 1.2), (6.05, 6.4, 2.0)),
            box("Partition", (6.05, 5.9, 0), (10.0, 6.0, 2.6)),
            box("Counter", (8.0, 2.5, 0.0), (8.3, 5.5, 1.1)),
        ],
        landmarks={"counter": ["Counter"]},
        eye_heights_m=(1.0, 1.25, 1.6),
        destinations=[
            {
                "name": "desk",
                "position": [9.0, 4.0],
                "routes": [{"landmark": "counter", "route_duration_s": 4.0}],
            }
        ],
    )
    return Planner.from_scenario(root, cache_dir=cache_dir, workers=1)


@pytest.fixture(scope="module")
def pillar_planner(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Planner:
    """A pillar between the start and sign C: its shadow hides the sign from y = 3.2..4.4."""
    root = make_scene(
        tmp_path_factory.mktemp("pillar"),
        boxes=[
            floor_box(0, 0, 12, 8),
            box("Pillar", (5.4, 3.4, 0), (6.6, 4.6, 3.0)),
            sign("SignC", center=(10.5, 4.0, 2.0), size=(0.05, 2.0, 1.2)),
        ],
        landmarks={"sign_c": ["SignC"]},
        destinations=[
            {
                "name": "c",
                "position": [11.0, 4.0],
                "routes": [{"landmark": "sign_c", "route_duration_s": 4.0}],
            }
        ],
    )
    return Planner.from_scenario(root, cache_dir=cache_dir, workers=1)


def _ok(result: PlanResult) -> tuple[tuple[float, float], tuple[float, float]]:
    assert result.status == "ok", result.reason
    assert result.guide is not None and result.visitor is not None
    return (result.guide.x, result.guide.y), (result.visitor.x, result.visitor.y)


# --- the planner's choices ------------------------------------------------------------------


def test_a_wall_hiding_the_sign_makes_the_robot_guide_around_it(wall_planner: Planner) -> None:
    req = wall_planner.request_for(
        "shop_b", guide_xy=(3.0, 2.0), visitor_xy=(3.5, 2.6), guide_model=GuideModel(max_range_m=10)
    )
    result = wall_planner.plan(req)
    guide, visitor = _ok(result)
    assert result.landmark == "sign_b"
    assert guide[0] > 6.05 and visitor[0] > 6.05  # both went past the wall
    assert result.guiding
    assert result.cost_terms["guiding_penalty_s"] == pytest.approx(10.0)
    assert "sign_b" in result.visible_landmarks
    # the visitor faces the sign
    yaw_to_sign = math.atan2(2.0 - visitor[1], 11.5 - visitor[0])
    assert result.visitor is not None
    assert math.isclose(result.visitor.yaw, yaw_to_sign, abs_tol=1e-6)


def test_too_short_a_range_explains_what_ruled_it_out(wall_planner: Planner) -> None:
    req = wall_planner.request_for(
        "shop_b", guide_xy=(3.0, 2.0), visitor_xy=(3.5, 2.6), guide_model=GuideModel(max_range_m=3)
    )
    result = wall_planner.plan(req)
    assert result.status == "no_solution"
    assert result.guide is None and result.landmark is None
    assert result.reason is not None
    assert "within range 3 m" in result.reason
    assert "guide visibility" in result.reason
    assert "for sign_b" in result.reason


def test_a_window_sill_hides_the_counter_from_a_child(window_planner: Planner) -> None:
    gm = GuideModel(max_range_m=14, eye_height_m=1.25)
    adult = window_planner.plan(
        window_planner.request_for("desk", guide_xy=(3, 4), visitor_xy=(3, 4.8), guide_model=gm)
    )
    child = window_planner.plan(
        window_planner.request_for(
            "desk",
            guide_xy=(3, 4),
            visitor_xy=(3, 4.8),
            guide_model=gm,
            visitor_model=VisitorModel(eye_height_m=1.0),
        )
    )
    _, adult_v = _ok(adult)
    child_g, child_v = _ok(child)
    assert adult_v[0] < 5.95  # the adult looks through the window from the west room
    assert child_v[0] > 6.05 and child_g[0] > 6.05  # the child is taken into the east room
    assert child.guiding
    assert child.cost is not None and adult.cost is not None and child.cost > adult.cost


def test_a_step_sideways_out_of_the_pillars_shadow(pillar_planner: Planner) -> None:
    req = pillar_planner.request_for("c", guide_xy=(4.4, 4.8), visitor_xy=(4.4, 4.0))
    result = pillar_planner.plan(req)
    _, visitor = _ok(result)
    assert result.landmark == "sign_c"
    assert not 3.2 <= visitor[1] <= 4.4  # out of the shadow
    # a step or two, not a walk round the pillar (C_Indic counts the steps said from there)
    assert result.cost_terms["d_visitor_m"] <= 2.0


def test_a_valid_start_is_kept_only_when_asked_and_at_the_real_positions(
    wall_planner: Planner,
) -> None:
    """The visitor at (9, 3) faces sign B (11.5, 2); the robot 0.75 m away at 80 deg to the
    visitor's left of that line (side by side). With prefer_start the plan keeps both exactly
    where they stand (not at the cell centres); by default eq. (1) decides and may move them."""
    visitor = (9.0, 3.0)
    to_sign = math.atan2(2.0 - 3.0, 11.5 - 9.0)
    guide = (
        9.0 + 0.75 * math.cos(to_sign + math.radians(80)),
        3.0 + 0.75 * math.sin(to_sign + math.radians(80)),
    )
    keep = wall_planner.request_for(
        "shop_b", guide_xy=guide, visitor_xy=visitor, params=PlannerParams(prefer_start=True)
    )
    kept = wall_planner.plan(keep)
    g, v = _ok(kept)
    assert g == pytest.approx(guide, abs=1e-9) and v == pytest.approx(visitor, abs=1e-9)
    assert not kept.guiding
    assert kept.cost_terms["t_guide_s"] == 0.0
    assert kept.cost_terms["visitor_score"] >= 0.5
    # by default eq. (1) decides, on the grid: the robot takes a cell centre nearby
    free = wall_planner.plan(keep.model_copy(update={"params": PlannerParams()}))
    g_free, _ = _ok(free)
    nav = wall_planner.grids().navgrid
    assert g_free == pytest.approx(nav.center_of(*nav.nearest_free(*g_free)))
    assert g_free != pytest.approx(guide, abs=1e-6)
    # a start facing away from the side-by-side window is not kept, even when asked
    facing = wall_planner.request_for(
        "shop_b",
        guide_xy=(9.0 + 0.75 * math.cos(to_sign), 3.0 + 0.75 * math.sin(to_sign)),
        visitor_xy=visitor,
        params=PlannerParams(prefer_start=True),
    )
    moved = wall_planner.plan(facing)
    g2, _ = _ok(moved)
    assert g2 != pytest.approx((9.0 + 0.75 * math.cos(to_sign), 3.0 + 0.75 * math.sin(to_sign)))


def test_the_cheapest_route_wins(wall_planner: Planner) -> None:
    """Two routes to the same shop (§V-E): via sign A (seen from here) or via sign B (behind
    the wall, with its own exit). The planner takes the cheaper and says which. (The start is
    a valid placement for sign A, so prefer_start is off to compare costs alone.)"""

    def plan(duration_a_s: float) -> PlanResult:
        req = PlanRequest(
            guide=Point2(x=3.0, y=2.0),
            visitor=Point2(x=3.5, y=2.6),
            destination=Point2(x=11.5, y=1.0),
            landmarks=[
                LandmarkRequest(name="sign_a", route="west", route_duration_s=duration_a_s),
                LandmarkRequest(
                    name="sign_b",
                    route="east",
                    route_duration_s=5.0,
                    destination=Point2(x=11.0, y=7.0),
                ),
            ],
            guide_model=GuideModel(max_range_m=10),
            params=PlannerParams(prefer_start=False),
        )
        return wall_planner.plan(req)

    quick_west = plan(3.0)
    slow_west = plan(50.0)
    _ok(quick_west)
    _ok(slow_west)
    assert (quick_west.landmark, quick_west.route) == ("sign_a", "west")
    assert (slow_west.landmark, slow_west.route) == ("sign_b", "east")


def test_searches_agree_here_and_report_themselves(wall_planner: Planner) -> None:
    base = wall_planner.request_for(
        "shop_b", guide_xy=(3.0, 2.0), visitor_xy=(3.5, 2.6), guide_model=GuideModel(max_range_m=10)
    )
    costs: dict[str, float] = {}
    for search in ("exhaustive", "propagation", "propagation_restart"):
        req = base.model_copy(update={"params": PlannerParams(search=search)})
        result = wall_planner.plan(req)
        _ok(result)
        assert result.search == search
        assert result.states_explored > 0 and result.cost is not None
        costs[search] = result.cost
    assert costs["propagation"] == pytest.approx(costs["exhaustive"])
    assert costs["propagation_restart"] == pytest.approx(costs["exhaustive"])


def test_plans_from_two_threads_agree(wall_planner: Planner) -> None:
    req = wall_planner.request_for("shop_b", guide_xy=(3.0, 2.0), visitor_xy=(3.5, 2.6))
    fresh = Planner(wall_planner.scenario, cache_dir=wall_planner.cache_dir, workers=1)
    results: list[PlanResult] = []
    threads = [threading.Thread(target=lambda: results.append(fresh.plan(req))) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2
    a, b = (r.model_dump(exclude={"planning_time_s"}) for r in results)
    assert a == b


# --- bad input ------------------------------------------------------------------------------


def test_unknown_landmark_is_named(wall_planner: Planner) -> None:
    req = PlanRequest(
        guide=Point2(x=3, y=2),
        visitor=Point2(x=3.5, y=2.6),
        destination=Point2(x=11, y=1),
        landmarks=[LandmarkRequest(name="no_such_sign")],
    )
    with pytest.raises(RequestError, match="unknown landmark 'no_such_sign'") as info:
        wall_planner.plan(req)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("guide", "visitor", "match"),
    [
        ((40.0, 2.0), (3.5, 2.6), "guide position.*off the map"),
        ((3.0, 2.0), (3.5, -30.0), "visitor position.*off the map"),
    ],
)
def test_positions_off_the_map_are_refused(
    wall_planner: Planner, guide: tuple[float, float], visitor: tuple[float, float], match: str
) -> None:
    with pytest.raises(RequestError, match=match):
        wall_planner.plan(wall_planner.request_for("shop_b", guide_xy=guide, visitor_xy=visitor))


def test_unknown_destination_is_named(wall_planner: Planner) -> None:
    with pytest.raises(RequestError, match="unknown destination 'nowhere'"):
        wall_planner.request_for("nowhere", guide_xy=(3, 2), visitor_xy=(3.5, 2.6))


# --- every ok answer meets every constraint, re-checked from the mesh ------------------------


def _check_plan(
    wall_planner: Planner,
    gx: float,
    gy: float,
    g_east: bool,
    vx: float,
    vy: float,
    v_east: bool,
    max_range_m: float,
    eye_height_m: float,
    acuity: float,
    search: str,
    with_sign_a: bool,
) -> str:
    """Plan one request and, when it is ok, re-check every constraint from the mesh."""
    # either side of the wall (x = 6), never on it: positions in walls are bad-input tests
    gx, vx = gx + 6.1 * g_east, vx + 6.1 * v_east
    guide_m = GuideModel(max_range_m=max_range_m)
    visitor_m = VisitorModel(eye_height_m=eye_height_m, acuity=acuity)
    params = PlannerParams(search=search)
    req = wall_planner.request_for(
        "shop_b",
        guide_xy=(gx, gy),
        visitor_xy=(vx, vy),
        guide_model=guide_m,
        visitor_model=visitor_m,
        params=params,
    )
    if with_sign_a:
        extra = LandmarkRequest(name="sign_a", route_duration_s=9)
        req = req.model_copy(update={"landmarks": [*req.landmarks, extra]})
    result = wall_planner.plan(req)
    if result.status != "ok":
        assert result.reason
        return result.status
    scenario = wall_planner.scenario
    res = scenario.spec.grid.resolution_m
    assert result.guide is not None and result.visitor is not None and result.landmark
    g = np.array([result.guide.x, result.guide.y, scenario.floor_z + guide_m.eye_height_m])
    v = np.array([result.visitor.x, result.visitor.y, scenario.floor_z + eye_height_m])
    lm = scenario.landmark(result.landmark)
    c = lm.center
    caster = SceneRaycaster(scenario)
    # visibility, from the mesh (tolerance: eye-height interpolation and ray sampling)
    seen_g = caster.landmark_solid_angle(g, lm.index) / VISIBILITY_UNIT_SR
    seen_v = caster.landmark_solid_angle(v, lm.index) / VISIBILITY_UNIT_SR
    assert seen_g >= 0.97 * params.v_min_guide
    assert seen_v >= 0.97 * params.v_min_visitor / acuity
    # interaction distance, bodies apart
    d_gv = math.dist(g[:2], v[:2])
    assert (d_gv - params.interaction_distance_m) ** 2 < (
        params.interaction_distance_m * params.interaction_tolerance
    ) ** 2
    assert d_gv >= params.collision_distance_m
    # range: a path is never shorter than the straight line (start snapped by < one cell)
    assert math.dist(g[:2], (gx, gy)) < max_range_m + res
    # time
    t = result.cost_terms
    assert t["t_guide_s"] + t["t_return_s"] + t["t_indic_s"] < params.t_max_s
    assert t["t_guide_s"] >= (math.dist(g[:2], (gx, gy)) - res) / guide_m.speed_mps
    # neither body hides too much of the landmark from the other: re-measured with each body
    # added to the mesh as a 64-sided cylinder (independent of the planner's analytic bodies)
    top_g = guide_m.eye_height_m + params.head_clearance_m
    top_v = eye_height_m + params.head_clearance_m
    with_guide = caster_with_bodies(scenario, [(g[0], g[1], guide_m.body_radius_m, top_g)])
    with_visitor = caster_with_bodies(scenario, [(v[0], v[1], visitor_m.body_radius_m, top_v)])
    seen_v_bodies = with_guide.landmark_solid_angle(v, lm.index) / VISIBILITY_UNIT_SR
    seen_g_bodies = with_visitor.landmark_solid_angle(g, lm.index) / VISIBILITY_UNIT_SR
    assert seen_v_bodies >= 0.97 * params.v_min_visitor / acuity
    assert seen_g_bodies >= 0.97 * params.v_min_guide
    assert t["visitor_score"] == pytest.approx(seen_v_bodies, rel=0.05, abs=0.02)
    # side by side: the angle at the visitor between the robot's eyes and the landmark
    a2 = math.acos(np.dot(g - v, c - v) / (np.linalg.norm(g - v) * np.linalg.norm(c - v)))
    assert abs(a2 - params.side_by_side_angle_rad) <= params.side_by_side_tolerance_rad + 1e-9
    # the visitor faces the landmark; the robot faces between the visitor and the landmark
    assert result.visitor.yaw == pytest.approx(math.atan2(c[1] - v[1], c[0] - v[0]))
    for target in (v, c):
        to = math.atan2(target[1] - g[1], target[0] - g[0])
        assert math.cos(to - result.guide.yaw) > 0.0  # within 90 degrees of its heading
    # the arm can point at it
    elev = math.atan2(c[2] - g[2], math.dist(c[:2], g[:2]))
    assert elev <= guide_m.max_pointing_elevation_rad
    # both stand on the floor with nothing above them (this scene has no ceiling)
    for p in (g, v):
        up = caster.first_hit_group(
            np.array([[p[0], p[1], 0.02]], dtype=np.float32), np.array([[0.0, 0.0, 1.0]])
        )
        down = caster.first_hit_group(
            np.array([[p[0], p[1], 0.5]], dtype=np.float32), np.array([[0.0, 0.0, -1.0]])
        )
        assert int(up[0]) == NOTHING and int(down[0]) == OTHER_GEOMETRY
    assert result.landmark in result.visible_landmarks
    # every landmark said to be seen is seen by both, past the other's body (mesh cylinders)
    for name in result.visible_landmarks:
        index = scenario.landmark(name).index
        both_v = with_guide.landmark_solid_angle(v, index) / VISIBILITY_UNIT_SR
        both_g = with_visitor.landmark_solid_angle(g, index) / VISIBILITY_UNIT_SR
        assert both_v >= 0.97 * params.v_min_visitor / acuity, name
        assert both_g >= 0.97 * params.v_min_guide, name
    return result.status


def test_every_ok_plan_meets_every_constraint(wall_planner: Planner) -> None:
    """The property over 120 requests; most of them must be ok, or it would check nothing."""
    statuses: list[str] = []

    @settings(
        max_examples=120,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
        derandomize=True,
    )
    @given(
        gx=st.floats(0.5, 5.4),
        gy=st.floats(0.5, 7.5),
        g_east=st.booleans(),
        vx=st.floats(0.5, 5.4),
        vy=st.floats(0.5, 7.5),
        v_east=st.booleans(),
        max_range_m=st.floats(1.0, 12.0),
        eye_height_m=st.sampled_from([1.1, 1.5, 1.9]),
        acuity=st.floats(0.7, 1.5),
        search=st.sampled_from(["exhaustive", "propagation", "propagation_restart"]),
        with_sign_a=st.booleans(),
    )
    def check(
        gx: float,
        gy: float,
        g_east: bool,
        vx: float,
        vy: float,
        v_east: bool,
        max_range_m: float,
        eye_height_m: float,
        acuity: float,
        search: str,
        with_sign_a: bool,
    ) -> None:
        statuses.append(
            _check_plan(
                wall_planner,
                gx,
                gy,
                g_east,
                vx,
                vy,
                v_east,
                max_range_m,
                eye_height_m,
                acuity,
                search,
                with_sign_a,
            )
        )

    check()
    assert len(statuses) >= 120
    assert statuses.count("ok") >= 40, statuses


def test_a_destination_the_visitor_cannot_reach_is_where_the_visitor_leaves_the_map() -> None:
    from svp.navgrid import NavGrid
    from svp.placement import exit_point as _exit_point

    free = np.zeros((10, 20), dtype=bool)
    free[1:9, 1:9] = True  # the visitor's room
    free[1:9, 11:19] = True  # a closed room
    nav = NavGrid(origin_xy=(0.0, 0.0), resolution_m=0.5, free=free, floor_z=0.0)
    d_visitor = nav.distances_from(2.0, 2.0)
    # a free cell in a closed room: the reachable free cell nearest it (paper §V-A's rule)
    assert _exit_point(nav, 7.5, 2.0, d_visitor) == pytest.approx((4.0, 2.0))
    # off the map: where the visitor leaves it, the reachable free cell nearest the destination
    assert _exit_point(nav, 30.0, 2.0, d_visitor) == pytest.approx((4.0, 2.0))
    assert _exit_point(nav, 3.0, 3.0, d_visitor) == (3.0, 3.0)


def test_bounded_searches_give_the_plans_of_full_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    """The planner searches path lengths only as far as D_max and T_max can need. Forty
    requests on the mall (guides anywhere, some far from the base; short and long ranges,
    T_max from 12 s; slow and quick visitors) get the same results, reasons included, as
    with every search run over the whole floor."""
    import random

    from svp.navgrid import NavGrid

    planner = Planner.from_scenario("mall")
    nav = planner.grids().navgrid
    free = np.argwhere(nav.free)
    base = planner.scenario.base
    names = [d.name for d in planner.scenario.spec.destinations]
    rng = random.Random(5)
    requests = []
    for i in range(40):
        iy, ix = free[rng.randrange(len(free))]
        gx, gy = nav.center_of(int(iy), int(ix))
        requests.append(
            planner.request_for(
                rng.choice(names),
                guide_xy=(gx, gy),
                visitor_xy=(gx + rng.uniform(-2.0, 2.0), gy + rng.uniform(-2.0, 2.0)),
                visitor_model=VisitorModel(speed_mps=rng.choice([0.5, 0.8, 1.4])),
                guide_model=GuideModel(max_range_m=rng.choice([1.8, 3.5, 8.0])),
                params=PlannerParams(t_max_s=rng.choice([12.0, 30.0, 60.0])),
                base_xy=(base.x, base.y) if i % 2 else None,
            )
        )

    def answers() -> list[str]:
        out = []
        for request in requests:
            try:
                result = planner.plan(request).model_dump(exclude={"planning_time_s"})
                out.append(repr(result))
            except RequestError as exc:
                out.append(f"RequestError: {exc}")
        return out

    bounded = answers()
    full_search = NavGrid.distances_from
    monkeypatch.setattr(
        NavGrid,
        "distances_from",
        lambda self, x, y, *, limit_m=math.inf: full_search(self, x, y),
    )
    assert answers() == bounded
    assert sum("'status': 'ok'" in a for a in bounded) >= 10
    assert sum("'status': 'ok'" not in a for a in bounded) >= 5
