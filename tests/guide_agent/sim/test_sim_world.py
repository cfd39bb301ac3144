"""The pure simulated world, stepped by hand: no Zenoh session, no thread, no clock.

Oracles come from the test hall's plan (tests/guide_agent/scenes.py), the navigation grid's
own cells and plain arithmetic on speeds and times, never from the world's code.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from guide_agent.sim.config import WorldConfig
from guide_agent.sim.world import Outgoing, SimWorld
from guide_msgs.messages import (
    GestureCancel,
    GestureState,
    GuidanceRequest,
    HumanState,
    NavCancel,
    NavGoal,
    NavState,
    PointGesture,
    Pose2,
    TaskResult,
    Utterance,
)
from tests.guide_agent.conftest import TEST_RESOLUTION_M, Hall

ROBOT_SPEED_MPS = 0.8  # WorldConfig's default
VISITOR_SPEED_MPS = 0.8  # a visitor with no preset
VISITOR_AT_DESK = (0.75, 0.0)  # scenes.py: the visitor stands 0.75 m east of the base
PARTITION_X_M = 2.0  # scenes.py: the partition runs along x = 2 from the south wall to y = 0.5
PARTITION_NORTH_END_Y_M = 0.5
EPS_M = 1e-9


def make_world(hall: Hall, **config: object) -> SimWorld:
    cfg = WorldConfig(resolution_m=TEST_RESOLUTION_M, **config)
    return SimWorld(scenario=hall.scenario, config=cfg, navgrid=hall.navgrid)


def free_cell(hall: Hall, x: float, y: float) -> bool:
    cell = hall.navgrid.cell_of(x, y)
    return cell is not None and bool(hall.navgrid.free[cell])


def navs(out: list[Outgoing]) -> list[NavState]:
    return [o.message for o in out if isinstance(o.message, NavState)]


def humans(out: list[Outgoing]) -> list[HumanState]:
    return [o.message for o in out if isinstance(o.message, HumanState)]


def gestures(out: list[Outgoing]) -> list[tuple[str, str, str]]:
    return [
        (o.message.gesture_id, o.message.status, o.message.detail)
        for o in out
        if isinstance(o.message, GestureState)
    ]


def robot_xy(world: SimWorld) -> np.ndarray:
    return np.array(world.snapshot()["robot"][:2])


def visitor_xy(world: SimWorld) -> np.ndarray:
    return np.array(world.snapshot()["visitor"][:2])


def test_every_message_names_its_key_and_carries_no_stamp(hall: Hall) -> None:
    world = make_world(hall)
    out = world.step(0.0) + world.handle(NavGoal(goal_id="g", x=-1.0, y=1.0))
    out += world.handle(PointGesture(gesture_id="p", landmark="west_sign", x=0, y=0, z=1))
    expected = {HumanState: "human", NavState: "nav_state", GestureState: "gesture_state"}
    assert {type(o.message) for o in out} == set(expected)
    for o in out:
        assert o.topic == expected[type(o.message)]
        assert getattr(o.message, "stamp", None) is None  # the node stamps with its clock


def test_goal_across_the_hall_is_driven_on_free_cells_at_the_robot_speed(hall: Hall) -> None:
    world = make_world(hall)
    goal = NavGoal(goal_id="g1", x=10.0, y=-4.0, yaw=0.5)  # beyond the partition
    first = navs(world.handle(goal))
    assert [(s.goal_id, s.status) for s in first] == [("g1", "active")]
    assert (first[0].x, first[0].y) == (0.0, 0.0)
    dt_s = 0.1
    xy = robot_xy(world)
    reported: list[NavState] = []
    walked_m, crossings = 0.0, 0
    for _ in range(1000):
        reported += navs(world.step(dt_s))
        now = robot_xy(world)
        step_m = float(np.hypot(*(now - xy)))
        assert step_m <= ROBOT_SPEED_MPS * dt_s + EPS_M
        assert free_cell(hall, *now)
        if (xy[0] - PARTITION_X_M) * (now[0] - PARTITION_X_M) <= 0.0 and xy[0] != now[0]:
            # it crosses x = 2 only round the partition's north end
            assert min(xy[1], now[1]) > PARTITION_NORTH_END_Y_M
            crossings += 1
        walked_m += step_m
        xy = now
        if reported and reported[-1].status == "succeeded":
            break
    assert crossings == 1
    assert all(free_cell(hall, s.x, s.y) for s in reported)
    final = reported[-1]
    assert (final.goal_id, final.status) == ("g1", "succeeded")
    assert (final.x, final.y, final.yaw) == pytest.approx((10.0, -4.0, 0.5), abs=1e-6)
    straight_m = math.hypot(10.0, -4.0)
    assert walked_m > straight_m  # a detour round the partition, not a straight line
    assert world.sim_time_s >= walked_m / ROBOT_SPEED_MPS - dt_s


def test_cancel_mid_way_stops_the_robot_where_it_is(hall: Hall) -> None:
    world = make_world(hall)
    world.handle(NavGoal(goal_id="long", x=10.0, y=-4.0))
    for _ in range(30):
        world.step(0.1)
    assert world.handle(NavCancel(goal_id="other")) == []  # not the current goal: ignored
    out = navs(world.handle(NavCancel(goal_id="long")))
    assert [(s.goal_id, s.status, s.detail) for s in out] == [
        ("long", "canceled", "canceled on request")
    ]
    stopped = robot_xy(world)
    assert 1.0 < float(np.hypot(*stopped)) <= ROBOT_SPEED_MPS * 3.0 + EPS_M
    for _ in range(20):
        later = navs(world.step(0.1))
        assert robot_xy(world) == pytest.approx(stopped)
        assert all((s.x, s.y) == pytest.approx(tuple(stopped)) for s in later)
        assert all(s.status == "canceled" for s in later)


def test_a_new_goal_replaces_the_active_one(hall: Hall) -> None:
    world = make_world(hall)
    world.handle(NavGoal(goal_id="far", x=11.0, y=0.0))
    world.step(0.5)
    out = navs(world.handle(NavGoal(goal_id="near", x=-1.0, y=2.0)))
    assert [(s.goal_id, s.status, s.detail) for s in out] == [
        ("far", "canceled", "replaced by goal near"),
        ("near", "active", ""),
    ]


@pytest.mark.parametrize(
    ("x", "y", "detail"),
    [
        (40.0, 0.0, "off the navigation grid"),  # off the map
        (2.0, -3.0, "off the navigation grid"),  # inside the partition
        (9.05, 3.05, "no path"),  # free floor in the closed pen
    ],
)
def test_a_goal_it_cannot_reach_is_aborted_and_the_robot_stays(
    hall: Hall, x: float, y: float, detail: str
) -> None:
    world = make_world(hall)
    out = navs(world.handle(NavGoal(goal_id="bad", x=x, y=y)))
    assert len(out) == 1 and (out[0].goal_id, out[0].status) == ("bad", "aborted")
    assert detail in out[0].detail
    for _ in range(10):
        world.step(0.2)
    assert robot_xy(world) == pytest.approx((0.0, 0.0))
    assert world.snapshot()["goal"] == ("bad", "aborted")


def test_a_gesture_is_done_after_its_hold_in_world_seconds(hall: Hall) -> None:
    world = make_world(hall)
    point = PointGesture(gesture_id="p1", landmark="west_sign", x=-2.0, y=0.0, z=1.8, hold_s=2.5)
    assert gestures(world.handle(point)) == [("p1", "active", "")]
    dt_s = 0.25  # exact in binary: 10 steps are exactly 2.5 s
    for k in range(1, 10):
        assert gestures(world.step(dt_s)) == [], f"done too early, after {k * dt_s} s"
    assert gestures(world.step(dt_s)) == [("p1", "succeeded", "")]
    assert gestures(world.step(dt_s)) == []  # once


def test_gestures_replaced_unknown_or_canceled_end_aborted(hall: Hall) -> None:
    world = make_world(hall)
    held = PointGesture(gesture_id="a", landmark="west_sign", x=0, y=0, z=1, hold_s=60.0)
    world.handle(held)
    out = gestures(world.handle(held.model_copy(update={"gesture_id": "b"})))
    assert out == [("a", "aborted", "replaced by gesture b"), ("b", "active", "")]
    unknown = PointGesture(gesture_id="c", landmark="no_such", x=0, y=0, z=1)
    assert gestures(world.handle(unknown)) == [
        ("b", "aborted", "replaced by gesture c"),
        ("c", "aborted", "unknown landmark 'no_such'"),
    ]
    world.handle(held.model_copy(update={"gesture_id": "d"}))
    assert world.handle(GestureCancel(gesture_id="zzz")) == []
    assert gestures(world.handle(GestureCancel(gesture_id="d"))) == [("d", "aborted", "canceled")]
    assert all(gestures(world.step(1.0)) == [] for _ in range(70))  # never succeeds


def _ask(world: SimWorld, x: float, y: float) -> list[Outgoing]:
    say = Utterance(request_id="r1", act="ask_to_follow", text="Follow me", target=Pose2(x=x, y=y))
    return world.handle(say)


def _walk(hall: Hall, world: SimWorld, *, seconds: float, dt_s: float) -> float:
    """Step the world; the visitor's walked distance, checking each step's speed and cell."""
    xy, walked_m = visitor_xy(world), 0.0
    for _ in range(round(seconds / dt_s)):
        world.step(dt_s)
        now = visitor_xy(world)
        step_m = float(np.hypot(*(now - xy)))
        assert step_m <= VISITOR_SPEED_MPS * dt_s + EPS_M
        assert free_cell(hall, *now)
        walked_m, xy = walked_m + step_m, now
    return walked_m


def test_a_visitor_who_always_follows_walks_to_the_target(hall: Hall) -> None:
    world = make_world(hall, follow="always")
    assert _ask(world, 1.4, 2.6) == []
    walked_m = _walk(hall, world, seconds=20.0, dt_s=0.1)
    assert visitor_xy(world) == pytest.approx((1.4, 2.6), abs=1e-6)
    assert world.snapshot()["visitor_mode"] == "waiting"
    assert walked_m >= math.hypot(1.4 - VISITOR_AT_DESK[0], 2.6 - VISITOR_AT_DESK[1])
    assert humans(world.step(world.state_period_s))[-1].x == pytest.approx(1.4)


def test_a_visitor_who_never_follows_does_not_move(hall: Hall) -> None:
    world = make_world(hall, follow="never")
    _ask(world, 1.4, 2.6)
    reported: list[HumanState] = []
    for _ in range(100):
        reported += humans(world.step(0.1))
    assert visitor_xy(world) == pytest.approx(VISITOR_AT_DESK)
    assert reported and all((h.x, h.y) == pytest.approx(VISITOR_AT_DESK) for h in reported)


def test_a_visitor_who_stops_after_a_while_walks_that_long_only(hall: Hall) -> None:
    world = make_world(hall, follow="stop-after:1.0")
    _ask(world, 1.4, 2.6)
    walked_m = _walk(hall, world, seconds=5.0, dt_s=0.1)
    assert VISITOR_SPEED_MPS * 1.0 - 0.01 < walked_m <= VISITOR_SPEED_MPS * 1.0 + 1e-6
    assert world.snapshot()["visitor_mode"] == "stopped"
    stopped = visitor_xy(world)
    _ask(world, 1.4, 2.6)  # the same request: no more will to walk
    assert _walk(hall, world, seconds=2.0, dt_s=0.1) == 0.0
    assert visitor_xy(world) == pytest.approx(stopped)
    # a new request gives it a new second of will
    world.handle(GuidanceRequest(request_id="r2", visitor_id="visitor", destination="cafe"))
    _ask(world, 1.4, 2.6)
    assert _walk(hall, world, seconds=2.0, dt_s=0.1) > 0.5


def test_the_visitor_walks_off_after_farewell_and_a_new_one_steps_up(hall: Hall) -> None:
    world = make_world(hall)
    world.handle(GuidanceRequest(request_id="r1", visitor_id="visitor", destination="cafe"))
    world.handle(Utterance(request_id="r1", act="farewell", text="Goodbye"))
    assert world.snapshot()["visitor_mode"] == "leaving"
    _walk(hall, world, seconds=2.0, dt_s=0.1)
    cafe = np.array([-1.5, 3.5])  # scenes.py
    desk_to_cafe_m = float(np.hypot(*(np.array(VISITOR_AT_DESK) - cafe)))
    assert float(np.hypot(*(visitor_xy(world) - cafe))) < desk_to_cafe_m - 0.5
    assert world.handle(TaskResult(request_id="other", outcome="succeeded")) == []
    out = humans(world.handle(TaskResult(request_id="r1", outcome="succeeded")))
    assert [(h.x, h.y) for h in out] == [pytest.approx(VISITOR_AT_DESK)]
    assert out[0].yaw == pytest.approx(math.pi)  # facing the robot at the base
    assert world.snapshot()["visitor_mode"] == "waiting"


@pytest.mark.parametrize(("time_scale", "rate_hz", "expected"), [(1.0, 8.0, 9), (4.0, 8.0, 3)])
def test_states_go_out_at_the_rate_per_wall_second(
    hall: Hall, time_scale: float, rate_hz: float, expected: int
) -> None:
    world = make_world(hall, time_scale=time_scale, rate_hz=rate_hz)
    out: list[Outgoing] = []
    for _ in range(32):  # 1 world second in exact steps
        out += world.step(1.0 / 32.0)
    # at once, then every time_scale / rate_hz world seconds: 1 + 1 s / period
    assert expected == 1 + int(1.0 / (time_scale / rate_hz))
    assert len(humans(out)) == expected
    assert len(navs(out)) == expected


def test_a_negative_step_is_refused(hall: Hall) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        make_world(hall).step(-0.1)


def test_the_pure_world_imports_without_zenoh() -> None:
    code = "import sys, guide_agent.sim.world; print('zenoh' in sys.modules)"
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == "False"
