"""Test support for the agent's tests: Zenoh sessions on loopback, the desk scene and its
planner, a scripted peer playing navigation, gestures and perception, and a harness that ticks
one behaviour (or a small tree) with a real :class:`behaviours.zenoh_io.Bus`. The fixtures are
in ``conftest.py``."""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
import pytest
import zenoh
from py_trees.common import Status

from behaviours.base import TaskContext
from behaviours.zenoh_io import Bus
from guide_agent.transport import ZenohOptions, decode, free_port, open_session
from guide_msgs.keys import Keys
from guide_msgs.messages import (
    GestureState,
    GuidanceRequest,
    HumanState,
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


class Net:
    """A hub session on a free loopback port and peers connected to it; all closed at the end."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self._sessions: list[zenoh.Session] = []
        self.hub = self._open(ZenohOptions(listen=(self.endpoint,)))

    def _open(self, options: ZenohOptions) -> zenoh.Session:
        s = open_session(options)
        self._sessions.append(s)
        return s

    def peer(self) -> zenoh.Session:
        return self._open(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(self.endpoint,)))

    def close(self) -> None:
        for s in reversed(self._sessions):
            try:
                s.close()
            except Exception:
                pass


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
    """A scripted navigation, gesture and perception peer (one session, its own thread).

    ``nav_mode``: "succeed" (report succeeded ``nav_delay_s`` after a goal, robot jumps there),
    "abort" (report aborted with a detail) or "hang" (report active forever).
    ``gesture_mode``: "succeed" after hold_s / time_scale, or "hang". The visitor stands at
    ``visitor_xy`` (tests move it). Everything received is recorded.
    """

    session: zenoh.Session
    keys: Keys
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
    _goal: tuple[NavGoal, float, str] | None = None
    _gesture_due: dict[str, float] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _stop: threading.Event = field(default_factory=threading.Event)
    _handles: list[Any] = field(default_factory=list)
    _thread: threading.Thread | None = None

    def start(self) -> FakePeers:
        k, s = self.keys, self.session
        self._handles += [
            s.declare_subscriber(k.nav_goal, self._on_goal),
            s.declare_subscriber(k.nav_cancel, self._on_cancel),
            s.declare_subscriber(k.gesture_point, self._on_point),
            s.declare_subscriber(k.dialogue_say, self._on_say),
        ]
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for h in self._handles:
            h.undeclare()
        self._handles.clear()

    def _on_goal(self, sample: zenoh.Sample) -> None:
        goal = decode(NavGoal, sample.payload.to_bytes(), key="goal")
        if goal is not None:
            with self._lock:
                self.goals.append(goal)
                self._goal = (goal, time.monotonic() + self.nav_delay_s, "active")

    def _on_cancel(self, sample: zenoh.Sample) -> None:
        cancel = decode(NavCancel, sample.payload.to_bytes(), key="cancel")
        if cancel is not None:
            with self._lock:
                self.cancels.append(cancel)
                if self._goal is not None and self._goal[0].goal_id == cancel.goal_id:
                    self._goal = (self._goal[0], 0.0, "canceled")

    def _on_point(self, sample: zenoh.Sample) -> None:
        g = decode(PointGesture, sample.payload.to_bytes(), key="point")
        if g is not None:
            with self._lock:
                self.gestures.append(g)
                if self.gesture_mode == "succeed":
                    self._gesture_due[g.gesture_id] = time.monotonic() + g.hold_s / self.time_scale
            self.session.put(
                self.keys.gesture_state,
                GestureState(gesture_id=g.gesture_id, status="active").to_bytes(),
            )

    def _on_say(self, sample: zenoh.Sample) -> None:
        u = decode(Utterance, sample.payload.to_bytes(), key="say")
        if u is not None:
            with self._lock:
                self.said.append(u)

    def _loop(self) -> None:
        k, s = self.keys, self.session
        while not self._stop.wait(0.02):
            now = time.monotonic()
            with self._lock:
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
                done = [gid for gid, due in self._gesture_due.items() if now >= due]
                for gid in done:
                    del self._gesture_due[gid]
                visitor = self.visitor_xy
            s.put(k.nav_state, nav.to_bytes())
            for gid in done:
                s.put(k.gesture_state, GestureState(gesture_id=gid, status="succeeded").to_bytes())
            if visitor is not None:
                human = HumanState(
                    visitor_id=self.visitor_id,
                    x=visitor[0],
                    y=visitor[1],
                    eye_height_m=self.eye_height_m,
                    speed_mps=0.8,
                    stamp=time.time(),
                )
                s.put(k.human(self.visitor_id), human.to_bytes())


class Harness:
    """Ticks behaviours the way the agent does (poll the bus, then tick), for unit tests."""

    def __init__(self, *, session: zenoh.Session, keys: Keys, desk: Desk, time_scale: float):
        self.bus = Bus(session=session, keys=keys)
        self.bus.open()
        self.executor = ThreadPoolExecutor(max_workers=1)
        self.results: list[TaskResult] = []
        self.ctx = TaskContext(
            bus=self.bus,
            scenario=desk.scenario,
            planner=desk.planner,
            executor=self.executor,
            namespace=f"/test_{uuid.uuid4().hex[:8]}",
            report=self.results.append,
            time_scale=time_scale,
        )
        self.bb = py_trees.blackboard.Client(name="test", namespace=self.ctx.namespace)
        self.ticks = 0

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

    def tick(self, node: py_trees.behaviour.Behaviour) -> Status:
        self.bus.poll()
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
            self.bus.poll()
            if predicate():
                return True
            time.sleep(0.01)
        return predicate()

    def wait_connected(self, guard_s: float = 5.0) -> bool:
        """Until the peers are heard (NavState) and hear us (their subscriptions match)."""
        k = self.bus.keys
        return self.wait_for(
            lambda: (
                self.bus.nav_state is not None
                and all(self.bus.heard_by_someone(key) for key in (k.nav_goal, k.gesture_point))
            ),
            guard_s=guard_s,
        )

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.bus.close()


def answer(session: zenoh.Session, keys: Keys, request_id: str, act: str) -> None:
    reply = VisitorAnswer.model_validate({"request_id": request_id, "act": act})
    session.put(keys.dialogue_answer, reply.to_bytes())


class Recorder:
    """Everything published under the robot's prefix, in arrival order (key suffix, JSON)."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self._lock = threading.Lock()
        self.records: list[tuple[str, Any]] = []
        self._sub = session.declare_subscriber(f"{keys.prefix}/**", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)[len(self.keys.prefix) + 1 :]
        try:
            data = json.loads(sample.payload.to_bytes())
        except ValueError:
            data = None
        with self._lock:
            self.records.append((key, data))

    def on(self, key: str) -> list[Any]:
        with self._lock:
            return [d for k, d in self.records if k == key]

    def wait_for(self, predicate: Callable[[Recorder], bool], guard_s: float = 10.0) -> bool:
        give_up = time.monotonic() + guard_s
        while time.monotonic() < give_up:
            if predicate(self):
                return True
            time.sleep(0.01)
        return predicate(self)

    def close(self) -> None:
        self._sub.undeclare()
