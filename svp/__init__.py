"""SVP: the Shared Visual Perspective planner (Waldhart, Clodic, Alami, 2018).

Geometry and planning only: nothing here knows of Zenoh or behaviour trees.
"""

from typing import TYPE_CHECKING, Any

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

if TYPE_CHECKING:
    from svp.scenario import Scenario, load_scenario


def __getattr__(name: str) -> Any:
    """``Scenario`` and ``load_scenario``, imported when first used.

    Importing the package stays light (pydantic only), so a peer that decodes plans needs no
    mesh library: trimesh is loaded only with the scenario module.
    """
    if name in ("Scenario", "load_scenario"):
        from svp import scenario

        return getattr(scenario, name)
    raise AttributeError(f"module 'svp' has no attribute {name!r}")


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
