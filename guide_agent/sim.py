"""The simulated world the agent acts in: perception, navigation and gestures over Zenoh.

One robot and one visitor move along navigation-grid paths at their speeds. The visitor stands
still until the robot asks it to follow (``ask_to_follow`` with a ``target``), then walks there
as willingly as its follow policy says; after ``farewell`` it walks off toward its destination.
Simulated time runs ``time_scale`` times faster than the wall clock, so a test runs a whole task
in seconds. Every Zenoh callback only queues the raw sample: the world's state is changed by its
one step thread (a small lock only guards the snapshot other threads may read), and a path
search never runs on a Zenoh thread.

Keys (``guide_msgs.keys``): subscribes to nav/goal, nav/cancel, gesture/point, dialogue/say,
dialogue/request and task/result; publishes perception/human/{visitor}, nav/state (at
``rate_hz``, and at once on every goal change) and gesture/state; holds alive/sim.
"""

from __future__ import annotations

import argparse
import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import zenoh
from pydantic import BaseModel, ConfigDict, Field, field_validator

from guide_agent.options import LEAF_LISTEN, connect_options
from guide_agent.places import PlaceMatcher
from guide_agent.signals import stop_on_signals
from guide_agent.transport import decode, undeclare_all
from guide_msgs.keys import SIM, Keys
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
from svp.errors import SvpError, condense
from svp.models import Point2
from svp.navgrid import NavGrid
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: A visitor with no preset and no explicit model (the planner's defaults).
DEFAULT_EYE_HEIGHT_M = 1.6
DEFAULT_VISITOR_SPEED_MPS = 0.8
#: Where a visitor stands by default: this far from the robot's start, toward +x.
DEFAULT_VISITOR_OFFSET_M = 0.75
#: Loop period used to react to commands between publications (wall seconds).
_MAX_STEP_WALL_S = 0.05


class FollowPolicy(BaseModel):
    """How willingly the visitor follows: always, never, or for that many simulated seconds."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    kind: Literal["always", "never", "stop-after"] = "always"
    after_s: float | None = Field(None, ge=0.0, description="stop-after only: seconds of walking.")

    @classmethod
    def parse(cls, text: str) -> FollowPolicy:
        """``always``, ``never`` or ``stop-after:SECONDS``; ValueError (one line) otherwise."""
        text = text.strip()
        if text in ("always", "never"):
            return cls(kind=text)
        if text.startswith("stop-after:"):
            try:
                seconds = float(text.split(":", 1)[1])
            except ValueError:
                seconds = math.nan
            if not math.isfinite(seconds) or seconds < 0.0:
                raise ValueError(f"--follow {text!r}: SECONDS must be a number >= 0")
            return cls(kind="stop-after", after_s=seconds)
        raise ValueError(f"--follow {text!r}: expected always, never or stop-after:SECONDS")

    def __str__(self) -> str:
        return f"stop-after:{self.after_s:g}" if self.kind == "stop-after" else self.kind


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


# --- motion ---------------------------------------------------------------------------------


@dataclass
class Mover:
    """A body on the floor moving along a polyline at a constant speed; yaw follows the motion."""

    xy: np.ndarray
    yaw: float
    speed_mps: float
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def moving(self) -> bool:
        return len(self.waypoints) > 0

    def go(self, waypoints: np.ndarray) -> None:
        self.waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)

    def stop(self) -> None:
        self.waypoints = np.zeros((0, 2))

    def advance(self, dt_s: float) -> bool:
        """Move ``speed * dt`` along the waypoints; True when the last one was just reached."""
        if not self.moving or dt_s <= 0.0:
            return False
        budget = self.speed_mps * dt_s
        pts = np.vstack([self.xy[None, :], self.waypoints])
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.cumsum(seg_len)
        moving = seg_len > 1e-9
        if cum[-1] <= budget:
            if moving.any():
                last = seg[np.flatnonzero(moving)[-1]]
                self.yaw = math.atan2(last[1], last[0])
            self.xy = pts[-1].copy()
            self.stop()
            return True
        k = int(np.searchsorted(cum, budget, side="right"))  # segment being walked
        before = cum[k - 1] if k > 0 else 0.0
        frac = (budget - before) / seg_len[k]
        self.xy = pts[k] + frac * seg[k]
        self.yaw = math.atan2(seg[k, 1], seg[k, 0])
        self.waypoints = self.waypoints[k:]
        return False


def route_between(navgrid: NavGrid, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
    """Waypoints from start to goal along the grid, exact ends, start excluded.

    Raises ValueError (one line) when the goal is off the grid or unreachable."""
    try:
        path = np.asarray(
            navgrid.path(
                (float(start_xy[0]), float(start_xy[1])), (float(goal_xy[0]), float(goal_xy[1]))
            ),
            dtype=float,
        )
    except ValueError as exc:
        raise ValueError(str(exc).splitlines()[0]) from None
    if path.ndim != 2 or len(path) == 0:
        raise ValueError(
            f"no path from ({start_xy[0]:.2f}, {start_xy[1]:.2f}) to "
            f"({goal_xy[0]:.2f}, {goal_xy[1]:.2f}) on the navigation grid"
        )
    # The grid path runs between cell centres: keep its interior, ride the exact ends.
    return np.vstack([path[1:-1], np.asarray(goal_xy, dtype=float)[None, :]])


# --- the world ------------------------------------------------------------------------------

VisitorMode = Literal["waiting", "following", "stopped", "leaving"]


@dataclass
class _Goal:
    goal_id: str
    yaw: float
    status: Literal["active", "succeeded", "aborted", "canceled"]
    detail: str = ""


@dataclass
class _Gesture:
    gesture_id: str
    ends_at_s: float  # simulated time


class World:
    """Simulated perception, navigation and gestures of one robot and one visitor.

    ``navgrid`` defaults to the scenario's cached grid at ``config.resolution_m``. Bad
    configuration (unknown preset, a start off the grid) is a one-line ValueError here, before
    anything is declared on the session."""

    def __init__(
        self,
        *,
        scenario: Scenario,
        session: zenoh.Session,
        keys: Keys,
        config: WorldConfig,
        navgrid: NavGrid | None = None,
    ) -> None:
        self.scenario = scenario
        self.session = session
        self.keys = keys
        self.config = config
        self.navgrid: NavGrid = (
            navgrid
            if navgrid is not None
            else load_navgrid(scenario, resolution_m=config.resolution_m)
        )
        self.eye_height_m, visitor_speed = visitor_model(scenario, config)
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
            speed_mps=visitor_speed,
        )
        self.visitor_mode: VisitorMode = "waiting"
        self.sim_time_s = 0.0
        self._follow_spent_s = 0.0
        self._destination: str | None = None
        self._places = PlaceMatcher.from_scenario(scenario)
        self._request_id: str | None = None
        self._goal: _Goal | None = None
        self._gesture: _Gesture | None = None
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._handles: list[Any] = []
        self._dispatch: dict[str, tuple[type[BaseModel], Callable[[Any], None]]] = {}
        self._pub_human: zenoh.Publisher | None = None
        self._pub_nav: zenoh.Publisher | None = None
        self._pub_gesture: zenoh.Publisher | None = None
        self._lock = threading.Lock()  # guards the snapshot read by other threads

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Declare publishers, subscribers and the liveliness token; start the step thread."""
        if self._thread is not None:
            return
        k = self.keys
        self._pub_human = self.session.declare_publisher(k.human(self.config.visitor_id))
        self._pub_nav = self.session.declare_publisher(k.nav_state)
        self._pub_gesture = self.session.declare_publisher(k.gesture_state)
        self._dispatch = self._handlers()
        for key in self._dispatch:
            self._handles.append(self.session.declare_subscriber(key, self._on_sample))
        self._handles.append(self.session.liveliness().declare_token(k.alive(SIM)))
        self._thread = threading.Thread(target=self._loop, name="sim-world", daemon=True)
        self._thread.start()
        log.info(
            "sim up: robot at (%.2f, %.2f), visitor %s at (%.2f, %.2f), eye %.2f m, %.2f m/s, "
            "follow %s, time x%g",
            *self.robot.xy,
            self.config.visitor_id,
            *self.visitor.xy,
            self.eye_height_m,
            self.visitor.speed_mps,
            self.config.follow,
            self.config.time_scale,
        )

    def stop(self) -> None:
        """Stop the step thread and undeclare everything (the session stays open)."""
        self._stop.set()
        self._inbox.put(("", b""))  # wake the loop
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        undeclare_all(self._handles)
        for pub in (self._pub_human, self._pub_nav, self._pub_gesture):
            if pub is not None:
                try:
                    pub.undeclare()
                except Exception as exc:
                    log.debug("undeclare failed: %s", exc)
        self._pub_human = self._pub_nav = self._pub_gesture = None

    def __enter__(self) -> World:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    # -- what tests and tools may read ------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """Positions and modes right now (a copy, safe from any thread)."""
        with self._lock:
            return {
                "sim_time_s": self.sim_time_s,
                "robot": (float(self.robot.xy[0]), float(self.robot.xy[1]), self.robot.yaw),
                "visitor": (
                    float(self.visitor.xy[0]),
                    float(self.visitor.xy[1]),
                    self.visitor.yaw,
                ),
                "visitor_mode": self.visitor_mode,
                "destination": self._destination,
                "goal": None if self._goal is None else (self._goal.goal_id, self._goal.status),
            }

    # -- Zenoh side -------------------------------------------------------------------------

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self._inbox.put((str(sample.key_expr), sample.payload.to_bytes()))
        except Exception as exc:  # never let a callback raise into Zenoh
            log.warning("dropped a sample: %s", exc)

    def _loop(self) -> None:
        period_s = 1.0 / self.config.rate_hz
        last_wall = time.monotonic()
        next_publish = last_wall
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = max(0.0, min(next_publish - now, _MAX_STEP_WALL_S))
            try:
                key, payload = self._inbox.get(timeout=timeout)
            except queue.Empty:
                key, payload = "", b""
            if self._stop.is_set():
                break
            now = time.monotonic()
            try:
                self._advance((now - last_wall) * self.config.time_scale)
                last_wall = now
                if key:
                    self._handle(key, payload)
                if now >= next_publish:
                    self._publish_states()
                    next_publish = max(next_publish + period_s, now)
            except Exception:  # the world must keep running whatever happens
                log.exception("sim step failed")

    def _handlers(self) -> dict[str, tuple[type[BaseModel], Callable[[Any], None]]]:
        """What the world listens to: key -> (message model, handler)."""
        k = self.keys
        return {
            k.nav_goal: (NavGoal, self._on_nav_goal),
            k.nav_cancel: (NavCancel, self._on_nav_cancel),
            k.gesture_point: (PointGesture, self._on_point),
            k.gesture_cancel: (GestureCancel, self._on_gesture_cancel),
            k.dialogue_say: (Utterance, self._on_utterance),
            k.dialogue_request: (GuidanceRequest, self._on_request),
            k.task_result: (TaskResult, self._on_task_result),
        }

    def _handle(self, key: str, payload: bytes) -> None:
        log.debug("got %d bytes on %s", len(payload), key)
        entry = self._dispatch.get(key)
        if entry is None:
            return
        model, handler = entry
        message = decode(model, payload, key=key)
        if message is not None:
            handler(message)

    def _publish(self, pub: zenoh.Publisher | None, message: Any) -> None:
        if pub is None:
            return
        try:
            pub.put(message.to_bytes())
        except Exception as exc:  # a closing session
            log.debug("publish failed: %s", exc)

    def _publish_states(self) -> None:
        self._publish(
            self._pub_human,
            HumanState(
                visitor_id=self.config.visitor_id,
                x=float(self.visitor.xy[0]),
                y=float(self.visitor.xy[1]),
                yaw=self.visitor.yaw,
                eye_height_m=self.eye_height_m,
                speed_mps=self.visitor.speed_mps,
                stamp=time.time(),
            ),
        )
        self._publish_nav()

    def _publish_nav(self) -> None:
        g = self._goal
        self._publish(
            self._pub_nav,
            NavState(
                x=float(self.robot.xy[0]),
                y=float(self.robot.xy[1]),
                yaw=self.robot.yaw,
                goal_id=None if g is None else g.goal_id,
                status=None if g is None else g.status,
                detail="" if g is None else g.detail,
                stamp=time.time(),
            ),
        )

    # -- simulation -------------------------------------------------------------------------

    def _advance(self, dt_s: float) -> None:
        with self._lock:
            self.sim_time_s += dt_s
            arrived = self.robot.advance(dt_s)
            if self.visitor_mode == "following":
                walk_s = dt_s
                if self.config.follow.kind == "stop-after":
                    assert self.config.follow.after_s is not None
                    walk_s = min(dt_s, max(0.0, self.config.follow.after_s - self._follow_spent_s))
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
        if arrived and self._goal is not None and self._goal.status == "active":
            self.robot.yaw = self._goal.yaw
            self._goal.status = "succeeded"
            log.info("robot reached goal %s at (%.2f, %.2f)", self._goal.goal_id, *self.robot.xy)
            self._publish_nav()
        if self._gesture is not None and self.sim_time_s >= self._gesture.ends_at_s:
            self._publish(
                self._pub_gesture,
                GestureState(gesture_id=self._gesture.gesture_id, status="succeeded"),
            )
            self._gesture = None

    def _on_nav_goal(self, goal: NavGoal) -> None:
        previous = self._goal
        if previous is not None and previous.status == "active":
            previous.status, previous.detail = "canceled", f"replaced by goal {goal.goal_id}"
            self._publish_nav()
        target = np.array([goal.x, goal.y])
        try:
            if not on_grid(self.navgrid, target):
                raise ValueError(f"goal ({goal.x:.2f}, {goal.y:.2f}) is off the navigation grid")
            waypoints = route_between(self.navgrid, self.robot.xy, target)
        except ValueError as exc:
            with self._lock:
                self.robot.stop()
                self._goal = _Goal(goal.goal_id, goal.yaw, "aborted", str(exc))
            log.info("nav goal %s aborted: %s", goal.goal_id, exc)
            self._publish_nav()
            return
        with self._lock:
            self.robot.go(waypoints)
            self._goal = _Goal(goal.goal_id, goal.yaw, "active")
        log.info("nav goal %s: to (%.2f, %.2f)", goal.goal_id, goal.x, goal.y)
        self._publish_nav()

    def _on_nav_cancel(self, cancel: NavCancel) -> None:
        g = self._goal
        if g is None or g.goal_id != cancel.goal_id:
            log.info("nav cancel for %s ignored: not the current goal", cancel.goal_id)
            return
        if g.status == "active":
            with self._lock:
                self.robot.stop()
                g.status, g.detail = "canceled", "canceled on request"
            log.info("nav goal %s canceled at (%.2f, %.2f)", g.goal_id, *self.robot.xy)
        self._publish_nav()

    def _on_point(self, gesture: PointGesture) -> None:
        if self._gesture is not None:
            self._publish(
                self._pub_gesture,
                GestureState(
                    gesture_id=self._gesture.gesture_id,
                    status="aborted",
                    detail=f"replaced by gesture {gesture.gesture_id}",
                ),
            )
            self._gesture = None
        known = {lm.name for lm in self.scenario.landmarks}
        if gesture.landmark not in known:
            self._publish(
                self._pub_gesture,
                GestureState(
                    gesture_id=gesture.gesture_id,
                    status="aborted",
                    detail=f"unknown landmark {gesture.landmark!r}",
                ),
            )
            return
        self._gesture = _Gesture(gesture.gesture_id, self.sim_time_s + gesture.hold_s)
        log.info("pointing at %s for %.1f s", gesture.landmark, gesture.hold_s)
        self._publish(
            self._pub_gesture, GestureState(gesture_id=gesture.gesture_id, status="active")
        )

    def _on_gesture_cancel(self, cancel: GestureCancel) -> None:
        """The arm drops at once: the gesture ends ``aborted`` with the detail "canceled"."""
        if self._gesture is None or self._gesture.gesture_id != cancel.gesture_id:
            log.info("gesture cancel for %s ignored: not the current gesture", cancel.gesture_id)
            return
        self._gesture = None
        log.info("pointing %s canceled", cancel.gesture_id)
        self._publish(
            self._pub_gesture,
            GestureState(gesture_id=cancel.gesture_id, status="aborted", detail="canceled"),
        )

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
        if policy.kind == "never" or (
            policy.kind == "stop-after"
            and policy.after_s is not None
            and self._follow_spent_s >= policy.after_s
        ):
            log.info("visitor does not follow (%s)", policy)
            return
        target = np.array(utterance.target.as_tuple())
        try:
            waypoints = route_between(self.navgrid, self.visitor.xy, target)
        except ValueError as exc:
            log.info("visitor cannot go to (%.2f, %.2f): %s", *target, exc)
            return
        with self._lock:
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
        with self._lock:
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

    def _on_task_result(self, result: TaskResult) -> None:
        if result.request_id != self._request_id or self.visitor_mode != "leaving":
            return
        # The visitor walked off; the next person in line steps up to the desk.
        with self._lock:
            self.visitor.stop()
            self.visitor.xy = self._visitor_start.copy()
            to_robot = self.robot.xy - self.visitor.xy
            self.visitor.yaw = math.atan2(to_robot[1], to_robot[0])
            self.visitor_mode = "waiting"
        log.info("a new visitor steps up at (%.2f, %.2f)", *self.visitor.xy)
        self._publish_states()


# --- helpers shared with the demo and tests -------------------------------------------------


def load_navgrid(scenario: Scenario, *, resolution_m: float | None) -> NavGrid:
    """The scenario's navigation grid, from the shared cache when there is one."""
    resolution = resolution_m if resolution_m is not None else scenario.spec.grid.resolution_m
    try:
        from svp.cache import load_or_build_grids
    except ImportError:  # the cache module has not landed: build the grid directly
        from svp.navgrid import build_navgrid

        return build_navgrid(scenario, resolution_m=resolution)
    navgrid: NavGrid = load_or_build_grids(scenario, resolution_m=resolution).navgrid
    return navgrid


def visitor_start(navgrid: NavGrid, *, robot_xy: np.ndarray, given: Point2 | None) -> np.ndarray:
    """Where the visitor starts: ``given`` (which must be on the grid), else 0.75 m from the
    robot toward +x, or the free cell nearest that point."""
    if given is not None:
        xy = np.array(given.as_tuple(), dtype=float)
        if not on_grid(navgrid, xy):
            raise ValueError(f"visitor start ({xy[0]:.2f}, {xy[1]:.2f}) is off the navigation grid")
        return xy
    guess = np.asarray(robot_xy, dtype=float) + np.array([DEFAULT_VISITOR_OFFSET_M, 0.0])
    if on_grid(navgrid, guess):
        return guess
    return np.array(navgrid.center_of(*navgrid.nearest_free(*guess)))


def on_grid(navgrid: NavGrid, xy: np.ndarray) -> bool:
    """True when ``xy`` lies in a free cell of the grid."""
    cell = navgrid.cell_of(float(xy[0]), float(xy[1]))
    return cell is not None and bool(navgrid.free[cell])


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


#: Peers that only connect still listen on an ephemeral loopback port, so that peers meeting
#: through one listener connect to each other directly (Zenoh peers do not route for others).


def _point(values: list[float] | None) -> Point2 | None:
    return None if values is None else Point2(x=values[0], y=values[1])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from guide_agent.options import add_zenoh_arguments

    parser.add_argument("scenario", help="a built-in scenario name (mall, lab) or a folder")
    parser.add_argument(
        "--robot-start",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="robot's start (default: the scenario's base)",
    )
    parser.add_argument("--visitor-id", default="visitor", help="id of the simulated visitor")
    parser.add_argument(
        "--visitor-start",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="visitor's start (default: 0.75 m from the robot)",
    )
    parser.add_argument(
        "--visitor-preset",
        metavar="NAME",
        help="a visitor preset of the scenario (e.g. child, adult)",
    )
    parser.add_argument("--eye-height-m", type=float, help="visitor's eye height (default 1.6)")
    parser.add_argument("--visitor-speed-mps", type=float, help="visitor's speed (default 0.8)")
    parser.add_argument(
        "--follow",
        default="always",
        metavar="POLICY",
        help="always | never | stop-after:SECONDS (default always)",
    )
    parser.add_argument(
        "--after-farewell",
        choices=["walk_off", "stay"],
        default="walk_off",
        help="what the visitor does after the farewell (default walk_off)",
    )
    parser.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        metavar="K",
        help="simulated time runs K times faster (default 1)",
    )
    parser.add_argument(
        "--rate-hz", type=float, default=10.0, help="HumanState and NavState rate (default 10)"
    )
    parser.add_argument(
        "--resolution-m",
        type=float,
        default=None,
        help="navigation grid resolution (default: the scenario's)",
    )
    add_zenoh_arguments(parser, default_listen=LEAF_LISTEN)


def config_from_args(args: argparse.Namespace) -> WorldConfig:
    """A WorldConfig from the command line; ValueError (one line) on bad values."""
    from pydantic import ValidationError

    try:
        return WorldConfig(
            robot_start=_point(args.robot_start),
            visitor_id=args.visitor_id,
            visitor_start=_point(args.visitor_start),
            visitor_preset=args.visitor_preset,
            eye_height_m=args.eye_height_m,
            visitor_speed_mps=args.visitor_speed_mps,
            follow=FollowPolicy.parse(args.follow),
            after_farewell=args.after_farewell,
            time_scale=args.time_scale,
            rate_hz=args.rate_hz,
            resolution_m=args.resolution_m,
        )
    except ValidationError as exc:
        raise ValueError(condense(exc, flag=True)) from None


def load_scenario_or_fail(name: str) -> Scenario:
    """Load a scenario; a ScenarioError becomes a ValueError (exit 2 in the CLI)."""
    from svp.scenario import load_scenario

    try:
        return load_scenario(name)
    except SvpError as exc:
        raise ValueError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """``guide-agent sim SCENARIO``: run the world until SIGINT/SIGTERM."""
    from guide_agent.transport import open_session

    config = config_from_args(args)
    scenario = load_scenario_or_fail(args.scenario)
    try:
        navgrid = load_navgrid(scenario, resolution_m=config.resolution_m)
    except SvpError as exc:
        raise ValueError(str(exc)) from None
    keys = Keys(args.robot)
    session = open_session(connect_options(args))
    try:
        world = World(scenario=scenario, session=session, keys=keys, config=config, navgrid=navgrid)
        with stop_on_signals() as stopped:
            world.start()
            try:
                stopped.wait()
            finally:
                world.stop()
    finally:
        session.close()
    return 0
