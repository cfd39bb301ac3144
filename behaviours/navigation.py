"""Moving the robot: NavGoal out, NavState in, NavCancel when pre-empted or timed out."""

from __future__ import annotations

import logging
import math
import uuid
from collections.abc import Callable, Iterable

from py_trees.common import Status

from behaviours.base import FAILS, TaskBehaviour
from behaviours.port import Outbound
from guide_msgs.messages import NavCancel, NavGoal, NavState
from svp.models import Pose2

log = logging.getLogger(__name__)

#: Longest one navigation goal may take before it is cancelled (world seconds; the WorldTimeout
#: around a MoveTo).
NAV_TIMEOUT_S = 60.0
#: Navigation that has not reported for this long is taken for dead (world seconds).
NAV_SILENCE_S = 10.0

Target = Callable[[TaskBehaviour], Pose2 | None]


def navigation_silent(behaviour: TaskBehaviour, silence_s: float = NAV_SILENCE_S) -> bool:
    """True when no NavState arrived for ``silence_s`` world seconds (or ever)."""
    at: float | None = behaviour.get("nav_state_at")
    return at is None or behaviour.ctx.now() - at > behaviour.ctx.scaled(silence_s)


def navigation_down(behaviour: TaskBehaviour) -> bool:
    """True when the navigation peer held a liveliness token and has withdrawn it: no goal
    will ever be reached, so nothing should wait for one."""
    return behaviour.ctx.peer_down(behaviour.ctx.navigation_peer)


def robot_distance_m(behaviour: TaskBehaviour, target: Pose2 | None) -> float:
    """Straight-line distance from the robot's last reported pose to ``target`` (inf if unknown)."""
    nav: NavState | None = behaviour.get("nav_state")
    if nav is None or target is None:
        return math.inf
    return math.hypot(nav.x - target.x, nav.y - target.y)


class MoveTo(TaskBehaviour):
    """Drive the robot to ``target(self)`` and wait until navigation reports ``succeeded``.

    Fails when navigation reports ``aborted`` or ``canceled`` (with its detail), falls silent
    for ``silence_s`` or withdraws its liveliness token; it leaves the robot stopped (NavCancel
    on silence, death and pre-emption, which is also what a
    :class:`behaviours.decorators.WorldTimeout` around it does: wrap it in one, ``NAV_TIMEOUT_S``
    by default).

    This is the action-client pattern of py_trees_ros (send the goal in ``initialise``, watch
    its feedback in ``update``, cancel it in ``terminate`` when pre-empted) over this project's
    Zenoh navigation keys.
    """

    READS = ("nav_state", "nav_state_at")
    WRITES = FAILS

    def __init__(
        self,
        name: str,
        *,
        target: Target,
        silence_s: float = NAV_SILENCE_S,
        reads: Iterable[str] = (),
    ) -> None:
        super().__init__(name, reads=reads)
        self.target = target
        self.silence_s = silence_s
        self.goal_id: str | None = None

    def initialise(self) -> None:
        self.goal_id = None
        pose = self.target(self)
        if pose is None:
            return
        self.goal_id = f"goal-{uuid.uuid4().hex[:12]}"
        goal = NavGoal(goal_id=self.goal_id, x=pose.x, y=pose.y, yaw=pose.yaw)
        self.ctx.port.publish(Outbound.NAV_GOAL, goal)
        self.feedback_message = f"driving to ({pose.x:.2f}, {pose.y:.2f})"
        log.info("nav goal %s -> (%.2f, %.2f)", self.goal_id, pose.x, pose.y)

    def update(self) -> Status:
        if self.goal_id is None:
            return self.fail("no pose to drive to")
        nav: NavState | None = self.get("nav_state")
        if nav is not None and nav.goal_id == self.goal_id:
            if nav.status == "succeeded":
                self.feedback_message = f"arrived at ({nav.x:.2f}, {nav.y:.2f})"
                return Status.SUCCESS
            if nav.status in ("aborted", "canceled"):
                detail = f": {nav.detail}" if nav.detail else ""
                return self.fail(f"navigation {nav.status}{detail}")
        if navigation_down(self):
            self._cancel("navigation died")
            return self.fail(f"navigation is down (the {self.ctx.navigation_peer} died)")
        if navigation_silent(self, self.silence_s):
            self._cancel("navigation silent")
            return self.fail(f"navigation has not reported for {self.silence_s:g} s")
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.was_running(new_status):
            self._cancel("pre-empted")

    def _cancel(self, why: str) -> None:
        if self.goal_id is None:
            return
        self.ctx.port.publish(Outbound.NAV_CANCEL, NavCancel(goal_id=self.goal_id))
        log.info("nav goal %s cancelled (%s)", self.goal_id, why)
        self.goal_id = None
