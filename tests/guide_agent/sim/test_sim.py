"""The simulated world over real Zenoh sessions: motion, goals, gestures, the visitor."""

from __future__ import annotations

import logging
import math
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import zenoh

from guide_agent.dialogue.scripted import wait_for_match, wait_for_token
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.motion import FollowPolicy, Mover, on_grid
from guide_agent.sim.node import World
from guide_msgs.keys import SIM, Keys
from guide_msgs.messages import Message, NavCancel, NavGoal, PointGesture, Pose2, Utterance
from tests.guide_agent.conftest import TEST_TIME_SCALE, Hall, Recorder, ZenohNet


class Sender:
    """Publishes messages on the robot's keys once the world listens (its token is up)."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.session = session
        self.keys = keys
        self._pubs: dict[str, zenoh.Publisher] = {}

    def put(self, key: str, message: Message | bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            assert wait_for_token(self.session, self.keys.alive(SIM), timeout_s=5.0)
            pub = self.session.declare_publisher(key)
            assert wait_for_match(pub, timeout_s=5.0, stop=threading.Event()), key
            self._pubs[key] = pub
        pub.put(message if isinstance(message, bytes) else message.to_bytes())


@pytest.fixture
def world_factory(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall
) -> Iterator[tuple[Sender, list[World]]]:
    worlds: list[World] = []
    yield Sender(zenoh_net.session(), keys), worlds
    for w in worlds:
        w.stop()


def start_world(
    net: ZenohNet, keys: Keys, hall: Hall, worlds: list[World], **config: object
) -> World:
    cfg = WorldConfig(time_scale=TEST_TIME_SCALE, resolution_m=0.4, **config)
    world = World(
        scenario=hall.scenario, session=net.session(), keys=keys, config=cfg, navgrid=hall.navgrid
    )
    world.start()
    worlds.append(world)
    return world


def nav_states(rec: Recorder, goal_id: str) -> list[dict[str, Any]]:
    return [s for s in rec.on("nav/state") if s["goal_id"] == goal_id]


def test_mover_interpolates_and_faces_its_motion() -> None:
    m = Mover(xy=np.array([0.0, 0.0]), yaw=0.0, speed_mps=1.0)
    m.go(np.array([[0.0, 1.0], [2.0, 1.0]]))
    assert not m.advance(0.5)
    assert m.xy == pytest.approx([0.0, 0.5])
    assert m.yaw == pytest.approx(math.pi / 2)
    assert not m.advance(1.0)  # past the corner: half a metre along +x
    assert m.xy == pytest.approx([0.5, 1.0])
    assert m.yaw == pytest.approx(0.0)
    assert m.advance(10.0)
    assert m.xy == pytest.approx([2.0, 1.0]) and not m.moving


def test_robot_drives_a_continuous_path_to_its_goal(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder, world_factory
) -> None:
    sender, worlds = world_factory
    start_world(zenoh_net, keys, hall, worlds)
    goal = NavGoal(goal_id="g1", x=1.4, y=2.6, yaw=1.0)  # round the partition's north end
    sender.put(keys.nav_goal, goal)
    assert recorder.wait_for(
        lambda _: any(s["status"] == "succeeded" for s in nav_states(recorder, "g1"))
    )
    states = nav_states(recorder, "g1")
    assert states[0]["status"] == "active"
    final = [s for s in states if s["status"] == "succeeded"][-1]
    assert (final["x"], final["y"], final["yaw"]) == pytest.approx((1.4, 2.6, 1.0), abs=1e-6)
    xy = np.array([(s["x"], s["y"]) for s in states])
    steps = np.hypot(*np.diff(xy, axis=0).T)
    # continuous: between two reports the robot moves no further than its speed allows in the
    # time between their stamps (world time is wall time x TEST_TIME_SCALE): it drives the
    # way (about 3 m), it does not jump to the goal
    timed = [(s["stamp"], s["x"], s["y"]) for s in states]
    for (t0, x0, y0), (t1, x1, y1) in zip(timed, timed[1:], strict=False):
        allowed = 0.8 * TEST_TIME_SCALE * (t1 - t0) * 1.2 + 0.05
        assert math.hypot(x1 - x0, y1 - y0) <= allowed, (t1 - t0, x1 - x0, y1 - y0)
    assert float(steps.sum()) > 2.5
    assert all(on_grid(hall.navgrid, p) for p in xy)
    moving = [s for s in states if s["status"] == "active"][1:]
    assert moving, "the robot was seen on its way"


def test_goal_off_the_grid_or_unreachable_is_aborted_with_a_reason(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder, world_factory
) -> None:
    sender, worlds = world_factory
    world = start_world(zenoh_net, keys, hall, worlds)
    # each abort is published once: be sure the recorder already hears the world's states
    assert recorder.wait_for(lambda _: bool(recorder.on("nav/state")))
    sender.put(keys.nav_goal, NavGoal(goal_id="wall", x=2.0, y=-3.0))  # inside the partition
    sender.put(keys.nav_goal, NavGoal(goal_id="away", x=40.0, y=0.0))  # off the map
    sender.put(keys.nav_goal, NavGoal(goal_id="pen", x=9.05, y=3.05))  # free, but walled in
    assert recorder.wait_for(
        lambda _: all(nav_states(recorder, g) for g in ("wall", "away", "pen"))
    )
    for gid in ("wall", "away"):
        state = nav_states(recorder, gid)[0]
        assert state["status"] == "aborted"
        assert "off the navigation grid" in state["detail"]
    assert on_grid(hall.navgrid, np.array([9.05, 3.05]))
    pen = nav_states(recorder, "pen")[0]
    assert pen["status"] == "aborted" and "no path" in pen["detail"]
    assert world.snapshot()["robot"][:2] == pytest.approx((0.0, 0.0))


def test_new_goal_replaces_the_old_and_cancel_stops_the_robot(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder, world_factory
) -> None:
    sender, worlds = world_factory
    world = start_world(zenoh_net, keys, hall, worlds)
    sender.put(keys.nav_goal, NavGoal(goal_id="far", x=11.0, y=0.0))
    sender.put(keys.nav_goal, NavGoal(goal_id="near", x=-1.0, y=2.0))
    assert recorder.wait_for(
        lambda _: any(s["status"] == "canceled" for s in nav_states(recorder, "far"))
    )
    assert recorder.wait_for(
        lambda _: any(s["status"] == "succeeded" for s in nav_states(recorder, "near"))
    )
    sender.put(keys.nav_goal, NavGoal(goal_id="long", x=10.0, y=-4.0))
    assert recorder.wait_for(lambda _: len(nav_states(recorder, "long")) >= 3)
    sender.put(keys.nav_cancel, NavCancel(goal_id="long"))
    assert recorder.wait_for(
        lambda _: any(s["status"] == "canceled" for s in nav_states(recorder, "long"))
    )
    stopped_at = world.snapshot()["robot"][:2]
    n = len(recorder.on("nav/state"))
    assert recorder.wait_for(lambda _: len(recorder.on("nav/state")) >= n + 3)
    assert world.snapshot()["robot"][:2] == pytest.approx(stopped_at)
    assert stopped_at[0] < 9.0, "canceled well before the goal"
    assert nav_states(recorder, "long")[-1]["status"] == "canceled"


def test_gesture_is_held_then_succeeds(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder, world_factory
) -> None:
    sender, worlds = world_factory
    start_world(zenoh_net, keys, hall, worlds)
    centre = hall.scenario.landmark("west_sign").center
    sender.put(
        keys.gesture_point,
        PointGesture(gesture_id="p1", landmark="west_sign", x=centre[0], y=centre[1], z=centre[2]),
    )
    assert recorder.wait_for(lambda _: ("p1", "succeeded") in gestures(recorder))
    assert gestures(recorder).index(("p1", "active")) < gestures(recorder).index(
        ("p1", "succeeded")
    )
    sender.put(keys.gesture_point, PointGesture(gesture_id="p2", landmark="no_such", x=0, y=0, z=1))
    assert recorder.wait_for(lambda _: ("p2", "aborted") in gestures(recorder))
    bad = [s for s in recorder.on("gesture/state") if s["gesture_id"] == "p2"]
    assert "no_such" in bad[0]["detail"]
    # a new gesture replaces one being held
    long_hold = PointGesture(gesture_id="p3", landmark="west_sign", x=0, y=0, z=1, hold_s=60.0)
    sender.put(keys.gesture_point, long_hold)
    sender.put(keys.gesture_point, long_hold.model_copy(update={"gesture_id": "p4", "hold_s": 0.5}))
    assert recorder.wait_for(lambda _: ("p4", "succeeded") in gestures(recorder))
    assert ("p3", "aborted") in gestures(recorder)
    assert ("p3", "succeeded") not in gestures(recorder)


def gestures(rec: Recorder) -> list[tuple[str, str]]:
    return [(s["gesture_id"], s["status"]) for s in rec.on("gesture/state")]


def test_visitor_is_perceived_with_its_preset(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder, world_factory
) -> None:
    _, worlds = world_factory
    start_world(zenoh_net, keys, hall, worlds, visitor_id="kid", visitor_preset="child")
    assert recorder.wait_for(lambda _: len(recorder.on("perception/human/kid")) >= 2)
    state = recorder.on("perception/human/kid")[-1]
    assert state["visitor_id"] == "kid"
    assert (state["x"], state["y"]) == pytest.approx((0.75, 0.0))
    assert state["eye_height_m"] == pytest.approx(1.1)
    assert state["speed_mps"] == pytest.approx(0.6)
    assert state["yaw"] == pytest.approx(math.pi)  # facing the robot at the desk


def test_unknown_preset_and_start_off_the_grid_are_refused(hall: Hall) -> None:
    with pytest.raises(ValueError, match="unknown visitor preset 'giant'"):
        World(
            scenario=hall.scenario,
            session=None,  # type: ignore[arg-type]  # refused before any Zenoh use
            keys=Keys(),
            config=WorldConfig(visitor_preset="giant"),
            navgrid=hall.navgrid,
        )
    with pytest.raises(ValueError, match="off the navigation grid"):
        World(
            scenario=hall.scenario,
            session=None,  # type: ignore[arg-type]
            keys=Keys(),
            config=WorldConfig(visitor_start={"x": 2.0, "y": -2.0}),
            navgrid=hall.navgrid,
        )


def _ask(sender: Sender, keys: Keys, x: float, y: float) -> None:
    sender.put(
        keys.dialogue_say,
        Utterance(request_id="r1", act="ask_to_follow", text="Follow me", target=Pose2(x=x, y=y)),
    )


@pytest.mark.parametrize(
    ("policy", "expect"),
    [("always", "arrives"), ("never", "stays"), ("stop-after:1.0", "stops")],
)
def test_visitor_follows_as_willingly_as_its_policy_says(
    zenoh_net: ZenohNet,
    keys: Keys,
    hall: Hall,
    recorder: Recorder,
    world_factory,
    policy: str,
    expect: str,
) -> None:
    sender, worlds = world_factory
    world = start_world(zenoh_net, keys, hall, worlds, follow=policy)
    _ask(sender, keys, 1.4, 2.6)
    target = np.array([1.4, 2.6])
    start = np.array([0.75, 0.0])

    def visitor_xy() -> np.ndarray:
        return np.array(world.snapshot()["visitor"][:2])

    def settled(_: object) -> bool:
        return world.snapshot()["visitor_mode"] != "following"

    n = len(recorder.on("perception/human/visitor"))
    assert recorder.wait_for(lambda _: len(recorder.on("perception/human/visitor")) >= n + 5)
    assert recorder.wait_for(settled)
    xy = visitor_xy()
    if expect == "arrives":
        assert xy == pytest.approx(target)
        last = recorder.on("perception/human/visitor")[-1]
        assert recorder.wait_for(
            lambda _: recorder.on("perception/human/visitor")[-1]["x"] == pytest.approx(1.4)
        ), last
    elif expect == "stays":
        assert xy == pytest.approx(start)
    else:
        walked = float(np.hypot(*(xy - start)))
        assert 0.3 < walked < float(np.hypot(*(target - start)))  # 1 s at 0.8 m/s, then stops
        assert world.snapshot()["visitor_mode"] == "stopped"
        _ask(sender, keys, 1.4, 2.6)  # asked again in the same request: no more will to walk
        n = len(recorder.on("perception/human/visitor"))
        assert recorder.wait_for(lambda _: len(recorder.on("perception/human/visitor")) >= n + 3)
        assert visitor_xy() == pytest.approx(xy)


def test_visitor_walks_off_after_farewell_and_a_new_one_steps_up(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder, world_factory
) -> None:
    from guide_msgs.messages import GuidanceRequest, TaskResult

    sender, worlds = world_factory
    world = start_world(zenoh_net, keys, hall, worlds)
    sender.put(
        keys.dialogue_request,
        GuidanceRequest(request_id="r1", visitor_id="visitor", destination="cafe"),
    )
    # two keys keep no order between them: let the request land first, as it does for real
    assert recorder.wait_for(lambda _: world.snapshot()["destination"] == "cafe")
    sender.put(keys.dialogue_say, Utterance(request_id="r1", act="farewell", text="Goodbye"))
    assert recorder.wait_for(lambda _: world.snapshot()["visitor_mode"] == "leaving")
    n = len(recorder.on("perception/human/visitor"))
    assert recorder.wait_for(lambda _: len(recorder.on("perception/human/visitor")) >= n + 3)
    xy = np.array(world.snapshot()["visitor"][:2])
    cafe = np.array([-1.5, 3.5])
    assert np.hypot(*(xy - cafe)) < np.hypot(*(np.array([0.75, 0.0]) - cafe)) - 0.5
    sender.put(keys.task_result, TaskResult(request_id="r1", outcome="succeeded"))
    assert recorder.wait_for(lambda _: world.snapshot()["visitor_mode"] == "waiting")
    assert world.snapshot()["visitor"][:2] == pytest.approx((0.75, 0.0))


def test_malformed_payloads_are_logged_and_dropped(
    zenoh_net: ZenohNet,
    keys: Keys,
    hall: Hall,
    recorder: Recorder,
    world_factory,
    caplog: pytest.LogCaptureFixture,
) -> None:
    sender, worlds = world_factory
    start_world(zenoh_net, keys, hall, worlds)
    caplog.set_level(logging.WARNING, logger="guide_agent.net.transport")
    garbage = [
        b"",
        b"\xff\xfe",
        b"[1, 2]",
        b'{"goal_id": "", "x": "NaN", "y": 1}',
        b'{"goal_id": "", "x": 1e999, "y": 0}',
        b"{" * 10000,
    ]
    for key in (
        keys.nav_goal,
        keys.nav_cancel,
        keys.gesture_point,
        keys.dialogue_say,
        keys.dialogue_request,
        keys.task_result,
    ):
        for payload in garbage:
            sender.put(key, payload)
    sender.put(keys.nav_goal, NavGoal(goal_id="ok", x=-1.0, y=1.0))
    assert recorder.wait_for(
        lambda _: any(s["status"] == "succeeded" for s in nav_states(recorder, "ok"))
    )

    def dropped() -> list[logging.LogRecord]:
        return [r for r in caplog.records if "dropped malformed" in r.getMessage()]

    # samples on different keys keep no order between them: wait for all of them
    assert recorder.wait_for(lambda _: len(dropped()) >= 6 * len(garbage))
    assert len(dropped()) == 6 * len(garbage)
    assert all("\n" not in r.getMessage() for r in dropped())


def test_follow_policy_parses_and_refuses_nonsense() -> None:
    assert FollowPolicy.parse("stop-after:2.5") == FollowPolicy(kind="stop-after", after_s=2.5)
    assert str(FollowPolicy.parse("never")) == "never"
    for bad in ("sometimes", "stop-after:", "stop-after:-1", "stop-after:nan"):
        with pytest.raises(ValueError, match="--follow"):
            FollowPolicy.parse(bad)


def test_sim_command_serves_and_stops_cleanly_on_sigterm(
    zenoh_net: ZenohNet, keys: Keys, hall: Hall, recorder: Recorder
) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "guide_agent",
            "sim",
            str(hall.root),
            "--robot",
            keys.robot,
            "--connect",
            zenoh_net.endpoint,
            "--time-scale",
            "20",
            "--visitor-preset",
            "child",
            "--visitor-start",
            "-1.0",
            "2.0",
            "--rate-hz",
            "20",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_for_token(zenoh_net.hub, keys.alive(SIM), timeout_s=30.0)
        sender = Sender(zenoh_net.session(), keys)
        sender.put(keys.nav_goal, NavGoal(goal_id="cli", x=1.4, y=2.6))
        assert recorder.wait_for(
            lambda _: any(s["status"] == "succeeded" for s in nav_states(recorder, "cli"))
        )
        human = recorder.on("perception/human/visitor")[-1]
        assert (human["x"], human["y"], human["eye_height_m"]) == pytest.approx((-1.0, 2.0, 1.1))
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0, proc.stderr.read() if proc.stderr else ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not wait_for_token(zenoh_net.hub, keys.alive(SIM), timeout_s=0.5), "token withdrawn"


def test_unknown_scenario_exits_2_with_one_line() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "guide_agent", "sim", "no_such_scenario"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "unknown scenario 'no_such_scenario'" in proc.stderr


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--follow", "sometimes"], "--follow"),
        (["--visitor-preset", "giant"], "unknown visitor preset"),
        (["--time-scale", "-3"], "--time-scale"),
        (["--visitor-start", "40", "0"], "visitor start (40.00, 0.00) is off the navigation"),
        (["--robot-start", "2", "-3"], "robot start (2.00, -3.00) is off the navigation"),
    ],
)
def test_bad_command_line_exits_2_with_one_line(
    hall: Hall, argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from guide_agent.cli import main

    assert main(["sim", str(hall.root), *argv, "--listen", "tcp/127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and message in lines[0], err
    assert lines[0].startswith("guide-agent sim: error:")
