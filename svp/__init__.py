"""SVP: the Shared Visual Perspective planner (Waldhart, Clodic, Alami, 2018).

Geometry and planning only: nothing here knows of Zenoh or behaviour trees.
"""

from svp.errors import RequestError, ScenarioError, SvpError
from svp.models import (
    GuideModel,
    LandmarkRequest,
    PlannerParams,
    PlanRequest,
    PlanResult,
    Point2,
    Pose2,
    VisitorModel,
)
from svp.scenario import Scenario, load_scenario

__all__ = [
    "GuideModel",
    "LandmarkRequest",
    "PlanRequest",
    "PlanResult",
    "PlannerParams",
    "Point2",
    "Pose2",
    "RequestError",
    "Scenario",
    "ScenarioError",
    "SvpError",
    "VisitorModel",
    "load_scenario",
]
