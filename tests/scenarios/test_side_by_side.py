"""Side by side by default, on both shipped places and for every visitor preset: each plan
from the robot's base puts the robot at the edge of the visitor's view of the landmark, never
in front of the visitor nor behind them, and neither body hides the landmark from the other
(re-measured with each body added to the mesh)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svp.models import VISIBILITY_UNIT_SR, GuideModel, PlannerParams
from svp.planner import Planner
from svp.raycast import SceneRaycaster
from tests.scenarios.support import Start, plan, preset
from tests.svp.scenes import caster_with_bodies

PRESETS = ["adult", "tall_adult", "child", "wheelchair", "hurry"]


def _check_every_destination(planner: Planner, visitor: str) -> int:
    params = PlannerParams()
    lo = math.degrees(params.side_by_side_angle_rad - params.side_by_side_tolerance_rad)
    hi = math.degrees(params.side_by_side_angle_rad + params.side_by_side_tolerance_rad)
    base = planner.scenario.base
    vm, gm = preset(planner, visitor), GuideModel()
    checked = 0
    for dest in planner.scenario.spec.destinations:
        result = plan(
            planner, dest.name, Start((base.x, base.y), (base.x + 0.8, base.y)), visitor=vm
        )
        assert result.status == "ok", f"{dest.name}: {result.reason}"
        assert result.guide is not None and result.visitor is not None and result.landmark
        floor = planner.scenario.floor_z
        g = np.array([result.guide.x, result.guide.y, floor + gm.eye_height_m])
        v = np.array([result.visitor.x, result.visitor.y, floor + vm.eye_height_m])
        lm = planner.scenario.landmark(result.landmark)
        c = lm.center
        cos = np.dot(g - v, c - v) / (np.linalg.norm(g - v) * np.linalg.norm(c - v))
        a2 = math.degrees(math.acos(float(np.clip(cos, -1.0, 1.0))))
        assert lo - 1e-6 <= a2 <= hi + 1e-6, f"{dest.name}: a2 {a2:.1f} deg"
        top = 0.15
        with_guide = caster_with_bodies(
            planner.scenario, [(g[0], g[1], gm.body_radius_m, floor + gm.eye_height_m + top)]
        )
        with_visitor = caster_with_bodies(
            planner.scenario, [(v[0], v[1], vm.body_radius_m, floor + vm.eye_height_m + top)]
        )
        assert isinstance(with_guide, SceneRaycaster) and isinstance(with_visitor, SceneRaycaster)
        seen_v = with_guide.landmark_solid_angle(v, lm.index) / VISIBILITY_UNIT_SR
        seen_g = with_visitor.landmark_solid_angle(g, lm.index) / VISIBILITY_UNIT_SR
        assert seen_v >= 0.95 * params.v_min_visitor / vm.acuity, f"{dest.name}: {seen_v:.2f}"
        assert seen_g >= 0.95 * params.v_min_guide, f"{dest.name}: {seen_g:.2f}"
        checked += 1
    return checked


@pytest.mark.parametrize("visitor", PRESETS)
def test_mall_plans_stand_side_by_side(mall: Planner, visitor: str) -> None:
    assert _check_every_destination(mall, visitor) == len(mall.scenario.spec.destinations)


@pytest.mark.parametrize("visitor", PRESETS)
def test_lab_plans_stand_side_by_side(lab: Planner, visitor: str) -> None:
    assert _check_every_destination(lab, visitor) == len(lab.scenario.spec.destinations)
