"""The simulated world as a pure state machine: one robot, one visitor, goals and gestures."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from guide_agent.places import PlaceMatcher
from guide_agent.sim.config import WorldConfig, load_navgrid, visitor_model
from guide_agent.sim.motion import Mover, on_grid, route_between, visitor_start
from guide_msgs.messages import (
    GestureCancel,
    GestureState,
    GuidanceRequest,
    HumanState,
    NavCancel,
    NavGoal,
    NavState,
    PointGesture,
    TaskResult,
    Utterance,
)
from svp.errors import SvpError
from svp.navgrid import NavGrid
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Which of the robot's keys (a ``Keys`` attribute) a message goes on; ``human`` is the
#: configured visitor's ``perception/human/{visitor_id}``.
Topic = Literal["human", "nav_state", "gesture_state"]
#: What the world consumes.
Incoming = (
    NavGoal | NavCancel | PointGesture | GestureCancel | Utterance | GuidanceRequest | TaskResult
)
INCOMING_TYPES = (
    NavGoal,
    NavCancel,
    PointGesture,
    GestureCancel,
    Utterance,
    GuidanceRequest,
    TaskResult,
)
VisitorMode = Literal["waiting", "following", "stopped", "leaving"]


@dataclass(frozen=True)
class Outgoing:
    """One message the world says, and the key it goes on."""

    topic: Topic
    message: HumanState | NavState | GestureState


@dataclass
class _Goal:
    goal_id: str
    yaw: float
    status: Literal["active", "succeeded", "aborted", "canceled"]
    detail: str = ""


@dataclass
class _Gesture:
    gesture_id: str
    ends_at_s: float  # world time


class SimWorld:
    """Simulated perception, navigation and gestures of one robot and one visitor.

    ``navgrid`` defaults to the scenario's cached grid at ``config.resolution_m``. Bad
    configuration (unknown preset, a start off the grid) is a one-line ValueError here.

    No Zenoh, no threads, no clock: time only passes through ``step(dt_s)``, and every message in
    (``handle``) or step out returns the messages it causes, each naming the key it goes on. So the
    node that serves it over Zenoh stays thin, and tests drive it step by step.

    The visitor stands still until the robot asks it to follow (``ask_to_follow`` with a
    ``target``), then walks there as willingly as its follow policy says; after ``farewell`` it
    walks off toward its destination. HumanState and NavState go out every ``time_scale / rate_hz``
    world seconds (``rate_hz`` per wall second), NavState also at once on every goal change.
    Messages carry no stamp: the node stamps them with its clock when it publishes them.
    """

    def __init__(
        self, *, scenario: Scenario, config: WorldConfig, navgrid: NavGrid | None = None
    ) -> None:
        self.scenario = scenario
        self.config = config
        self.navgrid: NavGrid = (
            navgrid
            if navgrid is not None
            else load_navgrid(scenario, resolution_m=config.resolution_m)
        )
        self.eye_height_m, visitor_speed_mps = visitor_model(scenario, config)
        robot_xy = np.array((config.robot_start or scenario.base).as_tuple(), dtype=float)
        if not on_grid(self.navgrid, robot_xy):
            raise ValueError(
                f"robot start ({robot_xy[0]:.2f}, {robot_xy[1]:.2f}) is off the navigation grid"
            )
        self._visitor_start = visitor_start(
            self.navgrid, robot_xy=robot_xy, given=config.visitor_start
        )
        to_robot = robot_xy - self._visitor_start
        self.robot = Mover(xy=robot_xy, yaw=0.0, speed_mps=config.robot_speed_mps)
        self.visitor = Mover(
            xy=self._visitor_start.copy(),
            yaw=math.atan2(to_robot[1], to_robot[0]),
            speed_mps=visitor_speed_mps,
        )
        self.visitor_mode: VisitorMode = "waiting"
        self.sim_time_s = 0.0
        #: HumanState and NavState every this many world seconds (rate_hz is per wall second).
        self.state_period_s = config.time_scale / config.rate_hz
        self._next_states_s = 0.0  # the first step reports at once
        self._follow_spent_s = 0.0
        self._destination: str | None = None
        self._places = PlaceMatcher.from_scenario(scenario)
        self._request_id: str | None = None
        self._goal: _Goal | None = None
        self._gesture: _Gesture | None = None

    # -- what the node and tests read -------------------------------------------------------

    @property
    def until_states_s(self) -> float:
        """World seconds until the next periodic HumanState and NavState (0 when due)."""
        return max(0.0, self._next_states_s - self.sim_time_s)

    def snapshot(self) -> dict[str, Any]:
        """Positions and modes right now, as plain values."""
        return {
            "sim_time_s": self.sim_time_s,
            "robot": (float(self.robot.xy[0]), float(self.robot.xy[1]), self.robot.yaw),
            "visitor": (float(self.visitor.xy[0]), float(self.visitor.xy[1]), self.visitor.yaw),
            "visitor_mode": self.visitor_mode,
            "destination": self._destination,
            "goal": None if self._goal is None else (self._goal.goal_id, self._goal.status),
        }

    # -- time -------------------------------------------------------------------------------

    def step(self, dt_s: float) -> list[Outgoing]:
        """Advance ``dt_s`` world seconds: what arrived or ended, then the periodic states."""
        if not dt_s >= 0.0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s}")
        out: list[Outgoing] = []
        self.sim_time_s += dt_s
        arrived = self.robot.advance(dt_s)
        self._move_visitor(dt_s)
        if arrived and self._goal is not None and self._goal.status == "active":
            self.robot.yaw = self._goal.yaw
            self._goal.status = "succeeded"
            log.info("robot reached goal %s at (%.2f, %.2f)", self._goal.goal_id, *self.robot.xy)
            out.append(self._nav())
        if self._gesture is not None and self.sim_time_s >= self._gesture.ends_at_s:
            out.append(_gesture(self._gesture.gesture_id, "succeeded"))
            self._gesture = None
        if self.sim_time_s >= self._next_states_s:
            out += self._states()
            self._next_states_s = max(self._next_states_s + self.state_period_s, self.sim_time_s)
        return out

    def _move_visitor(self, dt_s: float) -> None:
        if self.visitor_mode == "following":
            walk_s = self.config.follow.walk_s(dt_s, spent_s=self._follow_spent_s)
            self._follow_spent_s += walk_s
            if self.visitor.advance(walk_s):
                self.visitor_mode = "waiting"
                log.info("visitor reached (%.2f, %.2f)", *self.visitor.xy)
            elif walk_s < dt_s:
                self.visitor.stop()
                self.visitor_mode = "stopped"
                log.info(
                    "visitor stops following at (%.2f, %.2f) after %.1f s",
                    *self.visitor.xy,
                    self._follow_spent_s,
                )
        elif self.visitor_mode == "leaving":
            self.visitor.advance(dt_s)

    # -- messages in ------------------------------------------------------------------------

    def handle(self, message: Incoming) -> list[Outgoing]:
        """Apply one decoded message; the messages it causes, in order."""
        if isinstance(message, NavGoal):
            return self._on_nav_goal(message)
        if isinstance(message, NavCancel):
            return self._on_nav_cancel(message)
        if isinstance(message, PointGesture):
            return self._on_point(message)
        if isinstance(message, GestureCancel):
            return self._on_gesture_cancel(message)
        if isinstance(message, Utterance):
            self._on_utterance(message)
            return []
        if isinstance(message, GuidanceRequest):
            self._on_request(message)
            return []
        return self._on_task_result(message)

    def _on_nav_goal(self, goal: NavGoal) -> list[Outgoing]:
        out: list[Outgoing] = []
        previous = self._goal
        if previous is not None and previous.status == "active":
            previous.status, previous.detail = "canceled", f"replaced by goal {goal.goal_id}"
            out.append(self._nav())
        target = np.array([goal.x, goal.y])
        try:
            if not on_grid(self.navgrid, target):
                raise ValueError(f"goal ({goal.x:.2f}, {goal.y:.2f}) is off the navigation grid")
            waypoints = route_between(self.navgrid, self.robot.xy, target)
        except ValueError as exc:
            self.robot.stop()
            self._goal = _Goal(goal.goal_id, goal.yaw, "aborted", str(exc))
            log.info("nav goal %s aborted: %s", goal.goal_id, exc)
            return [*out, self._nav()]
        self.robot.go(waypoints)
        self._goal = _Goal(goal.goal_id, goal.yaw, "active")
        log.info("nav goal %s: to (%.2f, %.2f)", goal.goal_id, goal.x, goal.y)
        return [*out, self._nav()]

    def _on_nav_cancel(self, cancel: NavCancel) -> list[Outgoing]:
        g = self._goal
        if g is None or g.goal_id != cancel.goal_id:
            log.info("nav cancel for %s ignored: not the current goal", cancel.goal_id)
            return []
        if g.status == "active":
            self.robot.stop()
            g.status, g.detail = "canceled", "canceled on request"
            log.info("nav goal %s canceled at (%.2f, %.2f)", g.goal_id, *self.robot.xy)
        return [self._nav()]

    def _on_point(self, gesture: PointGesture) -> list[Outgoing]:
        out: list[Outgoing] = []
        if self._gesture is not None:
            detail = f"replaced by gesture {gesture.gesture_id}"
            out.append(_gesture(self._gesture.gesture_id, "aborted", detail))
            self._gesture = None
        known = {lm.name for lm in self.scenario.landmarks}
        if gesture.landmark not in known:
            detail = f"unknown landmark {gesture.landmark!r}"
            return [*out, _gesture(gesture.gesture_id, "aborted", detail)]
        self._gesture = _Gesture(gesture.gesture_id, self.sim_time_s + gesture.hold_s)
        log.info("pointing at %s for %.1f s", gesture.landmark, gesture.hold_s)
        return [*out, _gesture(gesture.gesture_id, "active")]

    def _on_gesture_cancel(self, cancel: GestureCancel) -> list[Outgoing]:
        """The arm drops at once: the gesture ends ``aborted`` with the detail "canceled"."""
        if self._gesture is None or self._gesture.gesture_id != cancel.gesture_id:
            log.info("gesture cancel for %s ignored: not the current gesture", cancel.gesture_id)
            return []
        self._gesture = None
        log.info("pointing %s canceled", cancel.gesture_id)
        return [_gesture(cancel.gesture_id, "aborted", "canceled")]

    def _on_utterance(self, utterance: Utterance) -> None:
        if utterance.act == "ask_to_follow":
            self._ask_to_follow(utterance)
        elif utterance.act == "farewell" and self.config.after_farewell == "walk_off":
            self._walk_off()

    def _ask_to_follow(self, utterance: Utterance) -> None:
        if utterance.target is None:
            log.info("ask_to_follow without a target: the visitor does not know where to go")
            return
        policy = self.config.follow
        if not policy.willing(spent_s=self._follow_spent_s):
            log.info("visitor does not follow (%s)", policy)
            return
        target = np.array(utterance.target.as_tuple())
        try:
            waypoints = route_between(self.navgrid, self.visitor.xy, target)
        except ValueError as exc:
            log.info("visitor cannot go to (%.2f, %.2f): %s", *target, exc)
            return
        self.visitor.go(waypoints)
        self.visitor_mode = "following"
        log.info("visitor follows to (%.2f, %.2f)", *target)

    def _walk_off(self) -> None:
        if self._destination is None:
            return
        try:
            position = self.scenario.destination(self._destination).position
        except SvpError:
            return
        try:
            # a destination off the map: walk to where the visitor leaves the grid (§V-A)
            here = (float(self.visitor.xy[0]), float(self.visitor.xy[1]))
            target = np.array(self.navgrid.exit_point(*position, from_xy=here))
            waypoints = route_between(self.navgrid, self.visitor.xy, target)
        except (SvpError, ValueError) as exc:
            log.info("visitor stays: no way to %s: %s", self._destination, exc)
            return
        self.visitor.go(waypoints)
        self.visitor_mode = "leaving"
        log.info("visitor walks off toward %s", self._destination)

    def _on_request(self, request: GuidanceRequest) -> None:
        if request.visitor_id != self.config.visitor_id:
            return  # another visitor's request: this one keeps doing what it does
        # the visitor's words, as the agent reads them (a typo still names a place)
        self._destination = self._places.match(request.destination).destination
        self._request_id = request.request_id
        self._follow_spent_s = 0.0
        if self.visitor_mode in ("stopped",):
            self.visitor_mode = "waiting"

    def _on_task_result(self, result: TaskResult) -> list[Outgoing]:
        if result.request_id != self._request_id or self.visitor_mode != "leaving":
            return []
        # The visitor walked off; the next person in line steps up to the desk.
        self.visitor.stop()
        self.visitor.xy = self._visitor_start.copy()
        to_robot = self.robot.xy - self.visitor.xy
        self.visitor.yaw = math.atan2(to_robot[1], to_robot[0])
        self.visitor_mode = "waiting"
        log.info("a new visitor steps up at (%.2f, %.2f)", *self.visitor.xy)
        return self._states()

    # -- messages out -----------------------------------------------------------------------

    def _states(self) -> list[Outgoing]:
        human = HumanState(
            visitor_id=self.config.visitor_id,
            x=float(self.visitor.xy[0]),
            y=float(self.visitor.xy[1]),
            yaw=self.visitor.yaw,
            eye_height_m=self.eye_height_m,
            speed_mps=self.visitor.speed_mps,
        )
        return [Outgoing("human", human), self._nav()]

    def _nav(self) -> Outgoing:
        g = self._goal
        nav = NavState(
            x=float(self.robot.xy[0]),
            y=float(self.robot.xy[1]),
            yaw=self.robot.yaw,
            goal_id=None if g is None else g.goal_id,
            status=None if g is None else g.status,
            detail="" if g is None else g.detail,
        )
        return Outgoing("nav_state", nav)


def _gesture(
    gesture_id: str, status: Literal["active", "succeeded", "aborted"], detail: str = ""
) -> Outgoing:
    return Outgoing(
        "gesture_state", GestureState(gesture_id=gesture_id, status=status, detail=detail)
    )
