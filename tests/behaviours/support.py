"""Test support: the desk scene and its planner, and for the behaviour tests a scripted peer
playing navigation, gestures and perception and a harness that ticks one behaviour (or a small
tree) on an in-memory port: no sockets (the agent's Zenoh helpers are in
``tests/guide_agent/loopback.py``). The fixtures are in ``tests/conftest.py``."""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import py_trees
import pytest
from py_trees.common import Status

from behaviours.base import TaskContext
from behaviours.decorators import WorldTimeout
from behaviours.perception import WorldToBlackboard
from behaviours.port import InMemoryPort, Outbound
from guide_msgs.messages import (
    GestureState,
    GuidanceRequest,
    HumanState,
    Message,
    NavCancel,
    NavGoal,
    NavState,
    PointGesture,
    TaskResult,
    Utterance,
    VisitorAnswer,
)
from svp.planner import Planner
from svp.scenario import Scenario, load_scenario
from tests.behaviours.scenes import BASE_XY, VISITOR_XY, desk_scene

N = TypeVar("N", bound=py_trees.behaviour.Behaviour)


@dataclass(frozen=True, kw_only=True)
class Desk:
    root: Path
    scenario: Scenario
    planner: Planner


_DESK: Desk | None = None


def shared_desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    """The desk scene with a planner whose grids are built once per test session."""
    global _DESK
    if _DESK is None:
        root = desk_scene(tmp_path_factory.mktemp("desk"))
        scenario = load_scenario(root)
        planner = Planner(scenario, cache_dir=tmp_path_factory.mktemp("svp-cache"))
        planner.grids()
        _DESK = Desk(root=root, scenario=scenario, planner=planner)
    return _DESK


@dataclass(kw_only=True)
class FakePeers:
    """A scripted navigation, gesture and perception peer on an in-memory port.

    It answers commands as they are published and reports on :meth:`step` (the harness steps it
    before every tick, as a world reporting at the tick rate would).
    ``nav_mode``: "succeed" (report succeeded ``nav_delay_s`` after a goal, robot jumps there),
    "abort" (report aborted with a detail) or "hang" (report active forever).
    ``gesture_mode``: "succeed" after hold_s / time_scale, or "hang". The visitor stands at
    ``visitor_xy`` (tests move it). Everything received is recorded; :meth:`stop` silences it
    (the peer died).
    """

    port: InMemoryPort
    visitor_id: str = "visitor"
    robot_xy: tuple[float, float] = BASE_XY
    visitor_xy: tuple[float, float] | None = VISITOR_XY
    eye_height_m: float = 1.6
    nav_mode: str = "succeed"
    nav_delay_s: float = 0.05
    gesture_mode: str = "succeed"
    time_scale: float = 20.0
    goals: list[NavGoal] = field(default_factory=list)
    cancels: list[NavCancel] = field(default_factory=list)
    gestures: list[PointGesture] = field(default_factory=list)
    said: list[Utterance] = field(default_factory=list)
    stopped: bool = False
    _goal: tuple[NavGoal, float, str] | None = None
    _gesture_due: dict[str, float] = field(default_factory=dict)

    def start(self) -> FakePeers:
        self.port.on_publish(self._on_publish)
        return self

    def stop(self) -> None:
        self.stopped = True

    def _on_publish(self, _topic: Outbound, message: Message) -> None:
        if self.stopped:
            return
        now = self.port.clock()
        if isinstance(message, NavGoal):
            self.goals.append(message)
            self._goal = (message, now + self.nav_delay_s, "active")
        elif isinstance(message, NavCancel):
            self.cancels.append(message)
            if self._goal is not None and self._goal[0].goal_id == message.goal_id:
                self._goal = (self._goal[0], 0.0, "canceled")
        elif isinstance(message, PointGesture):
            self.gestures.append(message)
            if self.gesture_mode == "succeed":
                self._gesture_due[message.gesture_id] = now + message.hold_s / self.time_scale
            self.port.hear(GestureState(gesture_id=message.gesture_id, status="active"))
        elif isinstance(message, Utterance):
            self.said.append(message)

    def step(self) -> None:
        """Report as the world does once per tick: the robot, gestures done, the visitor."""
        if self.stopped:
            return
        now = self.port.clock()
        nav = NavState(x=self.robot_xy[0], y=self.robot_xy[1])
        if self._goal is not None:
            goal, due, status = self._goal
            if status == "active" and now >= due and self.nav_mode != "hang":
                if self.nav_mode == "abort":
                    status = "aborted"
                else:
                    status = "succeeded"
                    self.robot_xy = (goal.x, goal.y)
                self._goal = (goal, due, status)
            detail = "goal off the navigation grid" if status == "aborted" else ""
            nav = NavState(
                x=self.robot_xy[0],
                y=self.robot_xy[1],
                goal_id=goal.goal_id,
                status=status,
                detail=detail,
            )
        self.port.hear(nav)
        for gid in [gid for gid, due in self._gesture_due.items() if now >= due]:
            del self._gesture_due[gid]
            self.port.hear(GestureState(gesture_id=gid, status="succeeded"))
        if self.visitor_xy is not None:
            self.port.hear(
                HumanState(
                    visitor_id=self.visitor_id,
                    x=self.visitor_xy[0],
                    y=self.visitor_xy[1],
                    eye_height_m=self.eye_height_m,
                    speed_mps=0.8,
                    stamp=time.time(),
                )
            )


class Harness:
    """Ticks behaviours the way the agent does (the world reports, the first branch copies it
    onto the blackboard, then the behaviour ticks), on an in-memory port: no sockets."""

    def __init__(self, *, desk: Desk, time_scale: float):
        self.port = InMemoryPort()
        self.peers: FakePeers | None = None
        self.executor = ThreadPoolExecutor(max_workers=1)
        self.results: list[TaskResult] = []
        self._set_up: set[int] = set()
        self.ctx = TaskContext(
            port=self.port,
            scenario=desk.scenario,
            planner=desk.planner,
            executor=self.executor,
            namespace=f"/test_{uuid.uuid4().hex[:8]}",
            report=self.results.append,
            time_scale=time_scale,
        )
        self.to_blackboard = self.setup(WorldToBlackboard("World to blackboard"))
        self.bb = py_trees.blackboard.Client(name="test", namespace=self.ctx.namespace)
        self.ticks = 0

    def setup(self, node: N) -> N:
        """``node`` (and its subtree) set up with this harness's context, as the agent's
        ``tree.setup(ctx=...)`` does."""
        if id(node) not in self._set_up:
            py_trees.trees.setup(node, ctx=self.ctx)
            self._set_up.update(id(n) for n in node.iterate())
        return node

    def set(self, key: str, value: object) -> None:
        self.bb.register_key(key=key, access=py_trees.common.Access.WRITE)
        self.bb.set(key, value)

    def get(self, key: str) -> Any:
        self.bb.register_key(key=key, access=py_trees.common.Access.READ)
        return self.bb.get(key)

    def request(self, destination: str = "office", visitor_id: str = "visitor") -> GuidanceRequest:
        req = GuidanceRequest(
            request_id=f"r-{uuid.uuid4().hex[:6]}", visitor_id=visitor_id, destination=destination
        )
        self.set("request", req)
        return req

    def answer(self, request_id: str, act: str) -> None:
        """The visitor answers (as the dialogue would report it)."""
        self.port.hear(VisitorAnswer.model_validate({"request_id": request_id, "act": act}))

    def refresh(self) -> None:
        """The world reports and the blackboard learns it (what precedes every tick)."""
        if self.peers is not None:
            self.peers.step()
        self.to_blackboard.tick_once()

    def tick(self, node: py_trees.behaviour.Behaviour) -> Status:
        self.setup(node)
        self.refresh()
        node.tick_once()
        self.ticks += 1
        return node.status

    def run(
        self,
        node: py_trees.behaviour.Behaviour,
        *,
        until: Callable[[], bool] | None = None,
        guard_s: float = 10.0,
        period_s: float = 0.01,
    ) -> Status:
        """Tick until the node finishes (or ``until()`` holds); ``guard_s`` only stops a hung
        test, it is not a timing assertion."""
        give_up = time.monotonic() + guard_s
        while True:
            status = self.tick(node)
            if (until is not None and until()) or (until is None and status != Status.RUNNING):
                return status
            if time.monotonic() > give_up:
                return status
            time.sleep(period_s)

    def wait_for(self, predicate: Callable[[], bool], guard_s: float = 5.0) -> bool:
        give_up = time.monotonic() + guard_s
        while time.monotonic() < give_up:
            self.refresh()
            if predicate():
                return True
            time.sleep(0.01)
        return predicate()

    def within(
        self, child: py_trees.behaviour.Behaviour, duration_s: float, reason: str, **kw: Any
    ) -> WorldTimeout:
        """``child`` under the task's WorldTimeout (world seconds unless told otherwise)."""
        return WorldTimeout(
            f"Within {duration_s:g} s", child=child, duration_s=duration_s, reason=reason, **kw
        )

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)
