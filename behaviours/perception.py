"""What the world reports, onto the blackboard, and the visitor as perception reports it
(``perception/human/{visitor_id}``, HumanState): located, following, arrived, lost.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable

from py_trees.common import Status

from behaviours.base import FAILS, WORLD_KEYS, TaskBehaviour
from guide_msgs.messages import GuidanceRequest, HumanState
from svp.models import Pose2

log = logging.getLogger(__name__)

#: No HumanState for this long (world seconds) and the visitor counts as lost: the default of
#: the supervisor the authors drove their planner with (docs/sources.md).
PERCEPTION_LOST_S = 10.0


class WorldToBlackboard(TaskBehaviour):
    """Copy what the world reported onto the blackboard, every tick, before the task ticks (the
    py-trees "topics to blackboard" idiom): navigation, gestures, answers, and the latest
    HumanState of the current request's visitor. Always succeeds."""

    READS = ("request",)
    WRITES = ("visitor", "visitor_seen_at", *WORLD_KEYS)

    def update(self) -> Status:
        heard = self.ctx.port.heard()
        self.bb.set("nav_state", heard.nav_state)
        self.bb.set("nav_state_at", heard.nav_state_at)
        self.bb.set("gestures", heard.gestures)
        self.bb.set("answers", heard.answers)
        self.bb.set("next_answer_seq", heard.next_answer_seq)
        request: GuidanceRequest | None = self.get("request")
        if request is None:
            self.feedback_message = "no visitor"
            return Status.SUCCESS
        seen = heard.humans.get(request.visitor_id)
        if seen is not None:
            self.bb.set("visitor", seen[0])
            self.bb.set("visitor_seen_at", seen[1])
            self.feedback_message = f"visitor at ({seen[0].x:.2f}, {seen[0].y:.2f})"
        return Status.SUCCESS


def visitor_age_s(behaviour: TaskBehaviour) -> float:
    """Wall seconds since the visitor was last perceived (infinite if never)."""
    seen_at: float | None = behaviour.get("visitor_seen_at")
    return math.inf if seen_at is None else behaviour.ctx.now() - seen_at


class WaitForVisitor(TaskBehaviour):
    """Wait until both the visitor and the robot are located (a HumanState and a NavState no
    older than ``fresh_s`` world seconds); planning needs both positions. RUNNING until then:
    the Timeout around it says which one is missing (:meth:`missing`)."""

    READS = ("request", "visitor_seen_at", "nav_state_at")

    def __init__(self, name: str, *, fresh_s: float = PERCEPTION_LOST_S) -> None:
        super().__init__(name)
        self.fresh_s = fresh_s

    def missing(self) -> str:
        """Who is not located ("" when both are)."""
        if visitor_age_s(self) > self.ctx.scaled(self.fresh_s):
            request: GuidanceRequest | None = self.get("request")
            return "the visitor " + (request.visitor_id if request else "?")
        robot_at: float | None = self.get("nav_state_at")
        if robot_at is None or self.ctx.now() - robot_at > self.ctx.scaled(self.fresh_s):
            return "the robot's navigation"
        return ""

    def update(self) -> Status:
        if not self.missing():
            self.feedback_message = "visitor and robot located"
            return Status.SUCCESS
        self.feedback_message = "waiting for perception"
        return Status.RUNNING


class VisitorFollows(TaskBehaviour):
    """Watch the visitor walk to the placement the plan gave them (``plan.visitor``), or to
    ``target`` (a function of the behaviour) when given, e.g. the destination itself.

    Fails (retryable: re-planning from where both are may help) when the visitor is lost by
    perception, walks away (``wander_m`` farther from the target than their closest approach),
    or makes less than ``progress_m`` of progress in ``stall_s``. With ``until_arrived`` it
    succeeds once the visitor is within ``tolerance_m`` of the target (bound it with a
    Timeout); without, it only watches (never succeeds) and is meant to run beside the robot's
    motion.
    """

    READS = ("plan", "visitor", "visitor_seen_at")
    WRITES = FAILS

    def __init__(
        self,
        name: str,
        *,
        until_arrived: bool,
        tolerance_m: float = 0.6,
        progress_m: float = 0.3,
        stall_s: float = 6.0,
        wander_m: float = 2.0,
        lost_s: float = PERCEPTION_LOST_S,
        target: Callable[[TaskBehaviour], Pose2 | None] | None = None,
        reads: Iterable[str] = (),
    ) -> None:
        super().__init__(name, reads=reads)
        self.target = target
        self.until_arrived = until_arrived
        self.tolerance_m = tolerance_m
        self.progress_m = progress_m
        self.stall_s = stall_s
        self.wander_m = wander_m
        self.lost_s = lost_s
        self._best_m = math.inf  # closest approach to the target so far
        self._anchor_m = math.inf  # distance at the last real progress
        self._best_at = 0.0  # when that progress was made

    def initialise(self) -> None:
        now = self.ctx.now()
        self._best_m = math.inf
        self._anchor_m = math.inf
        self._best_at = now

    def update(self) -> Status:
        if self.target is not None:
            target = self.target(self)
        else:
            plan = self.get("plan")
            target = plan.visitor if plan is not None else None
        visitor: HumanState | None = self.get("visitor")
        if target is None:
            return self.fail("no placement for the visitor")
        now = self.ctx.now()
        if visitor is None or visitor_age_s(self) > self.ctx.scaled(self.lost_s):
            return self.fail(f"lost sight of the visitor for {self.lost_s:g} s", retryable=True)
        distance_m = math.hypot(visitor.x - target.x, visitor.y - target.y)
        arrived = distance_m <= self.tolerance_m
        self._best_m = min(self._best_m, distance_m)
        if distance_m < self._anchor_m - self.progress_m or arrived:
            self._anchor_m, self._best_at = distance_m, now  # real progress
        self.feedback_message = f"visitor {distance_m:.2f} m from their placement"
        if arrived and self.until_arrived:
            return Status.SUCCESS
        if distance_m > self._best_m + self.wander_m:
            return self.fail(
                f"the visitor walked away ({distance_m:.1f} m from their placement)", retryable=True
            )
        if not arrived and now - self._best_at > self.ctx.scaled(self.stall_s):
            return self.fail(
                f"the visitor stopped following ({distance_m:.1f} m from their placement)",
                retryable=True,
            )
        return Status.RUNNING
