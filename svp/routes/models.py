"""The route a visitor is told (docs/interfaces.md, the ``route`` of a ``route`` utterance)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

StepAction = Literal["straight", "left", "right", "pass", "arrive", "ask"]
Side = Literal["left", "right"]
#: What kind of way a turn takes or ends ("the second corridor on your left", "the end of the
#: hall"): a corridor, a door (a narrow opening) or a hall (open floor).
WayKind = Literal["corridor", "door", "hall"]


class RouteStep(BaseModel):
    """One step of the directions, where it happens on the path (scenario frame)."""

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    action: StepAction
    at: tuple[float, float]
    distance_m: float | None = Field(None, description="Walk this far after the step.")
    landmark: str | None = Field(
        None, description="The landmark the step refers to (passed, arrived at, turned by)."
    )
    side: Side | None = Field(None, description="pass/arrive: which hand it is on.")
    turn_deg: float | None = Field(None, description="left/right: how much the way turns.")
    heading_rad: float | None = Field(
        None, description="straight (first step): the way to set off, from +x counter-clockwise."
    )
    ordinal: int | None = Field(
        None,
        description="arrive: the n-th place on that side; left/right: the n-th way of its "
        "kind on that side since the last turn ('the second corridor on your left').",
    )
    way: WayKind | None = Field(
        None, description="left/right: the kind of way taken, or whose end the turn is at."
    )
    at_end: bool = Field(
        False, description="left/right: the way ahead ends here ('at the end of the corridor')."
    )


class Route(BaseModel):
    """Path and steps from where the visitor stands to the destination (or exit). A way too
    long to remember ends with an ``ask`` step: told up to a place where the visitor asks again.
    """

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    path: list[tuple[float, float]]
    steps: list[RouteStep]
