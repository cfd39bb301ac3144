"""What the bridge keeps between ROS 2 messages, as pure logic (no ROS, no Zenoh, no clock):
which Nav2 goal is ours and how it ends, and the visitor's track.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from guide_msgs.messages import NavStatusLiteral

log = logging.getLogger(__name__)

#: action_msgs/msg/GoalStatus codes.
STATUS_ACCEPTED, STATUS_EXECUTING, STATUS_CANCELING = 1, 2, 3
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6
_RUNNING = (STATUS_ACCEPTED, STATUS_EXECUTING, STATUS_CANCELING)
_TERMINAL: dict[int, NavStatusLiteral] = {
    STATUS_SUCCEEDED: "succeeded",
    STATUS_CANCELED: "canceled",
    STATUS_ABORTED: "aborted",
}

#: Nav2 takes a goal within this long or it never will (wall s).
GOAL_TAKEN_TIMEOUT_S = 5.0
#: How far Nav2's clock may be behind ours when we match a goal by its acceptance time (s).
CLOCK_SKEW_S = 1.0
#: Without a visitor pose for this long while guiding, the visitor's track is stale (wall s).
VISITOR_STALE_S = 5.0
#: A visitor moving at least this fast is walking: their walking speed is measured then.
WALKING_MPS = 0.2
#: Weight of the newest measurement in the walking speed's running mean.
SPEED_SMOOTHING = 0.3


@dataclass(frozen=True)
class GoalReport:
    """How our goal stands now, for NavState."""

    goal_id: str
    status: NavStatusLiteral
    detail: str = ""


@dataclass
class _Goal:
    goal_id: str
    sent_at_s: float
    nav2_id: bytes | None = None
    cancel_wanted: bool = False
    report: GoalReport | None = None


@dataclass
class GoalTracker:
    """Our navigation goal, followed through the action's status array.

    ``sent`` when a NavGoal goes out on ``goal_pose``; ``status`` with each GoalStatusArray
    (as ``{goal id bytes: status code}``); ``tick`` now and then for the goal Nav2 never took.
    Each returns the report that changed (``None`` when nothing did). ``cancel`` returns the
    Nav2 id to cancel, or ``None`` when Nav2 has not taken the goal yet (it is cancelled as
    soon as it has).

    A goal sent on ``goal_pose`` gets no id back: Nav2's BT navigator turns it into an action goal
    of its own. So ours is the first goal id that appears on ``navigate_to_pose/_action/status``
    after we sent it and was not there before; its terminal status is our NavState. A goal that
    appears after ours while ours still runs is someone else's (RViz, a fleet manager): Nav2 has
    pre-empted ours, and the agent hears ``aborted``, whatever Nav2 later says of it.
    """

    taken_timeout_s: float = GOAL_TAKEN_TIMEOUT_S
    _goal: _Goal | None = None
    _replaced: _Goal | None = None  # the goal ours replaced, still cancellable by its id
    _known: dict[bytes, int] = field(default_factory=dict)

    @property
    def report(self) -> GoalReport | None:
        return None if self._goal is None else self._goal.report

    @property
    def nav2_id(self) -> bytes | None:
        return None if self._goal is None else self._goal.nav2_id

    def sent(self, goal_id: str, *, now_s: float) -> GoalReport:
        """A new goal replaces the current one (Nav2 pre-empts its own goal with it)."""
        self._replaced = self._goal
        self._goal = _Goal(goal_id, now_s)
        self._goal.report = GoalReport(goal_id, "active")
        return self._goal.report

    def status(self, statuses: dict[bytes, tuple[int, float]]) -> GoalReport | None:
        """One GoalStatusArray: ``{goal id: (status code, accepted at, wall s)}``."""
        new_ids = [i for i in statuses if i not in self._known]
        self._known.update((i, code) for i, (code, _) in statuses.items())
        goal = self._goal
        if goal is None or _ended(goal):
            return None
        if goal.nav2_id is None:
            taken = [i for i in new_ids if self._could_be_ours(goal, *statuses[i])]
            if not taken:
                return None
            goal.nav2_id = taken[0]
            log.info("goal %s is Nav2 goal %s", goal.goal_id, goal.nav2_id.hex())
            new_ids = [i for i in new_ids if i != goal.nav2_id]
        code = statuses[goal.nav2_id][0] if goal.nav2_id in statuses else None
        others = [i for i in new_ids if statuses[i][0] in _RUNNING]
        if others and code != STATUS_SUCCEEDED:  # Nav2 ends ours as it takes theirs
            return self._end(
                "aborted", f"pre-empted by another navigation goal ({others[0].hex()})"
            )
        if code in _TERMINAL:
            return self._end(_TERMINAL[code], _detail(code))
        return None

    def _could_be_ours(self, goal: _Goal, code: int, accepted_at_s: float) -> bool:
        """New since we sent ours, and running, or ended but accepted after we sent it (the
        status topic keeps only the last array: a quick goal may first show up ended)."""
        if code in _RUNNING:
            return True
        return code in _TERMINAL and accepted_at_s >= goal.sent_at_s - CLOCK_SKEW_S

    def tick(self, *, now_s: float) -> GoalReport | None:
        goal = self._goal
        if goal is None or goal.nav2_id is not None or _ended(goal):
            return None
        if now_s - goal.sent_at_s < self.taken_timeout_s:
            return None
        return self._end(
            "aborted",
            f"Nav2 did not take the goal within {self.taken_timeout_s:g} s "
            "(no new goal on navigate_to_pose/_action/status)",
        )

    def cancel(self, goal_id: str) -> bytes | None:
        """Cancel and goal go on different keys, so the agent's next goal may come first: a
        cancel of the goal it replaced still reaches Nav2 (which has pre-empted it anyway)."""
        replaced = self._replaced
        if replaced is not None and replaced.goal_id == goal_id and replaced.nav2_id is not None:
            return replaced.nav2_id
        goal = self._goal
        if goal is None or goal.goal_id != goal_id or _ended(goal):
            log.info("nav cancel for %s ignored: not a running goal", goal_id)
            return None
        goal.cancel_wanted = True
        return goal.nav2_id

    def cancel_due(self) -> bytes | None:
        """The Nav2 id of a goal cancelled before Nav2 took it, once it has (then forgotten)."""
        goal = self._goal
        if goal is None or not goal.cancel_wanted or goal.nav2_id is None or _ended(goal):
            return None
        goal.cancel_wanted = False
        return goal.nav2_id

    def _end(self, status: NavStatusLiteral, detail: str) -> GoalReport:
        assert self._goal is not None
        self._goal.report = GoalReport(self._goal.goal_id, status, detail)
        log.info("goal %s %s%s", self._goal.goal_id, status, f": {detail}" if detail else "")
        return self._goal.report


def _ended(goal: _Goal) -> bool:
    return goal.report is not None and goal.report.status != "active"


def _detail(code: int) -> str:
    return {STATUS_ABORTED: "Nav2 aborted the goal", STATUS_CANCELED: "Nav2 canceled the goal"}.get(
        code, ""
    )


@dataclass(frozen=True)
class VisitorFix:
    """One accepted visitor pose: where, eye height (None when the z is no eye height), and
    the walking speed measured so far (None until they walked)."""

    x: float
    y: float
    yaw: float
    eye_height_m: float | None
    speed_mps: float | None


@dataclass(frozen=True)
class Dropped:
    """A visitor pose not taken: ``kind`` (frame, non-finite, stale) and a one-line why."""

    kind: str
    line: str


@dataclass
class VisitorTrack:
    """The visitor's poses as a people tracker reports them: validated, their walking speed
    from successive poses, and when the track went stale.

    ``update`` returns the fix, or why the pose was dropped."""

    frame_id: str = "map"
    stale_s: float = VISITOR_STALE_S
    min_eye_height_m: float = 0.3
    max_eye_height_m: float = 2.5
    _last: tuple[float, float, float] | None = None  # x, y, stamp s
    _walking_mps: float | None = None
    last_seen_s: float | None = None

    def update(
        self,
        *,
        frame_id: str,
        x: float,
        y: float,
        z: float,
        yaw: float,
        stamp_s: float,
        now_s: float,
    ) -> VisitorFix | Dropped:
        if frame_id.lstrip("/") != self.frame_id:
            why = f"visitor_pose in frame {frame_id!r}, not {self.frame_id!r}: dropped"
            return Dropped(f"frame {frame_id}", why)
        if not all(math.isfinite(v) for v in (x, y, z, yaw, stamp_s)):
            return Dropped("non-finite", "visitor_pose with a non-finite value: dropped")
        if now_s - stamp_s > self.stale_s:
            why = f"visitor_pose stamped {now_s - stamp_s:.1f} s ago: dropped as stale"
            return Dropped("stale", why)
        self.last_seen_s = now_s
        if self._last is not None:
            last_x, last_y, last_s = self._last
            dt = stamp_s - last_s
            if dt > 1e-3:
                mps = math.hypot(x - last_x, y - last_y) / dt
                if WALKING_MPS <= mps <= 5.0:
                    w = self._walking_mps
                    self._walking_mps = (
                        mps if w is None else (1 - SPEED_SMOOTHING) * w + SPEED_SMOOTHING * mps
                    )
        self._last = (x, y, stamp_s)
        eye = z if self.min_eye_height_m < z < self.max_eye_height_m else None
        return VisitorFix(x=x, y=y, yaw=yaw, eye_height_m=eye, speed_mps=self._walking_mps)

    def stale_for_s(self, now_s: float) -> float | None:
        """Seconds since the last accepted pose (None if none came yet)."""
        return None if self.last_seen_s is None else now_s - self.last_seen_s
