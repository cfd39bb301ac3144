"""Zenoh message models: defined once here, used by the agent, the sim, the dialogue and tests,
so every peer reads and writes the same JSON (docs/interfaces.md has the keys).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from svp.models import PlanRequest, PlanResult, Pose2
from svp.routes.models import Route

Id = str  # documented alias: request, visitor and goal ids are non-empty strings


class Message(BaseModel):
    """Every payload is JSON of one of these models.

    Numbers must be finite; unknown fields are ignored on input (so newer peers can add fields)
    but never produced.
    """

    model_config = ConfigDict(allow_inf_nan=False, frozen=True)

    def to_bytes(self) -> bytes:
        return self.model_dump_json().encode()


_ID = Field(min_length=1, max_length=128)

# --- dialogue ------------------------------------------------------------------------------

UtteranceAct = Literal[
    "acknowledge",
    "ask_to_follow",
    "point",
    "check_seen",
    "route",
    "farewell",
    "apologize",
    "arrive",
]
AnswerAct = Literal["yes", "no", "seen", "not_seen"]


class GuidanceRequest(Message):
    """dialogue -> agent: a visitor asks the way to a scenario destination."""

    request_id: str = Field(
        min_length=1, max_length=128, description="Unique per request; sent twice, one request."
    )
    visitor_id: str = Field(
        min_length=1, max_length=128, description="Whose HumanState perception reports."
    )
    destination: str = Field(
        min_length=1, max_length=200, description="A destination's name in the scenario."
    )


class Utterance(Message):
    """agent -> dialogue: what the robot says. ``target`` is where the visitor is asked to go
    (``ask_to_follow`` only), so a simulated visitor knows where to stop. ``route`` (``route``
    acts with directions computed from the building): the path and steps the words say, so a
    listener or a display can follow them (docs/interfaces.md)."""

    request_id: str = _ID
    act: UtteranceAct
    text: str = Field(max_length=2000)
    landmark: str | None = None
    target: Pose2 | None = None
    route: Route | None = None


class VisitorAnswer(Message):
    """dialogue -> agent: the visitor's answer to the last question."""

    request_id: str = _ID
    act: AnswerAct = Field(description="yes / no to ask_to_follow, seen / not_seen to check_seen.")


# --- perception ----------------------------------------------------------------------------


class HumanState(Message):
    """perception -> agent: where a visitor is and what they are like."""

    visitor_id: str = _ID
    x: float = Field(description="m, scenario frame.")
    y: float = Field(description="m, scenario frame.")
    yaw: float = Field(0.0, description="rad, counter-clockwise from +x.")
    eye_height_m: float | None = Field(
        None, gt=0.3, lt=2.5, description="Eyes above the floor; None: the agent's default."
    )
    speed_mps: float | None = Field(
        None, ge=0.0, le=5.0, description="Walking speed; None: the agent's default."
    )
    stamp: float | None = Field(None, description="s, the sender's clock (time.time()).")


# --- task ----------------------------------------------------------------------------------

Phase = Literal[
    "idle",
    "received",
    "planning",
    "guiding",
    "pointing",
    "checking",
    "route",
    "farewell",
    "returning",
    "done",
]
Outcome = Literal["succeeded", "failed", "rejected"]


class TaskStatus(Message):
    """agent -> anyone: published at each phase change."""

    request_id: str | None = None
    phase: Phase
    detail: str = ""
    tree: str | None = None  # unicode snapshot of the behaviour tree at this phase change


class TaskResult(Message):
    """agent -> anyone: exactly one per GuidanceRequest."""

    request_id: str = _ID
    outcome: Outcome
    reason: str | None = Field(None, description="Why it failed or was rejected, one line.")
    landmark: str | None = Field(None, description="The landmark pointed at, if any.")
    guide: Pose2 | None = Field(None, description="Where the robot stood to point.")
    visitor: Pose2 | None = Field(None, description="Where the visitor stood.")


class TaskTree(Message):
    """agent -> anyone (``task/tree``): the tree's unicode snapshot whenever a node's status
    changes, at most a few times a second and dropped under congestion, so an operator sees
    it tick (TaskStatus carries one only at phase changes)."""

    request_id: str | None = None
    tree: str = Field(max_length=200_000)
    stamp: float | None = None  # seconds, sender's clock (time.time())


class TaskPlan(Message):
    """agent -> anyone: each plan the supervisor made for a task (first plan and re-plans), so
    a person or a logger can see, and draw, what was decided and why (cost terms included)."""

    request_id: str = _ID
    request: PlanRequest
    result: PlanResult


# --- navigation and gestures (this project's keys) -----------------------------------------
# docs/interfaces.md fixes the dialogue, perception, task and planner messages above; these are
# this project's additions under ``guide/{r}/``.


class NavGoal(Message):
    """agent -> navigation: drive the robot to a pose. A new goal replaces the current one."""

    goal_id: str = _ID
    x: float
    y: float
    yaw: float = 0.0


class NavCancel(Message):
    """agent -> navigation: stop the robot where it is (the goal is then ``canceled``)."""

    goal_id: str = _ID


NavStatusLiteral = Literal["active", "succeeded", "aborted", "canceled"]


class NavState(Message):
    """navigation -> agent: the robot's pose and the state of its last goal, published often."""

    x: float
    y: float
    yaw: float = 0.0
    goal_id: str | None = None
    status: NavStatusLiteral | None = None
    detail: str = ""
    stamp: float | None = None


class PointGesture(Message):
    """agent -> gestures: point the arm at a 3D target and hold it."""

    gesture_id: str = _ID
    landmark: str
    x: float
    y: float
    z: float
    hold_s: float = Field(2.5, ge=0.0, le=60.0)


GestureStatusLiteral = Literal["active", "succeeded", "aborted"]


class GestureCancel(Message):
    """agent -> gestures: drop the arm now (the gesture then ends ``aborted``, "canceled")."""

    gesture_id: str = _ID


class GestureState(Message):
    """gestures -> agent: progress of a gesture."""

    gesture_id: str = _ID
    status: GestureStatusLiteral
    detail: str = ""


#: Every model that travels on a Zenoh key, in the order the references list them.
WIRE_MODELS: tuple[type[Message], ...] = (
    GuidanceRequest,
    Utterance,
    VisitorAnswer,
    HumanState,
    TaskStatus,
    TaskResult,
    TaskPlan,
    TaskTree,
    NavGoal,
    NavCancel,
    NavState,
    PointGesture,
    GestureCancel,
    GestureState,
)

__all__ = [
    "WIRE_MODELS",
    "AnswerAct",
    "GestureCancel",
    "GestureState",
    "GuidanceRequest",
    "HumanState",
    "Message",
    "NavCancel",
    "NavGoal",
    "NavState",
    "Outcome",
    "Phase",
    "PlanRequest",
    "PlanResult",
    "PointGesture",
    "TaskPlan",
    "TaskResult",
    "TaskStatus",
    "TaskTree",
    "Utterance",
    "UtteranceAct",
    "VisitorAnswer",
]
