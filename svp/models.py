"""Pydantic models of the planner's boundary: human and robot models, parameters, request, result.

Every quantity carries its unit in its name; defaults follow the authors' planner (docs/planner.md).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

#: Solid angle of a 10 deg x 10 deg patch (sr): a visibility score of 1.0 (authors' convention).
VISIBILITY_UNIT_SR: float = 4.0 * math.asin(math.sin(math.radians(5.0)) ** 2)

FiniteFloat = float  # documented alias; finiteness is enforced by ``allow_inf_nan=False``


class _Strict(BaseModel):
    """Base: no NaN/inf anywhere, unknown fields rejected (a typo must not be silently ignored)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Point2(_Strict):
    """A position on the floor, scenario frame (m)."""

    x: float
    y: float

    def as_tuple(self) -> tuple[float, float]:
        return (self.x, self.y)


class Pose2(Point2):
    """A position on the floor and a heading (rad, counter-clockwise from +x)."""

    yaw: float = 0.0


class VisitorModel(_Strict):
    """The human visitor (paper §IV-A.3)."""

    eye_height_m: float = Field(
        1.6, gt=0.3, lt=2.5, description="Height of the eyes above the floor."
    )
    speed_mps: float = Field(0.8, gt=0.0, le=5.0, description="Average walking speed.")
    acuity: float = Field(
        1.0,
        gt=0.05,
        le=4.0,
        description="Visual acuity (1 = normal). The visitor's visibility threshold is "
        "v_min_visitor / acuity, so a low acuity demands bigger, closer landmarks.",
    )
    urgency: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="How much the visitor is in a hurry (0..1). Scales the weight of every "
        "duration in the cost by (0.5 + urgency): 0.5 is neutral.",
    )
    body_radius_m: float = Field(0.25, gt=0.0, le=1.0, description="Radius of the body cylinder.")


class GuideModel(_Strict):
    """The robot guide (paper §IV-A.4)."""

    eye_height_m: float = Field(
        1.25, gt=0.3, lt=2.5, description="Height of what the visitor takes for the robot's eyes."
    )
    speed_mps: float = Field(0.8, gt=0.0, le=5.0, description="Average navigation speed.")
    max_range_m: float = Field(
        3.5, ge=0.0, le=200.0, description="Longest path the robot may run from its start (D_max)."
    )
    body_radius_m: float = Field(0.3, gt=0.0, le=1.0, description="Radius of the body cylinder.")
    max_pointing_elevation_rad: float = Field(
        math.radians(70.0),
        gt=0.0,
        le=math.pi / 2,
        description="Highest elevation of a landmark's centre, seen from the robot's eyes, "
        "that its arm can point at.",
    )


class PlannerParams(_Strict):
    """Domain parameters and weights (paper §IV-A.5, §V-B, eq. (1))."""

    v_min_guide: float = Field(
        0.5, ge=0.0, description="V_ming: guide visibility threshold (score)."
    )
    v_min_visitor: float = Field(
        0.5, ge=0.0, description="V_minv: visitor visibility threshold (score), before acuity."
    )
    v_desired: float = Field(
        1.0,
        ge=0.0,
        description="V_min of eq. (1): the visibility score below which the cost penalises a "
        "landmark (a well-seen landmark beats a barely-seen one).",
    )
    interaction_distance_m: float = Field(0.75, gt=0.0, le=5.0, description="D_I.")
    interaction_tolerance: float = Field(
        0.2, gt=0.0, lt=1.0, description="Allowed relative error on D_I (paper: 20 %)."
    )
    visitor_directions: int = Field(
        24,
        ge=4,
        le=72,
        description="How many directions around the robot the visitor may stand at, at the "
        "interaction distance D_I (every 360/K deg; 24: every 15 deg, so a side-by-side "
        "window of 30 deg always holds two).",
    )
    collision_distance_m: float = Field(
        0.7, ge=0.0, description="Closer than this, the two bodies overlap."
    )
    t_max_s: float = Field(60.0, gt=0.0, description="T_max: T_Guide + T_Return + T_Indic < T_max.")
    guiding_threshold_m: float = Field(
        0.4,
        ge=0.0,
        description="The visitor must move at least this far for a plan to need guiding.",
    )
    guiding_penalty_s: float = Field(
        10.0, ge=0.0, description="Constant added to the cost when guiding is needed (§IV-B.2)."
    )
    k_visitor: float = Field(1.0, ge=0.0, description="K_v: weight of the visitor's durations.")
    k_guide: float = Field(1.0, ge=0.0, description="K_g: weight of the guide's durations.")
    k_visibility: float = Field(
        5.0, ge=0.0, description="Weight of the visibility deficit (eq. (1) uses K_v here)."
    )
    k_complexity_s: float = Field(
        1.0, ge=0.0, description="Cost of one route step C_Indic, in seconds of T_Indic."
    )
    k_a1: float = Field(1.0, gt=0.0, description="Weight of the angle at the landmark.")
    k_a2: float = Field(1.0, gt=0.0, description="Weight of the angle at the visitor.")
    k_a3: float = Field(0.2, gt=0.0, description="Weight of the angle at the guide.")
    resolution_m: float | None = Field(
        None,
        gt=0.05,
        le=5.0,
        description="Grid resolution; None uses the scenario's [grid] resolution_m.",
    )
    search: Literal["exhaustive", "propagation", "propagation_restart"] = Field(
        "exhaustive",
        description="exhaustive: vectorised evaluation of every feasible pair (global optimum); "
        "propagation: the paper's search from X0 (§V-D); propagation_restart: the authors' "
        "variant that restarts the open set from each new best state.",
    )
    head_clearance_m: float = Field(
        0.15,
        ge=0.0,
        le=1.0,
        description="Each body is a cylinder from the floor to this much above its eyes: "
        "neither may cut the other's line of sight to the landmark.",
    )
    side_by_side: bool = Field(
        True,
        description="Stand side by side, as people do when one points: the angle a2 at the "
        "visitor between the robot's eyes and the landmark must lie within "
        "side_by_side_angle_rad +- side_by_side_tolerance_rad, so the visitor sees the robot "
        "at the edge of the view while facing the landmark and the robot can look at both (the "
        "authors' constraint, 80 +- 15 deg). False leaves the angles to eq. (1) alone.",
    )
    side_by_side_angle_rad: float = Field(
        math.radians(80.0), gt=0.0, lt=math.pi, description="Centre of the a2 window."
    )
    side_by_side_tolerance_rad: float = Field(
        math.radians(15.0), gt=0.0, lt=math.pi, description="Half-width of the a2 window."
    )
    max_verified_candidates: int = Field(
        256,
        ge=1,
        le=4096,
        description="The best candidates are re-measured with the ray caster at the agents' "
        "true eye heights, each agent's body a cylinder hiding what lies behind it from the "
        "other; the search walks down the ranking until one passes, at most this many.",
    )
    verification_rays: int = Field(
        1024, ge=64, le=8192, description="Rays per landmark and eye in that re-measurement."
    )
    prefer_start: bool = Field(
        False,
        description="When the current positions (as they are, not snapped to cells) already "
        "are a valid placement, keep them (nobody is asked to move) instead of the cheapest "
        "one; off by default so that eq. (1) decides.",
    )

    @model_validator(mode="after")
    def _angle_factor_never_constant(self) -> PlannerParams:
        # a1 + a2 + a3 = pi: equal weights make the angle factor constant (docs/sources.md).
        if self.k_a1 == self.k_a2 == self.k_a3:
            raise ValueError(
                "k_a1, k_a2 and k_a3 must not all be equal: the angles sum to pi, so the angle "
                "factor of eq. (1) would be constant"
            )
        return self


class LandmarkRequest(_Strict):
    """One landmark the directions can be based on, i.e. one route (§IV-A.2, §V-E)."""

    name: str = Field(min_length=1, max_length=200)
    route_duration_s: float | None = Field(
        None,
        ge=0.0,
        le=3600.0,
        description="T_Indic (s). None: computed from the building, for each placement, as "
        "the time to say the directions from where the visitor stands.",
    )
    route_complexity: int | None = Field(
        None,
        ge=0,
        le=100,
        description="C_Indic: number of route steps. None: counted from the computed directions.",
    )
    route: str | None = Field(None, max_length=200, description="Name of the route, if any.")
    destination: Point2 | None = Field(
        None,
        description="Where this route leaves the visitor (its exit of the map); defaults to the "
        "request's destination. Routes with different exits are planned separately (§V-E).",
    )


class PlanRequest(_Strict):
    """What the planner is asked (§IV-C). Only the first four fields are required."""

    guide: Point2
    visitor: Point2
    destination: Point2
    landmarks: list[LandmarkRequest] = Field(min_length=1, max_length=200)
    base: Point2 | None = Field(
        None,
        description="Where the robot returns after the task: D_max and T_Return are measured "
        "from it. Defaults to `guide`; a re-plan while guiding sends the robot's real base.",
    )
    visitor_model: VisitorModel = VisitorModel()
    guide_model: GuideModel = GuideModel()
    params: PlannerParams = PlannerParams()

    @field_validator("landmarks")
    @classmethod
    def _unique_routes(cls, v: list[LandmarkRequest]) -> list[LandmarkRequest]:
        keys = [(lm.name, lm.route) for lm in v]
        if len(set(keys)) != len(keys):
            raise ValueError("landmarks: the same landmark/route appears twice")
        return v


class PlanResult(BaseModel):
    """The planner's answer. Placement fields are None unless status is "ok"."""

    model_config = ConfigDict(extra="forbid")

    status: Literal["ok", "no_solution"]
    reason: str | None = None
    guide: Pose2 | None = None
    visitor: Pose2 | None = None
    landmark: str | None = None
    route: str | None = None
    visible_landmarks: list[str] = Field(default_factory=list)
    cost: float | None = None
    cost_terms: dict[str, float] = Field(default_factory=dict)
    guiding: bool = False
    states_explored: int = 0
    candidates_rejected: int = Field(
        0,
        description="How many better-ranked candidates the ray re-measurement (bodies, true "
        "eye heights) rejected before this one passed.",
    )
    planning_time_s: float = 0.0
    search: str | None = Field(
        None, description="Which search produced this answer (PlannerParams.search)."
    )
