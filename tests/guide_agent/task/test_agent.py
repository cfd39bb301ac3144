"""The guide agent against the real simulated world and a scripted dialogue, all in-process with
separate Zenoh sessions on loopback, at time scale 20: what a visitor would see and hear."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
import zenoh
from py_trees.common import Status

from guide_agent.dialogue.scripted import ScriptedDialogue
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.node import World
from guide_agent.task.agent import GuideAgent
from guide_agent.task.config import AgentConfig
from guide_msgs.keys import AGENT, Keys
from guide_msgs.messages import GuidanceRequest, TaskResult
from svp.models import PlanRequest, PlanResult, Point2
from tests.behaviours.scenes import BASE_XY, VISITOR_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.loopback import Net, Recorder

TIME_SCALE = 20.0


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


@dataclass(kw_only=True)
class FlakyPlanner:
    """The real planner, raising on the calls listed in ``fail_calls`` (1-based)."""

    desk: Desk
    fail_calls: set[int] = field(default_factory=set)
    buggy_request_calls: set[int] = field(default_factory=set)
    calls: int = 0
    request_calls: int = 0

    def plan(self, request: PlanRequest) -> PlanResult:
        self.calls += 1
        if self.calls in self.fail_calls:
            raise RuntimeError("visibility grid unreadable")
        return self.desk.planner.plan(request)

    def request_for(self, destination: str, **kwargs: Any) -> PlanRequest:
        self.request_calls += 1
        if self.request_calls in self.buggy_request_calls:
            raise KeyError("a bug, not bad input")
        return self.desk.planner.request_for(destination, **kwargs)

    def spoken_names(self) -> dict[str, str]:
        return self.desk.planner.spoken_names()


class System:
    """Agent (on the hub session), world, recorder and dialogues (on peer sessions)."""

    def __init__(
        self,
        *,
        desk: Desk,
        follow: str = "always",
        planner: Any = None,
        **config: Any,
    ) -> None:
        self.net = Net()
        self.keys = Keys(f"agent{id(self) % 100000}")
        self.desk = desk
        self.recorder = Recorder(self.net.peer(), self.keys)
        self.world = World(
            scenario=desk.scenario,
            session=self.net.peer(),
            keys=self.keys,
            config=WorldConfig(
                time_scale=TIME_SCALE,
                visitor_start=Point2(x=VISITOR_XY[0], y=VISITOR_XY[1]),
                follow=follow,
                rate_hz=20.0,
            ),
            navgrid=desk.planner.grids().navgrid,
        )
        self.agent = GuideAgent(
            scenario=desk.scenario,
            session=self.net.hub,
            keys=self.keys,
            planner=planner or desk.planner,
            config=AgentConfig(time_scale=TIME_SCALE, tick_period_s=0.02, **config),
        )
        self.dialogues: list[ScriptedDialogue] = []
        self.world.start()
        self.agent.start()
        assert self._wait(
            lambda: (
                self.agent.bus.nav_state is not None
                and self.agent.bus.heard_by_someone(self.keys.nav_goal)
                and self.agent.bus.heard_by_someone(self.keys.gesture_point)
            )
        ), "the world never connected"

    @staticmethod
    def _wait(predicate: Callable[[], bool], guard_s: float = 10.0) -> bool:
        give_up = time.monotonic() + guard_s
        while time.monotonic() < give_up and not predicate():
            time.sleep(0.01)
        return predicate()

    def ask(self, requests: list[str], answers: list[str] | None = None) -> ScriptedDialogue:
        dialogue = ScriptedDialogue(
            session=self.net.peer(), keys=self.keys, requests=requests, answers=answers or []
        )
        self.dialogues.append(dialogue)
        dialogue.start()
        return dialogue

    def serve(self, requests: list[str], answers: list[str] | None = None) -> ScriptedDialogue:
        """Ask, and wait (bounded) for every result."""
        dialogue = self.ask(requests, answers)
        assert dialogue.finished(30.0), "the dialogue never got all its results"
        ids = {r.request_id for r in dialogue.results}
        assert self.recorder.wait_for(
            lambda rec: ids <= {r["request_id"] for r in rec.on("task/result")}
        ), "the recorder missed a result"
        return dialogue

    def robot_xy(self) -> tuple[float, float]:
        nav = self.recorder.on("nav/state")[-1]
        return (nav["x"], nav["y"])

    def phases(self, request_id: str) -> list[str]:
        return [
            s["phase"] for s in self.recorder.on("task/status") if s["request_id"] == request_id
        ]

    def close(self) -> None:
        for d in self.dialogues:
            d.stop()
        self.agent.stop()
        self.world.stop()
        self.recorder.close()
        self.net.close()


@pytest.fixture
def system(desk: Desk) -> Iterator[Callable[..., System]]:
    made: list[System] = []

    def make(**kwargs: Any) -> System:
        s = System(desk=desk, **kwargs)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def acts(dialogue: ScriptedDialogue) -> list[str]:
    return [u.act for u in dialogue.transcript]


def near(xy: tuple[float, float], to: tuple[float, float], tol_m: float = 0.3) -> bool:
    return math.dist(xy, to) <= tol_m


def agent_alive(session: zenoh.Session, keys: Keys) -> bool:
    replies = session.liveliness().get(keys.alive(AGENT), timeout=1.0)
    return any(r.ok is not None for r in replies)


def test_destination_in_view_is_pointed_at_without_guiding_or_route(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.serve(["hall"])
    (result,) = d.results
    assert result.outcome == "succeeded" and result.landmark == "hall_sign"
    assert acts(d) == ["acknowledge", "point", "check_seen", "farewell"]
    phases = s.phases(result.request_id)
    assert "guiding" not in phases and "route" not in phases
    assert phases[:2] == ["received", "planning"] and phases[-2:] == ["returning", "done"]
    statuses = [st for st in s.recorder.on("task/status") if st["request_id"] == result.request_id]
    assert all("Plan placement (SVP)" in st["tree"] for st in statuses)
    assert near(s.robot_xy(), BASE_XY)


def test_hidden_destination_guides_the_visitor_then_gives_the_route(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.serve(["office"])
    (result,) = d.results
    assert result.outcome == "succeeded" and result.landmark == "office_sign"
    assert acts(d) == [
        "acknowledge",
        "ask_to_follow",
        "point",
        "check_seen",
        "route",
        "farewell",
    ]
    ask = d.transcript[1]
    assert ask.target == result.visitor  # the visitor is told where to stand
    route = d.transcript[4]
    assert route.text == s.desk.scenario.route_text("office", "office_sign")
    assert "guiding" in s.phases(result.request_id)
    assert near(s.robot_xy(), BASE_XY)


def test_not_seen_twice_falls_back_to_another_visible_landmark(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.serve(["office"], answers=["not_seen", "not_seen"])
    (result,) = d.results
    assert result.outcome == "succeeded" and result.landmark == "exit_sign"
    pointed = [u.landmark for u in d.transcript if u.act == "point"]
    assert pointed == ["office_sign", "office_sign", "exit_sign"]
    (route,) = [u for u in d.transcript if u.act == "route"]
    assert route.text == s.desk.scenario.route_text("office", "exit_sign")


def test_unknown_destination_is_rejected_and_the_next_request_served(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.serve(["moon", "hall"])
    rejected, served = d.results
    assert rejected.outcome == "rejected"
    assert rejected.reason is not None and "unknown destination 'moon'" in rejected.reason
    assert "hall" in rejected.reason  # names what is known
    apologies = [u for u in d.transcript if u.act == "apologize"]
    assert [u.request_id for u in apologies] == [rejected.request_id]
    assert served.outcome == "succeeded"


def test_visitor_who_never_follows_gets_replans_then_an_apology_at_base(
    system: Callable[..., System],
) -> None:
    s = system(follow="never", max_replans=2)
    d = s.serve(["office"])
    (result,) = d.results
    assert result.outcome == "failed"
    assert result.reason is not None
    assert "stopped following" in result.reason and "gave up after 2 re-plan(s)" in result.reason
    assert acts(d).count("ask_to_follow") == 3  # the first plan and two re-plans
    assert acts(d)[-1] == "apologize"
    assert s.phases(result.request_id).count("planning") == 3
    assert near(s.robot_xy(), BASE_XY)


def test_requests_beyond_the_queue_are_rejected_busy_and_each_gets_one_result(
    system: Callable[..., System],
) -> None:
    s = system(queue_size=1)
    sender = s.net.peer()
    requests = [
        GuidanceRequest(request_id=f"burst-{i}", visitor_id="visitor", destination="hall")
        for i in range(4)
    ]
    pub = sender.declare_publisher(s.keys.dialogue_request)
    assert s._wait(lambda: agent_alive(sender, s.keys))  # connected to the agent
    for r in requests:
        pub.put(r.to_bytes())
    assert s.recorder.wait_for(lambda rec: len(rec.on("task/result")) >= 4, guard_s=30.0)
    # an ordered sentinel, not a sleep: the agent answers in turn, so a duplicate result of the
    # burst would come before the answer to a request sent after it
    sentinel = GuidanceRequest(request_id="after-burst", visitor_id="visitor", destination="hall")
    pub.put(sentinel.to_bytes())
    assert s.recorder.wait_for(
        lambda rec: any(r["request_id"] == "after-burst" for r in rec.on("task/result")),
        guard_s=30.0,
    )
    results = [
        TaskResult.model_validate(r)
        for r in s.recorder.on("task/result")
        if r["request_id"] != "after-burst"
    ]
    by_id = {r.request_id: r for r in results}
    assert sorted(by_id) == [r.request_id for r in requests] and len(results) == 4
    busy = [r for r in results if r.outcome == "rejected"]
    assert len(busy) == 2 and all(r.reason and r.reason.startswith("busy") for r in busy)
    # the two others were served in turn (nobody answers check_seen here, so they end failed)
    statuses = [(st["request_id"], st["phase"]) for st in s.recorder.on("task/status")]
    assert statuses.index(("burst-0", "done")) < statuses.index(("burst-1", "received"))
    for rid in ("burst-0", "burst-1"):
        assert "pointing" in s.phases(rid) and by_id[rid].outcome == "failed"
        assert (
            by_id[rid].reason == "no other landmark to point at (the visitor did not see hall_sign)"
        )


def test_malformed_payloads_on_every_key_are_dropped_and_the_agent_serves_on(
    system: Callable[..., System],
) -> None:
    s = system()
    junk = s.net.peer()
    assert s._wait(lambda: agent_alive(junk, s.keys))
    k = s.keys
    garbage = [b"", b"{", b"[]", b'{"request_id": ""}', b'{"x": NaN}', b"\xff" * 10, b"9" * 5000]
    for key in (
        k.dialogue_request,
        k.dialogue_answer,
        k.human("visitor"),
        k.nav_state,
        k.gesture_state,
    ):
        for payload in garbage:
            junk.put(key, payload)
    d = s.serve(["hall"])
    assert [r.outcome for r in d.results] == ["succeeded"]
    assert len(s.recorder.on("task/result")) == 1  # garbage requests got no result: not requests


def test_stopping_the_agent_mid_guiding_stops_the_robot_and_answers(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.ask(["office"])
    assert s.recorder.wait_for(lambda rec: bool(rec.on("nav/goal")))
    goal_id = s.recorder.on("nav/goal")[-1]["goal_id"]
    s.agent.stop()
    assert s.recorder.wait_for(lambda rec: bool(rec.on("nav/cancel")))
    assert s.recorder.on("nav/cancel")[-1]["goal_id"] == goal_id
    assert d.finished(5.0)
    (result,) = d.results
    assert (result.outcome, result.reason) == ("failed", "the agent stopped")


def test_planner_exception_fails_the_task_not_the_agent(
    system: Callable[..., System], desk: Desk
) -> None:
    planner = FlakyPlanner(desk=desk, fail_calls={1})
    s = system(planner=planner)
    d = s.serve(["hall", "hall"])
    failed, served = d.results
    assert failed.outcome == "failed"
    assert failed.reason == "the planner failed: visibility grid unreadable"
    assert [u.act for u in d.transcript if u.request_id == failed.request_id][-1] == "apologize"
    assert served.outcome == "succeeded"


def test_agent_holds_its_liveliness_token_and_prints_its_tree(
    system: Callable[..., System],
) -> None:
    s = system()
    watcher = s.net.peer()
    assert s._wait(lambda: agent_alive(watcher, s.keys))
    text = s.agent.tree_text()
    for node in (
        "Guide agent",
        "Take a request",
        "Plan placement (SVP)",
        "Point again",
        "Fall back: visible landmark",
        "Recover",
        "Return to base",
    ):
        assert node in text


def test_run_command_rejects_bad_input_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from guide_agent.cli import main

    assert main(["run", "no_such_scenario", "--listen", "tcp/127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("guide-agent run: error: unknown scenario 'no_such_scenario'")
    assert "\n" not in err
    assert main(["run", "no_such_scenario", "--time-scale", "-1"]) == 2
    assert "time_scale" in capsys.readouterr().err


def test_run_command_prints_the_tree(desk: Desk, capsys: pytest.CaptureFixture[str]) -> None:
    from guide_agent.cli import main

    assert main(["run", str(desk.root), "--print-tree"]) == 0
    out = capsys.readouterr().out
    assert "Guide agent" in out and "Plan placement (SVP)" in out


def test_world_dying_mid_guiding_fails_the_task_with_the_reason(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.ask(["office"])
    assert s.recorder.wait_for(lambda rec: bool(rec.on("nav/goal")))
    s.world.stop()  # perception and navigation gone
    assert d.finished(10.0), "the task never ended"
    (result,) = d.results
    assert result.outcome == "failed"
    # its liveliness token goes within a step of its last message, long before the silence
    # (10 world s) or the lost visitor (10 world s) could end the task: the death is the reason
    assert result.reason is not None and "the sim died" in result.reason, result.reason
    assert acts(d)[-1] == "apologize"


def test_visitor_stopping_mid_way_cancels_the_robots_motion_and_replans(
    system: Callable[..., System],
) -> None:
    s = system(follow="stop-after:0.5", follow_stall_s=1.0, max_replans=1)
    d = s.serve(["office"])
    (result,) = d.results
    first_goal = s.recorder.on("nav/goal")[0]["goal_id"]
    cancelled = [c["goal_id"] for c in s.recorder.on("nav/cancel")]
    assert first_goal in cancelled  # the robot stopped instead of leaving the visitor behind
    assert s.phases(result.request_id).count("planning") == 2
    assert result.outcome == "failed" and result.reason is not None
    assert "stopped following" in result.reason and "gave up after 1 re-plan(s)" in result.reason
    assert near(s.robot_xy(), BASE_XY)


def test_not_seen_then_seen_after_pointing_again(system: Callable[..., System]) -> None:
    s = system()
    d = s.serve(["office"], answers=["not_seen", "seen"])
    (result,) = d.results
    assert result.outcome == "succeeded" and result.landmark == "office_sign"
    assert [u.landmark for u in d.transcript if u.act == "point"] == ["office_sign"] * 2


def test_visitor_declining_to_follow_ends_the_task_with_the_reason(
    system: Callable[..., System],
) -> None:
    s = system()
    d = s.serve(["office"], answers=["no"])
    (result,) = d.results
    assert (result.outcome, result.reason) == ("failed", "the visitor declined to follow")
    assert acts(d)[-1] == "apologize"


def test_a_bug_in_a_tick_fails_that_task_only(system: Callable[..., System], desk: Desk) -> None:
    s = system(planner=FlakyPlanner(desk=desk, buggy_request_calls={1}))
    d = s.serve(["hall", "hall"])
    failed, served = d.results
    assert failed.outcome == "failed"
    assert failed.reason is not None and failed.reason.startswith("internal error: KeyError")
    assert [u.act for u in d.transcript if u.request_id == failed.request_id][-1] == "apologize"
    assert served.outcome == "succeeded"
    assert len(s.recorder.on("task/result")) == 2


def test_a_tick_that_fails_as_the_request_is_taken_still_answers_it(
    system: Callable[..., System], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The tree takes the request and the same tick raises: the agent has not yet noticed the
    request is in service, and it must still get its one TaskResult."""
    from behaviours.task import TakeRequest

    taken = TakeRequest.update
    calls: list[str] = []

    def take_then_fail(self: TakeRequest) -> Any:
        status = taken(self)
        if status == Status.SUCCESS and not calls:
            calls.append(self.get("request").request_id)
            raise RuntimeError("injected fault right after taking the request")
        return status

    monkeypatch.setattr(TakeRequest, "update", take_then_fail)
    s = system()
    d = s.serve(["hall", "hall"])
    failed, served = d.results
    assert calls == [failed.request_id]
    assert failed.outcome == "failed" and "injected fault" in (failed.reason or "")
    assert served.outcome == "succeeded"
    assert len(s.recorder.on("task/result")) == 2
