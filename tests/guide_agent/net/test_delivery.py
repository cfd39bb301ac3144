"""A robot on Wi-Fi loses nothing: the dialogue is a client of a Zenoh router that dies and comes
back, the agent and the sim are peers on the robot (docs/interfaces.md, "Delivery").

All on loopback, with real sessions: the router is zenoh-python in router mode, closed and
opened again on the same port. The oracles are what each side saw: a recorder on the robot's
side of the link, and the dialogue's own transcript and results."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from guide_agent.dialogue.scripted import ScriptedDialogue
from guide_agent.net.delivery import (
    DEFAULT_DELIVERY,
    LIVE_ONLY,
    DeliveryConfig,
    reliable_publisher,
    reliable_subscriber,
)
from guide_agent.net.transport import ZenohOptions, decode, free_port, open_session
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.node import World
from guide_agent.task.agent import GuideAgent
from guide_agent.task.config import AgentConfig
from guide_agent.task.ledger import RESTARTED
from guide_msgs.keys import AGENT, Keys
from guide_msgs.messages import GuidanceRequest, TaskResult
from svp.models import Point2
from tests.behaviours.scenes import VISITOR_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.loopback import Recorder

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tools"))
from lossy_proxy import LossyProxy  # noqa: E402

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

    def __init__(self, *, desk: Desk, time_scale: float = TIME_SCALE, **agent: Any) -> None:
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
            config=AgentConfig(time_scale=time_scale, tick_period_s=0.02, **agent),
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


@pytest.fixture
def fast_site(desk: Desk) -> Iterator[Site]:
    """A site at time x20, for tests where no link drops while a wait runs."""
    s = Site(desk=desk, time_scale=20.0)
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


def test_a_dialogue_that_connects_after_the_result_still_receives_it(fast_site: Site) -> None:
    site = fast_site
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


def test_a_request_sent_twice_gets_one_result(fast_site: Site) -> None:
    site = fast_site
    request = GuidanceRequest(
        request_id=f"twice-{uuid.uuid4().hex[:6]}", visitor_id="visitor", destination="hall"
    )
    sender = site.client()
    pub = reliable_publisher(sender, site.keys.dialogue_request)
    pub.put(request.to_bytes())
    pub.put(request.to_bytes())
    assert wait_until(lambda: bool(site.results_for(request.request_id)), guard_s=30.0)
    # an ordered sentinel, not a sleep: a second service of the first request would be queued
    # before this one, so once this one is received, the first's second run would have begun
    sentinel = GuidanceRequest(
        request_id=f"after-{uuid.uuid4().hex[:6]}", visitor_id="visitor", destination="hall"
    )
    pub.put(sentinel.to_bytes())

    def phases(request_id: str) -> list[str]:
        return [
            s["phase"] for s in site.recorder.on("task/status") if s["request_id"] == request_id
        ]

    assert wait_until(lambda: "received" in phases(sentinel.request_id), guard_s=30.0)
    results = site.results_for(request.request_id)
    assert len(results) == 1  # (nobody answers the robot here: the task itself fails)
    # served once: one task, so one "received" for it (a task may plan again, not start again)
    assert phases(request.request_id).count("received") == 1, phases(request.request_id)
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


def _agent_process(
    desk: Desk, *, keys: Keys, endpoint: str, ledger: Path
) -> subprocess.Popen[bytes]:
    """``guide-agent run`` as its own process, as a process supervisor would start it."""
    env = dict(os.environ)
    if desk.planner.cache_dir is not None:
        env["SVP_CACHE_DIR"] = str(desk.planner.cache_dir)  # the grids built for the tests
    argv = [sys.executable, "-m", "guide_agent", "run", str(desk.root), "--robot", keys.robot]
    argv += ["--listen", endpoint, "--time-scale", str(TIME_SCALE), "--ledger", str(ledger)]
    return subprocess.Popen(
        argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )


@pytest.mark.slow
def test_an_agent_killed_mid_task_answers_the_request_when_restarted(
    desk: Desk, tmp_path: Path
) -> None:
    """SIGKILL while the robot points: nothing in the process can answer. Started again on
    the same ledger, the agent sends that request its one result: failed, "the robot
    restarted"; the visitor's dialogue receives it (from the new agent's history)."""
    keys = Keys(f"restart{uuid.uuid4().hex[:6]}")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ledger = tmp_path / "state" / "ledger.sqlite"
    peer = ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,))
    sessions = [open_session(peer) for _ in range(3)]
    recorder = Recorder(sessions[0], keys)
    world = World(
        scenario=desk.scenario,
        session=sessions[1],
        keys=keys,
        config=WorldConfig(
            time_scale=TIME_SCALE, visitor_start=Point2(x=VISITOR_XY[0], y=VISITOR_XY[1])
        ),
        navgrid=desk.planner.grids().navgrid,
    )
    world.start()
    first = _agent_process(desk, keys=keys, endpoint=endpoint, ledger=ledger)
    second: subprocess.Popen[bytes] | None = None
    dialogue = ScriptedDialogue(
        session=sessions[2], keys=keys, requests=["hall"], answers=[], agent_wait_s=60.0
    )
    try:
        dialogue.start()
        phases = lambda: [s["phase"] for s in recorder.on("task/status")]  # noqa: E731
        assert wait_until(lambda: "pointing" in phases(), guard_s=60.0), "no task started"
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        assert not recorder.on("task/result")
        second = _agent_process(desk, keys=keys, endpoint=endpoint, ledger=ledger)
        assert dialogue.finished(60.0), "the restarted agent never answered"
        (result,) = dialogue.results
        assert (result.outcome, result.reason) == ("failed", RESTARTED)
        # exactly one result went out for it: ask the new agent's cache from a fresh listener
        seen: list[str] = []
        listener = reliable_subscriber(
            sessions[0],
            keys.task_result,
            lambda smp: seen.append(json.loads(smp.payload.to_bytes())["request_id"]),
        )
        assert wait_until(lambda: bool(seen), guard_s=10.0)
        time.sleep(0.5)
        listener.undeclare()
        assert seen == [result.request_id]
        # and the restarted agent serves the next visitor
        again = ScriptedDialogue(
            session=sessions[2], keys=keys, requests=["hall"], answers=["seen"], agent_wait_s=30.0
        )
        again.start()
        try:
            assert again.finished(60.0)
            assert [r.outcome for r in again.results] == ["succeeded"]
        finally:
            again.stop()
    finally:
        dialogue.stop()
        for proc in (first, second):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=15)
        world.stop()
        recorder.close()
        for s in sessions:
            s.close()


@pytest.mark.slow
def test_ten_tasks_over_a_lossy_link_all_succeed(desk: Desk) -> None:
    """100 ms each way and the connection cut every 2 to 5 s: every task still succeeds, each
    with one result, and the dialogue hears every utterance once."""
    scale = 4.0  # the 15 s answer wait is 3.75 s, longer than a cut and its reconnect
    s = Site(desk=desk, time_scale=scale)
    proxy = LossyProxy(upstream_port=int(s.router_endpoint.rsplit(":", 1)[1]))
    try:
        dialogue = s.ask(["hall"] * 10, answers=["seen"] * 10, endpoint=proxy.endpoint)
        assert dialogue.finished(150.0), "not every task ended"
        assert [r.outcome for r in dialogue.results] == ["succeeded"] * 10, [
            r.reason for r in dialogue.results
        ]
        for result in dialogue.results:
            assert len(s.results_for(result.request_id)) == 1
            _heard_once_each(s, dialogue, result.request_id)
        assert proxy.cuts >= 3, "the link was never cut: the test proves nothing"
    finally:
        proxy.close()
        s.close()


@pytest.mark.parametrize("linger_s", [3.0, 0.0], ids=["kept", "control"])
def test_a_screen_cut_off_as_the_agent_stops_still_hears_the_result_the_stop_said(
    desk: Desk, linger_s: float
) -> None:
    """A task waits for the visitor's answer; the screen's link is cut and the agent stopped at
    once, saying "the agent stopped". Kept up for ``stop_linger_s``, the agent's result cache
    outlives the cut: the screen, back through the proxy, gets that one result. The control
    (no linger) shows the cut did hide it: the result then never reaches the screen."""
    s = Site(desk=desk, stop_linger_s=linger_s, answer_timeout_s=600.0)
    proxy = LossyProxy(
        upstream_port=int(s.router_endpoint.rsplit(":", 1)[1]), cut_every_s=(1e6, 1e6)
    )
    heard: list[TaskResult] = []
    screen = s.client(proxy.endpoint)
    sub = reliable_subscriber(
        screen,
        s.keys.task_result,
        lambda sample: heard.append(TaskResult.model_validate_json(sample.payload.to_bytes())),
    )
    pub = reliable_publisher(screen, s.keys.dialogue_request)
    stopper: threading.Thread | None = None
    try:
        request = GuidanceRequest(
            request_id=f"cut-{uuid.uuid4().hex[:6]}", visitor_id="visitor", destination="hall"
        )
        pub.put(request.to_bytes())
        assert wait_until(s.phase_reached("checking")), "the task never asked the visitor"
        proxy.cut_now()
        stopper = threading.Thread(target=s.agent.stop)
        stopper.start()
        assert wait_until(lambda: bool(s.results_for(request.request_id)), guard_s=10.0)
        [said] = s.results_for(request.request_id)  # beside the agent: the stop said it
        assert said["reason"] == "the agent stopped"
        got = wait_until(lambda: bool(heard), guard_s=8.0 if linger_s else 6.0)
        if linger_s:
            assert got, "the screen never heard the stop's result"
            assert [(r.request_id, r.reason) for r in heard] == [
                (request.request_id, "the agent stopped")
            ]
            # while it lingers the agent is gone for its peers: its token is withdrawn
            assert stopper.is_alive(), "the linger ended before the screen was checked"
            beside = s._sessions[1]  # the recorder's, on the robot, connected all along
            alive = beside.liveliness().get(s.keys.alive(AGENT), timeout=1.0)
            tokens = [t for t in alive if t.ok is not None]
            assert stopper.is_alive() and not tokens, "the lingering agent still held its token"
        else:
            assert not got, "the cut hid nothing: this test proves nothing"
    finally:
        if stopper is not None:
            stopper.join(timeout=20.0)
        sub.undeclare()
        pub.undeclare()
        proxy.close()
        s.close()


@pytest.mark.parametrize("config", [LIVE_ONLY, DEFAULT_DELIVERY], ids=["live", "history"])
def test_every_sample_put_during_an_outage_is_recovered_once_in_order(
    config: DeliveryConfig,
) -> None:
    """Ten samples on one key while the router is down: the screen gets all ten after it is
    back, each once, in order, with nothing published after the outage to reveal the gap (the
    publisher's heartbeat must). The oracle is the sequence the test put."""
    key = f"guide/outage{uuid.uuid4().hex[:6]}/dialogue/say"
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions: list[zenoh.Session] = []

    def router() -> zenoh.Session:
        return open_session(ZenohOptions(listen=(router_endpoint,), mode="router"))

    hub = router()
    robot = open_session(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(router_endpoint,)))
    screen = open_session(ZenohOptions(listen=(), connect=(router_endpoint,), mode="client"))
    sessions += [robot, screen]
    got: list[int] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            got.append(int(sample.payload.to_bytes()))

    pub = reliable_publisher(robot, key)
    sub = reliable_subscriber(screen, key, on_sample, config=config)
    try:
        before = [0, 1, 2]
        for i in before:
            pub.put(str(i).encode())
        assert wait_until(lambda: len(got) == len(before), guard_s=10.0), got
        hub.close()
        time.sleep(0.5)  # the link is down: both sides have seen the router go
        during = list(range(3, 13))
        for i in during:
            pub.put(str(i).encode())
        hub = router()
        expected = before + during
        assert wait_until(lambda: len(got) >= len(expected), guard_s=20.0), (
            f"recovered {len(got) - len(before)} of the {len(during)} put during the outage"
        )
        # an ordered sentinel after the outage: anything duplicated would arrive before it
        pub.put(b"13")
        assert wait_until(lambda: 13 in got, guard_s=10.0)
        with lock:
            assert got == [*expected, 13]
    finally:
        sub.undeclare()
        pub.undeclare()
        for s in reversed(sessions):
            s.close()
        hub.close()


def test_history_reaches_a_late_subscriber_unless_it_is_live_only() -> None:
    """Three samples put, then two subscribers come later: the default one gets them from the
    publisher's cache, a live-only one does not; both get what comes next (the ordered
    sentinel that ends the wait)."""
    key = f"guide/late{uuid.uuid4().hex[:6]}/task/result"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = open_session(ZenohOptions(listen=(endpoint,)))
    screen = open_session(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,)))
    got: dict[str, list[int]] = {"all": [], "live": []}
    lock = threading.Lock()

    def into(name: str) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            with lock:
                got[name].append(int(sample.payload.to_bytes()))

        return on_sample

    pub = reliable_publisher(robot, key)
    subs: list[Any] = []
    try:
        for i in (0, 1, 2):
            pub.put(str(i).encode())
        configs = {"all": DEFAULT_DELIVERY, "live": LIVE_ONLY}
        subs = [reliable_subscriber(screen, key, into(n), config=c) for n, c in configs.items()]
        assert wait_until(lambda: len(got["all"]) == 3, guard_s=10.0), got
        pub.put(b"3")
        assert wait_until(lambda: all(3 in v for v in got.values()), guard_s=10.0), got
        with lock:
            assert got == {"all": [0, 1, 2, 3], "live": [3]}
    finally:
        for sub in subs:
            sub.undeclare()
        pub.undeclare()
        screen.close()
        robot.close()
