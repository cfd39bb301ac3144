"""A robot on Wi-Fi loses nothing: the dialogue is a client of a Zenoh router that dies and comes
back, the agent and the sim are peers on the robot (INTERFACES.md, "Delivery").

All on loopback, with real sessions: the router is zenoh-python in router mode, closed and
opened again on the same port. The oracles are what each side saw: a recorder on the robot's
side of the link, and the dialogue's own transcript and results."""

from __future__ import annotations

import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh

from guide_agent.agent import GuideAgent
from guide_agent.config import AgentConfig
from guide_agent.delivery import reliable_publisher, reliable_subscriber
from guide_agent.dialogue import ScriptedDialogue
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.node import World
from guide_agent.transport import ZenohOptions, decode, free_port, open_session
from guide_msgs.keys import Keys
from guide_msgs.messages import GuidanceRequest, TaskResult
from svp.models import Point2
from tests.behaviours.scenes import VISITOR_XY
from tests.behaviours.support import Desk, Recorder, shared_desk

#: Slow enough that a 4 s outage is shorter than the 15 s answer wait (7.5 s wall).
TIME_SCALE = 2.0
OUTAGE_S = 4.0
#: A task must end this soon after the link is back (the issue's bound).
BACK_WITHIN_S = 10.0


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


class Site:
    """The robot (agent and sim as peers, a recorder beside them) and a router that remote
    screens reach it through; the router can be killed and started again on its port."""

    def __init__(self, *, desk: Desk, time_scale: float = TIME_SCALE) -> None:
        self.keys = Keys(f"wifi{uuid.uuid4().hex[:6]}")
        self.router_endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.agent_endpoint = f"tcp/127.0.0.1:{free_port()}"
        self._sessions: list[zenoh.Session] = []
        self.router: zenoh.Session | None = None
        self.start_router()
        self.agent_session = self._open(
            ZenohOptions(listen=(self.agent_endpoint,), connect=(self.router_endpoint,))
        )
        robot_side = ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(self.agent_endpoint,))
        self.recorder = Recorder(self._open(robot_side), self.keys)
        self.world = World(
            scenario=desk.scenario,
            session=self._open(robot_side),
            keys=self.keys,
            config=WorldConfig(
                time_scale=time_scale,
                visitor_start=Point2(x=VISITOR_XY[0], y=VISITOR_XY[1]),
                rate_hz=20.0,
            ),
            navgrid=desk.planner.grids().navgrid,
        )
        self.agent = GuideAgent(
            scenario=desk.scenario,
            session=self.agent_session,
            keys=self.keys,
            planner=desk.planner,
            config=AgentConfig(time_scale=time_scale, tick_period_s=0.02),
        )
        self.world.start()
        self.agent.start()
        self.dialogues: list[ScriptedDialogue] = []
        assert wait_until(lambda: self.agent.bus.nav_state is not None), "no sim"

    def _open(self, options: ZenohOptions) -> zenoh.Session:
        session = open_session(options)
        self._sessions.append(session)
        return session

    def start_router(self) -> None:
        self.router = open_session(ZenohOptions(listen=(self.router_endpoint,), mode="router"))

    def kill_router(self) -> None:
        assert self.router is not None
        self.router.close()
        self.router = None

    def client(self, endpoint: str | None = None) -> zenoh.Session:
        """A remote screen's session: a client of the router (or of ``endpoint``)."""
        return self._open(
            ZenohOptions(listen=(), connect=(endpoint or self.router_endpoint,), mode="client")
        )

    def ask(
        self, requests: list[str], *, answers: list[str] | None = None, endpoint: str | None = None
    ) -> ScriptedDialogue:
        dialogue = ScriptedDialogue(
            session=self.client(endpoint),
            keys=self.keys,
            requests=requests,
            answers=answers or [],
            agent_wait_s=20.0,
        )
        self.dialogues.append(dialogue)
        dialogue.start()
        return dialogue

    def phase_reached(self, phase: str) -> Callable[[], bool]:
        return lambda: any(s["phase"] == phase for s in self.recorder.on("task/status"))

    def results_for(self, request_id: str) -> list[dict[str, Any]]:
        return [r for r in self.recorder.on("task/result") if r["request_id"] == request_id]

    def close(self) -> None:
        for d in self.dialogues:
            d.stop()
        self.agent.stop()
        self.world.stop()
        self.recorder.close()
        for s in reversed(self._sessions):
            try:
                s.close()
            except Exception:
                pass
        if self.router is not None:
            self.router.close()


def wait_until(predicate: Callable[[], bool], guard_s: float = 20.0) -> bool:
    give_up = time.monotonic() + guard_s
    while time.monotonic() < give_up:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.fixture
def site(desk: Desk) -> Iterator[Site]:
    s = Site(desk=desk)
    try:
        yield s
    finally:
        s.close()


def _heard_once_each(site: Site, dialogue: ScriptedDialogue, request_id: str) -> None:
    """The dialogue heard every utterance the agent said for the request, and each once."""
    said = [(u["act"], u["text"]) for u in site.recorder.on("dialogue/say")]
    said = [
        (u["act"], u["text"])
        for u in site.recorder.on("dialogue/say")
        if u["request_id"] == request_id
    ]
    heard = [(u.act, u.text) for u in dialogue.transcript if u.request_id == request_id]
    assert Counter(heard) == Counter(said), "an utterance lost or heard twice"
    assert [a for a, _ in heard] == [a for a, _ in said]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("destination", "phase"),
    [("hall", "pointing"), ("hall", "farewell"), ("office", "returning")],
)
def test_a_router_that_dies_for_4_s_loses_nothing(site: Site, destination: str, phase: str) -> None:
    dialogue = site.ask([destination])
    assert wait_until(site.phase_reached(phase)), f"the task never reached {phase}"
    site.kill_router()
    time.sleep(OUTAGE_S)
    site.start_router()
    back = time.monotonic()
    assert dialogue.finished(BACK_WITHIN_S + 5.0), "the dialogue never got its result"
    ended = time.monotonic()
    (result,) = dialogue.results
    assert result.outcome == "succeeded", result.reason
    assert ended - back <= BACK_WITHIN_S
    assert len(site.results_for(result.request_id)) == 1
    _heard_once_each(site, dialogue, result.request_id)


def test_a_dialogue_that_connects_after_the_result_still_receives_it(site: Site) -> None:
    """The visitor's screen was off the network when the task ended: its result is in the
    agent's publication cache, and a screen connecting later gets it from history."""
    request = GuidanceRequest(
        request_id=f"late-{uuid.uuid4().hex[:6]}", visitor_id="visitor", destination="hall"
    )
    sender = site.client()
    pub = reliable_publisher(sender, site.keys.dialogue_request)
    pub.put(request.to_bytes())
    assert wait_until(lambda: bool(site.results_for(request.request_id)), guard_s=30.0)
    pub.undeclare()
    sender.close()
    late = site.client()
    got: list[TaskResult] = []

    def on_result(sample: zenoh.Sample) -> None:
        r = decode(TaskResult, sample.payload.to_bytes(), key="late")
        if r is not None and r.request_id == request.request_id:
            got.append(r)

    sub = reliable_subscriber(late, site.keys.task_result, on_result)
    try:
        assert wait_until(lambda: bool(got), guard_s=10.0), "no result from history"
        time.sleep(0.5)  # and only once
        (published,) = site.results_for(request.request_id)  # nobody answered: it failed
        assert [(r.outcome, r.reason) for r in got] == [(published["outcome"], published["reason"])]
    finally:
        sub.undeclare()


def test_a_request_sent_twice_gets_one_result(site: Site) -> None:
    request = GuidanceRequest(
        request_id=f"twice-{uuid.uuid4().hex[:6]}", visitor_id="visitor", destination="hall"
    )
    sender = site.client()
    pub = reliable_publisher(sender, site.keys.dialogue_request)
    pub.put(request.to_bytes())
    pub.put(request.to_bytes())
    assert wait_until(lambda: bool(site.results_for(request.request_id)), guard_s=30.0)
    time.sleep(1.0)  # a second result, if any, would come within the next task's time
    results = site.results_for(request.request_id)
    assert len(results) == 1  # (nobody answers the robot here: the task itself fails)
    statuses = {s["request_id"] for s in site.recorder.on("task/status") if s["request_id"]}
    assert statuses == {request.request_id}  # served once: no second task for it
    pub.undeclare()


@pytest.mark.slow
def test_a_long_outage_fails_with_the_reason_and_the_result_still_arrives(desk: Desk) -> None:
    """The router stays down for at least 30 s of the world's time while the robot points:
    the dialogue's grace (AgentConfig.peer_grace_s, 10 s) runs out before the 15 s answer
    wait does, so the task fails because the dialogue is gone, and the visitor's screen gets
    that result once the link is back."""
    scale = 10.0  # 30 world s = 3 wall s; the 15 s answer wait is 1.5 s
    s = Site(desk=desk, time_scale=scale)
    try:
        dialogue = s.ask(["hall"])
        assert wait_until(s.phase_reached("pointing"))
        s.kill_router()
        down = time.monotonic()
        assert wait_until(lambda: bool(s.recorder.on("task/result")), guard_s=60.0)
        time.sleep(max(0.0, down + 30.0 / scale - time.monotonic()))
        s.start_router()
        assert dialogue.finished(BACK_WITHIN_S), "the result never reached the dialogue"
        (result,) = dialogue.results
        assert result.outcome == "failed"
        assert result.reason is not None and result.reason.startswith("the dialogue died")
        assert len(s.results_for(result.request_id)) == 1
    finally:
        s.close()
