"""The paper's results in the lab building (Fig. 3/4, 7, 8), and sensible plans by default."""

from __future__ import annotations

import numpy as np
import pytest

from svp.models import VISIBILITY_UNIT_SR, GuideModel, PlannerParams
from svp.planner import Planner
from svp.raycast import SceneRaycaster
from tests.scenarios.support import LAB_RESOLUTION_M, Start, plan, preset, walked_m

RES = LAB_RESOLUTION_M
#: Fig. 3/4: in the entry hall, 1 m in front of the door to the large hall
FIG4_SPOT_XY = (11.0, 6.0)
#: Fig. 7: outside the apartment's bedroom window
WINDOW = Start((16.2, 4.8), (16.2, 4.0))
#: Fig. 8: in the large hall, the restroom's door hidden behind the corridor wall
HALL = Start((15.0, 9.0), (15.0, 8.2))
#: the apartment's outer walls (x and y spans), see tools/make_lab.py
APARTMENT_X_M, APARTMENT_Y_M = (17.5, 26.5), (1.6, 10.6)


def _inside_apartment(x: float, y: float) -> bool:
    return APARTMENT_X_M[0] < x < APARTMENT_X_M[1] and APARTMENT_Y_M[0] < y < APARTMENT_Y_M[1]


def test_fig3_4_high_sign_behind_the_lintel_hidden_from_taller_eyes(
    lab: Planner, lab_raycaster: SceneRaycaster
) -> None:
    """Fig. 3/4: the high sign hanging behind the wall above the door is visible from 1.5 m
    eyes and hidden by the lintel from 1.9 m eyes at the same spot (ray caster and grid)."""
    grids = lab.grids(RES)
    cell = grids.navgrid.nearest_free(*FIG4_SPOT_XY)
    x, y = grids.navgrid.center_of(*cell)
    index = lab.scenario.landmark("hall_sign").index
    low = lab_raycaster.landmark_solid_angle(np.array([x, y, 1.5]), index) / VISIBILITY_UNIT_SR
    high = lab_raycaster.landmark_solid_angle(np.array([x, y, 1.9]), index) / VISIBILITY_UNIT_SR
    threshold = PlannerParams().v_min_visitor
    assert low >= threshold
    assert high < 0.05
    vis = grids.visibility
    assert vis.score("hall_sign", 1.5)[cell] == pytest.approx(low, rel=0.1)
    assert vis.score("hall_sign", 1.9)[cell] < 0.05
    # Fig. 3: from the large hall itself, the sign is plain to see at both heights
    hall_cell = grids.navgrid.nearest_free(15.0, 6.0)
    assert vis.score("hall_sign", 1.9)[hall_cell] >= threshold


def test_fig7_adult_and_child_at_the_window_get_different_solutions(lab: Planner) -> None:
    """Fig. 7: the same request, only the visitor's height differs: the adult is shown the
    bed through the window; the child, who cannot see over the sill, is guided into the
    apartment to see it, with every landmark of the request as with the bed alone."""
    guide = GuideModel(max_range_m=10.0)
    adult, child = (
        plan(
            lab,
            "bedroom",
            WINDOW,
            visitor=preset(lab, who),
            guide=guide,
            resolution_m=RES,
            prefer_start=False,
        )
        for who in ("adult", "child")
    )
    assert adult.status == "ok" and child.status == "ok", (adult.reason, child.reason)
    assert adult.landmark == "bed"
    assert walked_m(adult, WINDOW) < 1.5  # a few steps to stand side by side at the window
    assert adult.visitor is not None and not _inside_apartment(adult.visitor.x, adult.visitor.y)
    assert child.visitor is not None
    # the sill hides the bed from 1.1 m eyes outside: the child is guided into the apartment
    # to see it (Fig. 7b), and walks further than the adult
    assert child.landmark == "bed" and _inside_apartment(child.visitor.x, child.visitor.y)
    assert child.guiding and walked_m(child, WINDOW) > walked_m(adult, WINDOW)
    # the paper's request names the bed only: then the child is guided into the apartment
    only_bed = [lm for lm in lab.scenario.landmark_requests("bedroom") if lm.name == "bed"]
    child_bed = lab.plan(
        lab.request_for(
            "bedroom",
            guide_xy=WINDOW.guide_xy,
            visitor_xy=WINDOW.visitor_xy,
            visitor_model=preset(lab, "child"),
            guide_model=guide,
            params=PlannerParams(prefer_start=False),
        ).model_copy(update={"landmarks": only_bed})
    )
    assert child_bed.status == "ok", child_bed.reason
    assert child_bed.visitor is not None and child_bed.guiding
    assert _inside_apartment(child_bed.visitor.x, child_bed.visitor.y)
    # the window's sill is what hides the bed from the child where the adult stands
    grids = lab.grids(RES)
    cell = grids.navgrid.nearest_free(adult.visitor.x, adult.visitor.y)
    assert grids.visibility.score("bed", 1.1)[cell] == 0.0
    assert grids.visibility.score("bed", 1.6)[cell] >= 0.5


def test_fig8_normal_speed_guides_slow_robot_points_at_the_waypoint_sign(lab: Planner) -> None:
    """Fig. 8a/8b: at its normal speed the robot takes the visitor to where the restroom's door
    itself is visible; a slow robot prefers not to guide and points at the sign above the
    door the visitor has to take.

    The figure is the paper's eq. (1) alone, so the side-by-side window is off here: with it
    (the default), standing side by side costs the door placement its aligned pose and the
    normal-speed robot also points at the sign (65.8 against 70.6 for guiding to the door)."""
    fast = plan(
        lab,
        "restroom",
        HALL,
        guide=GuideModel(max_range_m=10.0, speed_mps=0.8),
        resolution_m=RES,
        side_by_side=False,
    )
    slow = plan(
        lab,
        "restroom",
        HALL,
        guide=GuideModel(max_range_m=10.0, speed_mps=0.2),
        resolution_m=RES,
        side_by_side=False,
    )
    assert fast.status == "ok" and slow.status == "ok", (fast.reason, slow.reason)
    assert fast.landmark == "restroom_door"
    assert fast.guiding and walked_m(fast, HALL) >= 2.0
    vis, nav = lab.grids(RES).visibility, lab.grids(RES).navgrid
    start_cell = nav.nearest_free(*HALL.visitor_xy)
    assert vis.score("restroom_door", preset(lab, "adult").eye_height_m)[start_cell] < 0.5
    assert slow.landmark == "restroom_sign"
    assert walked_m(slow, HALL) < 0.4
    assert "door under that sign" in lab.scenario.route_text("restroom", "restroom_sign")


@pytest.mark.parametrize("visitor", ["adult", "tall_adult", "child", "wheelchair", "hurry"])
def test_every_destination_gets_a_plan_from_the_base_with_defaults(
    lab: Planner, visitor: str
) -> None:
    """The scenario's defaults give sensible plans: a visitor at the robot's base (the adult,
    and every other preset) is sent to every destination by one of its routes."""
    base = lab.scenario.base
    for dest in lab.scenario.spec.destinations:
        result = plan(
            lab,
            dest.name,
            Start((base.x, base.y), (base.x + 0.8, base.y)),
            visitor=preset(lab, visitor),
        )
        assert result.status == "ok", f"{dest.name}: {result.reason}"
        assert result.landmark in {r.landmark for r in dest.routes}
