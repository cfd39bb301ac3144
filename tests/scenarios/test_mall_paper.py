"""The paper's results in the virtual mall (Fig. 5, §V-E), and sensible plans by default.

The destination of Fig. 5 is ``c2``, the second shop of the central row, reachable from both
corridors: its routes are the left corridor's signboard, its own front on the left corridor
and its own sign hanging in the right corridor (scenarios/mall/scenario.toml).
"""

from __future__ import annotations

import pytest

from svp.models import GuideModel, LandmarkRequest, PlannerParams, PlanRequest, Point2
from svp.planner import Planner
from tests.scenarios.support import MALL_RESOLUTION_M, Start, plan, preset, walked_m

RES = MALL_RESOLUTION_M
#: Fig. 5a: in the hall, right of the left corridor's opening
START_A = Start((16.0, 9.6), (16.0, 8.8))
#: Fig. 5b: in the hall, facing the right corridor
START_B_HALL = Start((27.0, 9.6), (27.0, 8.8))
#: Fig. 5c: a few steps further, at the mouth of the right corridor
START_C = Start((26.6, 12.6), (27.4, 12.6))
#: Fig. 5a-c: "the robot is allowed to move 1.8 m around its initial position"
SHORT_LEASH = GuideModel(max_range_m=1.8)


def _score(mall: Planner, landmark: str, xy: tuple[float, float], eye_height_m: float) -> float:
    nav = mall.grids(RES).navgrid
    cell = nav.nearest_free(*xy)
    return float(mall.grids(RES).visibility.score(landmark, eye_height_m)[cell])


def test_fig5a_corridor_signboard_is_pointed_when_the_shop_is_out_of_sight(mall: Planner) -> None:
    """Fig. 5a: from the hall near the left corridor, within 1.8 m, nothing of the shop itself
    is visible enough; the robot points at the left corridor's signboard."""
    result = plan(mall, "c2", START_A, guide=SHORT_LEASH, resolution_m=RES, prefer_start=False)
    assert result.status == "ok", result.reason
    assert result.landmark == "corridor_left_sign"
    assert result.route == "corridor_left"
    assert "c2_front_left" not in result.visible_landmarks
    assert "c2_sign_right" not in result.visible_landmarks
    assert "Take the left corridor" in mall.scenario.route_text("c2", result.landmark, result.route)


def test_fig5b_shop_sign_seen_from_the_hall_is_not_visible_enough(mall: Planner) -> None:
    """Fig. 5b: facing the right corridor from the hall, the shop's sign is in sight but too
    small to point at, so the planner does not use it; nothing else of c2's routes is seen
    well enough within the 1.8 m leash either, so there is no solution, and its reason names
    the sign that came closest."""
    adult = preset(mall, "adult")
    threshold = PlannerParams().v_min_visitor / adult.acuity
    score = _score(mall, "c2_sign_right", START_B_HALL.visitor_xy, adult.eye_height_m)
    assert 0.0 < score < threshold
    result = plan(mall, "c2", START_B_HALL, guide=SHORT_LEASH, resolution_m=RES)
    assert (result.status, result.landmark) == ("no_solution", None), result.landmark
    assert result.reason and "c2_sign_right" in result.reason, result.reason


def test_fig5c_another_start_points_at_the_shop_sign_itself(mall: Planner) -> None:
    """Fig. 5c: same settings, agents a few steps into the right corridor: the shop's own sign
    is visible enough and pointed at directly, with the simplest directions."""
    result = plan(mall, "c2", START_C, guide=SHORT_LEASH, resolution_m=RES, prefer_start=False)
    assert result.status == "ok", result.reason
    assert result.landmark == "c2_sign_right"
    assert result.route == "sign_right"
    a = plan(mall, "c2", START_A, guide=SHORT_LEASH, resolution_m=RES, prefer_start=False)
    assert a.cost_terms["t_indic_s"] > result.cost_terms["t_indic_s"]


def test_fig5d_guiding_to_where_the_shop_is_visible(mall: Planner) -> None:
    """Fig. 5d: from the start of Fig. 5a, with a long range and guiding encouraged (no
    guiding penalty, route steps costly), the robot takes the visitor to where the shop itself
    is visible."""
    result = plan(
        mall,
        "c2",
        START_A,
        guide=GuideModel(max_range_m=20.0),
        resolution_m=RES,
        prefer_start=False,
        guiding_penalty_s=0.0,
        k_complexity_s=3.0,
    )
    assert result.status == "ok", result.reason
    assert result.landmark in ("c2_front_left", "c2_sign_right")
    assert result.guiding
    assert walked_m(result, START_A) >= 1.0
    assert result.visitor is not None
    eye = preset(mall, "adult").eye_height_m
    assert _score(mall, result.landmark, (result.visitor.x, result.visitor.y), eye) >= 0.5


def _two_routes(mall: Planner, *, start: Start) -> PlanRequest:
    """c2 by either corridor's signboard: same directions, different exits (§V-E)."""
    spec = mall.scenario.destination("c2")
    exits = {r.name: r.exit for r in spec.routes}
    left, right = exits["front_left"], exits["sign_right"]
    assert left is not None and right is not None and left != right
    routes = [
        LandmarkRequest(
            name="corridor_left_sign",
            route="by_left",
            route_duration_s=9.0,
            route_complexity=3,
            destination=Point2(x=left[0], y=left[1]),
        ),
        LandmarkRequest(
            name="corridor_right_sign",
            route="by_right",
            route_duration_s=9.0,
            route_complexity=3,
            destination=Point2(x=right[0], y=right[1]),
        ),
    ]
    return PlanRequest(
        guide=Point2(x=start.guide_xy[0], y=start.guide_xy[1]),
        visitor=Point2(x=start.visitor_xy[0], y=start.visitor_xy[1]),
        destination=Point2(x=spec.position[0], y=spec.position[1]),
        landmarks=routes,
        visitor_model=preset(mall, "adult"),
        guide_model=GuideModel(max_range_m=3.5),
        params=PlannerParams(resolution_m=RES),
    )


@pytest.mark.parametrize(
    ("start", "expected"),
    [
        (Start((18.0, 7.6), (18.0, 6.8)), "by_left"),
        (Start((22.0, 7.6), (22.0, 6.8)), "by_right"),
    ],
)
def test_sec5e_the_cheaper_of_two_routes_is_chosen_and_named(
    mall: Planner, start: Start, expected: str
) -> None:
    """§V-E: planning each route alone and both together: the joint plan is the cheaper of the
    two and its result names that route."""
    both = _two_routes(mall, start=start)
    joint = mall.plan(both)
    alone = {
        lm.route: mall.plan(both.model_copy(update={"landmarks": [lm]})) for lm in both.landmarks
    }
    assert all(r.status == "ok" for r in alone.values())
    best = min(alone, key=lambda k: alone[k].cost or float("inf"))
    assert joint.status == "ok"
    assert joint.route == best == expected
    assert joint.cost == pytest.approx(alone[best].cost)
    other = "by_right" if best == "by_left" else "by_left"
    assert (alone[other].cost or 0.0) > (joint.cost or 0.0)


@pytest.mark.parametrize("visitor", ["adult", "tall_adult", "child", "wheelchair", "hurry"])
def test_every_shop_gets_a_plan_from_the_base_with_defaults(mall: Planner, visitor: str) -> None:
    """The scenario's defaults give sensible plans: a visitor at the robot's base (the adult,
    and every other preset), default robot and parameters, is sent to every shop by one of
    that shop's routes."""
    base = mall.scenario.base
    for dest in mall.scenario.spec.destinations:
        result = plan(
            mall,
            dest.name,
            Start((base.x, base.y), (base.x + 0.8, base.y)),
            visitor=preset(mall, visitor),
        )
        assert result.status == "ok", f"{dest.name}: {result.reason}"
        assert result.landmark in {r.landmark for r in dest.routes}
        assert result.landmark in result.visible_landmarks
