"""What a simulated world is built from: its configuration, the scenario and its grid, validated
once here (pydantic at the boundary), so the world and its node only ever see values that make
sense.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from guide_agent.sim.motion import FollowPolicy
from svp.errors import SvpError
from svp.models import Point2
from svp.navgrid import NavGrid
from svp.scenario import Scenario, load_scenario

#: A visitor with no preset and no explicit model (the planner's defaults).
DEFAULT_EYE_HEIGHT_M = 1.6
DEFAULT_VISITOR_SPEED_MPS = 0.8


class WorldConfig(BaseModel):
    """Everything about the simulated world that is not in the scenario."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    robot_start: Point2 | None = Field(None, description="Robot's start; None: the scenario base.")
    robot_speed_mps: float = Field(0.8, gt=0.0, le=5.0, description="Robot's navigation speed.")
    visitor_id: str = Field("visitor", min_length=1, max_length=128)
    visitor_start: Point2 | None = Field(
        None,
        description="Visitor's start; None: 0.75 m from the robot's start toward +x "
        "(the nearest free cell), i.e. standing at the information desk.",
    )
    visitor_preset: str | None = Field(
        None, description="Name of a [[visitors]] preset of the scenario (e.g. child)."
    )
    eye_height_m: float | None = Field(
        None, gt=0.3, lt=2.5, description="Overrides the preset; default 1.6 m."
    )
    visitor_speed_mps: float | None = Field(
        None, gt=0.0, le=5.0, description="Overrides the preset; default 0.8 m/s."
    )
    follow: FollowPolicy = Field(
        default_factory=FollowPolicy,
        description="always | never | stop-after:S (stops after S simulated seconds of "
        "following, counted over one request).",
    )
    after_farewell: Literal["walk_off", "stay"] = Field(
        "walk_off",
        description="walk_off: after farewell the visitor walks toward its destination, and a "
        "new visitor takes its place at the start once the task result is out; stay: it stays.",
    )
    time_scale: float = Field(1.0, gt=0.0, le=1000.0, description="Simulated s per wall s.")
    rate_hz: float = Field(10.0, gt=0.0, le=200.0, description="HumanState/NavState rate.")
    resolution_m: float | None = Field(
        None, gt=0.05, le=5.0, description="Navigation grid resolution; None: the scenario's."
    )

    @field_validator("follow", mode="before")
    @classmethod
    def _parse_follow(cls, v: object) -> object:
        return FollowPolicy.parse(v) if isinstance(v, str) else v


def visitor_model(scenario: Scenario, config: WorldConfig) -> tuple[float, float]:
    """(eye height, speed) from the preset, overridden by explicit values."""
    eye, speed = DEFAULT_EYE_HEIGHT_M, DEFAULT_VISITOR_SPEED_MPS
    if config.visitor_preset is not None:
        presets = {p.name: p for p in scenario.spec.visitors}
        if config.visitor_preset not in presets:
            known = ", ".join(sorted(presets)) or "none"
            raise ValueError(
                f"unknown visitor preset {config.visitor_preset!r} in scenario "
                f"{scenario.name!r} (known: {known})"
            )
        preset = presets[config.visitor_preset]
        eye = preset.eye_height_m if preset.eye_height_m is not None else eye
        speed = preset.speed_mps if preset.speed_mps is not None else speed
    if config.eye_height_m is not None:
        eye = config.eye_height_m
    if config.visitor_speed_mps is not None:
        speed = config.visitor_speed_mps
    return eye, speed


def load_navgrid(scenario: Scenario, *, resolution_m: float | None) -> NavGrid:
    """The scenario's navigation grid, from the shared cache (built there when missing; the
    world never needs the planner's visibility grids)."""
    from svp.cache import load_or_build_navgrid

    return load_or_build_navgrid(scenario, resolution_m=resolution_m)


def load_scenario_or_fail(name: str) -> Scenario:
    """Load a scenario; a ScenarioError becomes a ValueError (exit 2 in the CLI)."""
    try:
        return load_scenario(name)
    except SvpError as exc:
        raise ValueError(str(exc)) from None
