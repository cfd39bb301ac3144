"""The agent's configuration: every wait and policy of ``guide-agent run``, with its default, and
how the command line overrides a ``--config`` file; its own module so that the tree (which reads
it) and the agent (which builds the tree) never import each other.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, NonNegativeFloat, ValidationError

from guide_msgs.keys import DIALOGUE, SIM
from svp.errors import condense
from svp.models import GuideModel, PlannerParams


class AgentConfig(BaseModel):
    """Every wait of the agent, with its default. World seconds are divided by ``time_scale``;
    the planner's timeout is compute time and is not. Defaults marked (F) are those of the
    supervisor the paper's authors used (docs/sources.md).

    Request policy (docs/RELIABILITY.md): requests are served one at a time in arrival order;
    at most ``queue_size`` wait beside the one in service and any more are answered
    ``rejected`` with a reason starting "busy"; a destination that is no destination name
    and matches none by its words is ``rejected`` at once, with the closest ones.
    Each request gets exactly one TaskResult, also when the agent stops (then ``failed`` for
    the one in service, ``rejected`` for those waiting, reason "the agent stopped").
    A planner call that overruns ``plan_timeout_s`` fails its task and is abandoned to its
    own thread, so the next task plans at once."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    time_scale: float = Field(1.0, gt=0.0, le=1000.0, description="World s per wall s.")
    tick_period_s: float = Field(0.05, gt=0.0, le=1.0, description="Wall s between ticks.")
    queue_size: int = Field(8, ge=0, le=10_000, description="Requests that may wait.")
    max_replans: int = Field(2, ge=0, le=20, description="Re-plans when the visitor strays.")
    answer_timeout_s: float = Field(15.0, gt=0.0, description="Wait for a check_seen answer.")
    follow_answer_timeout_s: float = Field(
        5.0, gt=0.0, description="Wait for an ask_to_follow answer; silence counts as yes."
    )
    point_hold_s: float = Field(2.5, ge=0.0, le=60.0, description="(F) pointing held.")
    observe_s: float = Field(3.0, ge=0.0, description="(F) time given to look at a landmark.")
    gesture_margin_s: float = Field(5.0, gt=0.0, description="Gesture lost after hold + this.")
    perception_lost_s: float = Field(10.0, gt=0.0, description="(F) perception lost after.")
    nav_timeout_s: float = Field(60.0, gt=0.0, description="Longest one navigation goal.")
    follow_timeout_s: float = Field(60.0, gt=0.0, description="Visitor reaches placement.")
    follow_stall_s: float = Field(
        6.0, gt=0.0, description="Visitor makes no progress this long: stopped following."
    )
    follow_progress_m: float = Field(0.3, gt=0.0, description="What counts as progress.")
    arrival_tolerance_m: float = Field(
        0.6, gt=0.0, description="Visitor this close to their placement has arrived."
    )
    wander_m: float = Field(
        2.0, gt=0.0, description="Visitor this much farther than their closest: walked away."
    )
    ask_to_move_m: float = Field(
        0.5, ge=0.0, description="(F) the visitor is asked to follow only beyond this."
    )
    reposition_m: float = Field(
        0.6, ge=0.0, description="(F) the robot takes a new place only beyond this."
    )
    base_tolerance_m: float = Field(0.3, ge=0.0, description="Robot this close is at base.")
    accompany_max_m: float = Field(
        60.0,
        ge=0.0,
        description="When pointing cannot work (no placement, or the landmark still not seen "
        "after the fallbacks), the robot walks the visitor to the destination if the walk from "
        "where it is is at most this long; 0 never.",
    )
    accompany_timeout_s: float = Field(
        180.0, gt=0.0, description="The visitor reaches the destination walking with the robot."
    )
    plan_timeout_s: float = Field(10.0, gt=0.0, description="Planner compute time, wall s.")
    watched_peers: tuple[str, ...] = Field(
        (SIM, DIALOGUE),
        description="Components whose liveliness token withdrawn ends the task in service "
        "failed (only once they held one).",
    )
    peer_grace_s: dict[str, NonNegativeFloat] = Field(
        default_factory=lambda: {SIM: 0.0, DIALOGUE: 10.0},
        description="World s a watched peer may be gone before it counts as dead: the sim is "
        "on the robot (at once); the dialogue screen may be behind Wi-Fi or a router, whose "
        "short drops delivery rides out.",
    )
    navigation_peer: str = Field(
        SIM, min_length=1, description="Component whose token stands for navigation."
    )
    stop_linger_s: NonNegativeFloat = Field(
        3.0,
        description="Wall s a stopping agent that has just answered requests (the agent "
        "stopped) keeps its session, so a screen whose link was cut at that moment still "
        "recovers those results from the publishers' caches, which end with the process.",
    )
    guide_model: GuideModel | None = Field(None, description="None: the planner's default.")
    params: PlannerParams | None = Field(None, description="None: the planner's defaults.")


def config_from_args(args: argparse.Namespace) -> AgentConfig:
    """AgentConfig from ``--config`` and the options; a bad value is a one-line ValueError."""
    base: dict[str, object] = {}
    try:
        if args.config is not None:
            base = AgentConfig.model_validate_json(Path(args.config).read_bytes()).model_dump()
        base.update(
            time_scale=args.time_scale, queue_size=args.queue_size, max_replans=args.max_replans
        )
        return AgentConfig.model_validate(base)
    except ValidationError as exc:
        raise ValueError(f"bad agent configuration: {condense(exc, where='config')}") from None
