"""Helpers of the scenario tests: presets, one-call planning, how far a plan walks the visitor."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from svp.models import GuideModel, PlannerParams, PlanResult, VisitorModel
from svp.planner import Planner

MALL_RESOLUTION_M = 0.8
LAB_RESOLUTION_M = 0.4


class Start(NamedTuple):
    """Where the robot and the visitor stand when the visitor asks."""

    guide_xy: tuple[float, float]
    visitor_xy: tuple[float, float]


def preset(planner: Planner, name: str) -> VisitorModel:
    """The scenario's ``[[visitors]]`` preset ``name`` as a VisitorModel."""
    for p in planner.scenario.spec.visitors:
        if p.name == name:
            fields = p.model_dump(exclude={"name"}, exclude_none=True)
            return VisitorModel(**fields)
    raise KeyError(name)


def plan(
    planner: Planner,
    destination: str,
    start: Start,
    *,
    resolution_m: float | None = None,
    visitor: VisitorModel | None = None,
    guide: GuideModel | None = None,
    **params: Any,
) -> PlanResult:
    """Plan one of the scenario's destinations with its own routes (``resolution_m`` None: the
    scenario's own grid resolution)."""
    request = planner.request_for(
        destination,
        guide_xy=start.guide_xy,
        visitor_xy=start.visitor_xy,
        visitor_model=visitor or preset(planner, "adult"),
        guide_model=guide or GuideModel(),
        params=PlannerParams(resolution_m=resolution_m, **params),
    )
    return planner.plan(request)


def walked_m(result: PlanResult, start: Start) -> float:
    """How far the plan moves the visitor from where they stood (straight line)."""
    assert result.visitor is not None
    x, y = start.visitor_xy
    return math.hypot(result.visitor.x - x, result.visitor.y - y)
