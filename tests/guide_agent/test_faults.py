"""Faults injected into a running task: the sim dies (in-process, and a real ``guide-agent sim``
process killed with SIGKILL), the dialogue dies, the planner raises or hangs. Each test asserts
what a user would notice: the outcome and its reason, what the robot said and where it ends up.

Silence timeouts are set far beyond the test's guards (``perception_lost_s``), so a task that
ends at all ended through the liveliness tokens.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from guide_agent.dialogue.scripted import ScriptedDialogue, wait_for_token
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.node import World
from guide_agent.task.agent import GuideAgent
from guide_agent.task.config import AgentConfig
from guide_msgs.keys import SIM, Keys
from svp.models import PlanRequest, PlanResult, Point2
from svp.planner import Planner
from tests.behaviours.scenes import BASE_XY, VISITOR_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.loopback import Net, Recorder
from tests.guide_agent.task.test_agent import TIME_SCALE, System, acts, agent_alive, near

#: Silence is never what ends a task here (1000 world s = 50 wall s at x20).
NO_SILENCE = {"perception_lost_s": 1000.0}


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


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


def world_config() -> WorldConfig:
    return WorldConfig(
        time_scale=TIME_SCALE, visitor_start=Point2(x=VISITOR_XY[0], y=VISITOR_XY[1]), rate_hz=20.0
    )


def restart_world(s: System) -> None:
    """A fresh sim on a new session (robot back at its start), as a restarted process."""
    s.world = World(
        scenario=s.desk.scenario,
        session=s.net.peer(),
        keys=s.keys,
        config=world_config(),
        navgrid=s.desk.planner.grids().navgrid,
    )
    s.world.start()
    assert s._wait(lambda: s.agent.peers.alive(SIM) and s.agent.bus.nav_state is not None)


def kill_world(s: System) -> None:
    """The sim's perception and navigation vanish at once: stop it and close its session."""
    s.world.stop()
    s.world.session.close()


def away_from_base_m(rec: Recorder) -> float:
    states = rec.on("nav/state")
    return near_m((states[-1]["x"], states[-1]["y"]), BASE_XY) if states else 0.0


def near_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    return float(((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5)


def cancels_after_goal(s: System) -> tuple[str, list[str]]:
    goal_id = s.recorder.on("nav/goal")[-1]["goal_id"]
    return goal_id, [c["goal_id"] for c in s.recorder.on("nav/cancel")]


def test_sim_dying_mid_guiding_stops_the_robot_fails_the_task_and_serves_once_back(
    system: Callable[..., System],
) -> None:
    s = system(**NO_SILENCE)
    d = s.ask(["office"])
    assert s.recorder.wait_for(lambda rec: bool(rec.on("nav/goal")))  # guiding under way
    kill_world(s)
    assert d.finished(10.0), "the task never ended"
    (result,) = d.results
    assert result.outcome == "failed"
    assert result.reason == "the sim died (liveliness token withdrawn)"
    assert acts(d)[-1] == "apologize" and "sim died" in d.transcript[-1].text
    goal_id, cancelled = cancels_after_goal(s)
    assert goal_id in cancelled  # the motion was stopped
    goals = s.recorder.on("nav/goal")
    assert len(goals) == 1  # no return-to-base goal sent to a dead navigation

    # while the sim is down a request fails at once with the reason; once back it is served
    down = s.serve(["hall"])
    assert [(r.outcome, r.reason) for r in down.results] == [
        ("failed", "the sim is down (no liveliness token)")
    ]
    restart_world(s)
    served = s.serve(["hall"])
    assert [r.outcome for r in served.results] == ["succeeded"]
    assert near(s.robot_xy(), BASE_XY)
    assert s.agent._thread is not None and s.agent._thread.is_alive()


def test_sim_process_killed_with_sigkill_fails_the_task_then_a_new_sim_serves(
    desk: Desk,
) -> None:
    net = Net()
    keys = Keys("sigkill")
    recorder = Recorder(net.peer(), keys)
    agent = GuideAgent(
        scenario=desk.scenario,
        session=net.hub,
        keys=keys,
        planner=desk.planner,
        config=AgentConfig(time_scale=TIME_SCALE, tick_period_s=0.02, **NO_SILENCE),
    )
    env = dict(os.environ)
    if desk.planner.cache_dir is not None:
        env["SVP_CACHE_DIR"] = str(desk.planner.cache_dir)  # the grids built for the tests
    argv = [sys.executable, "-m", "guide_agent", "sim", str(desk.root), "--robot", keys.robot]
    argv += ["--connect", net.endpoint, "--time-scale", str(TIME_SCALE), "--rate-hz", "20"]
    argv += ["--visitor-start", str(VISITOR_XY[0]), str(VISITOR_XY[1])]
    proc = subprocess.Popen(
        argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    dialogues: list[ScriptedDialogue] = []
    world: World | None = None
    try:
        agent.start()
        assert wait_for_token(net.hub, keys.alive(SIM), timeout_s=60.0), "the sim never came up"
        assert System._wait(lambda: agent.bus.nav_state is not None)
        dialogue = ScriptedDialogue(session=net.peer(), keys=keys, requests=["office"], answers=[])
        dialogues.append(dialogue)
        dialogue.start()
        assert recorder.wait_for(lambda rec: bool(rec.on("nav/goal")), guard_s=30.0)
        goal_id = recorder.on("nav/goal")[-1]["goal_id"]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        assert dialogue.finished(10.0), "the task never ended"
        (result,) = dialogue.results
        assert (result.outcome, result.reason) == (
            "failed",
            "the sim died (liveliness token withdrawn)",
        )
        assert goal_id in [c["goal_id"] for c in recorder.on("nav/cancel")]

        world = World(
            scenario=desk.scenario,
            session=net.peer(),
            keys=keys,
            config=world_config(),
            navgrid=desk.planner.grids().navgrid,
        )
        world.start()
        assert System._wait(lambda: agent.peers.alive(SIM))
        again = ScriptedDialogue(session=net.peer(), keys=keys, requests=["hall"], answers=[])
        dialogues.append(again)
        again.start()
        assert again.finished(30.0)
        assert [r.outcome for r in again.results] == ["succeeded"]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for d in dialogues:
            d.stop()
        agent.stop()
        if world is not None:
            world.stop()
        recorder.close()
        net.close()


def test_dialogue_dying_mid_task_ends_it_cleanly_with_the_robot_back_at_base(
    system: Callable[..., System],
) -> None:
    s = system(**NO_SILENCE)
    d = s.ask(["office"])
    assert s.recorder.wait_for(lambda rec: away_from_base_m(rec) > 1.0)  # guiding under way
    request_id = d.sent[0].request_id
    d.stop()  # the dialogue process goes: its token with it
    d.session.close()
    assert s.recorder.wait_for(
        lambda rec: any(r["request_id"] == request_id for r in rec.on("task/result")),
        guard_s=20.0,
    )
    (result,) = s.recorder.on("task/result")
    assert (result["outcome"], result["reason"]) == (
        "failed",
        "the dialogue died (liveliness token withdrawn)",
    )
    assert "returning" in s.phases(request_id)
    goal_id, cancelled = cancels_after_goal(s)
    last_goal = s.recorder.on("nav/goal")[-1]
    assert near((last_goal["x"], last_goal["y"]), BASE_XY) and goal_id not in cancelled
    assert near(s.robot_xy(), BASE_XY)  # drove back before answering
    assert acts(d)[-1] != "farewell"  # no pretending it went well


def test_dialogue_dying_while_pointing_drops_the_arm_at_once(
    system: Callable[..., System],
) -> None:
    s = system(**NO_SILENCE, point_hold_s=60.0)  # the arm would stay up for 3 s of wall time
    d = s.ask(["hall"])
    assert s.recorder.wait_for(lambda rec: bool(rec.on("gesture/point")))
    gesture_id = s.recorder.on("gesture/point")[-1]["gesture_id"]
    d.stop()
    d.session.close()
    assert s.recorder.wait_for(
        lambda rec: any(
            g["gesture_id"] == gesture_id and g["status"] == "aborted"
            for g in rec.on("gesture/state")
        )
    )
    assert [c["gesture_id"] for c in s.recorder.on("gesture/cancel")] == [gesture_id]
    (aborted,) = [
        g
        for g in s.recorder.on("gesture/state")
        if g["gesture_id"] == gesture_id and g["status"] == "aborted"
    ]
    assert aborted["detail"] == "canceled"
    assert s.recorder.wait_for(lambda rec: bool(rec.on("task/result")))
    (result,) = s.recorder.on("task/result")
    assert (result["outcome"], result["reason"]) == (
        "failed",
        "the dialogue died (liveliness token withdrawn)",
    )


class RaisingPlanner(Planner):
    """The real planner whose first ``plan`` call raises (a bug deep in the planner)."""

    calls = 0

    def plan(self, request: PlanRequest) -> PlanResult:
        self.calls += 1
        if self.calls == 1:
            raise ZeroDivisionError("cost of an empty route")
        return super().plan(request)


class HangingPlanner(Planner):
    """The real planner whose first ``plan`` call hangs until the test releases it. Its grids
    are loaded (from the desk's cache) here, so that the calls after it only plan: the 3 s the
    tests give each call are many times what that takes."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.grids()
        self.release = threading.Event()
        self.hanging = threading.Event()
        self.calls = 0

    def plan(self, request: PlanRequest) -> PlanResult:
        self.calls += 1
        if self.calls == 1:
            self.hanging.set()
            self.release.wait(60.0)
        return super().plan(request)


def test_planner_exception_fails_the_task_and_the_agent_serves_on(
    system: Callable[..., System], desk: Desk
) -> None:
    planner = RaisingPlanner(desk.scenario, cache_dir=desk.planner.cache_dir)
    s = system(planner=planner)
    d = s.serve(["hall", "hall"])
    failed, served = d.results
    assert (failed.outcome, failed.reason) == (
        "failed",
        "the planner failed: cost of an empty route",
    )
    assert [u.act for u in d.transcript if u.request_id == failed.request_id][-1] == "apologize"
    assert served.outcome == "succeeded"
    assert near(s.robot_xy(), BASE_XY)


def test_hanging_planner_times_out_and_the_next_task_plans_on_a_fresh_worker(
    system: Callable[..., System], desk: Desk
) -> None:
    planner = HangingPlanner(desk.scenario, cache_dir=desk.planner.cache_dir)
    s = system(planner=planner, plan_timeout_s=3.0)
    try:
        d = s.serve(["hall", "hall"])
        failed, served = d.results
        assert (failed.outcome, failed.reason) == (
            "failed",
            "the planner took longer than 3 s",
        )
        assert served.outcome == "succeeded"
        assert planner.hanging.is_set() and not planner.release.is_set()  # still stuck
        assert near(s.robot_xy(), BASE_XY)
    finally:
        planner.release.set()


def test_hanging_planner_behind_svp_plan_answers_a_timeout_then_serves_the_next_query(
    system: Callable[..., System], desk: Desk
) -> None:
    planner = HangingPlanner(desk.scenario, cache_dir=desk.planner.cache_dir)
    s = system(planner=planner, plan_timeout_s=3.0)
    client = s.net.peer()
    assert s._wait(lambda: agent_alive(client, s.keys))
    payload = (
        desk.planner.request_for("hall", guide_xy=BASE_XY, visitor_xy=VISITOR_XY)
        .model_dump_json()
        .encode()
    )
    try:
        (first,) = list(client.get(s.keys.svp_plan, payload=payload, timeout=20.0))
        assert first.err is not None
        assert first.err.payload.to_string() == "the planner took longer than 3 s"
        (second,) = list(client.get(s.keys.svp_plan, payload=payload, timeout=20.0))
        assert second.ok is not None, second.err.payload.to_string() if second.err else ""
        assert planner.hanging.is_set() and not planner.release.is_set()  # still stuck
    finally:
        planner.release.set()
