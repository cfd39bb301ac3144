"""MoveTo: the robot drives to a pose through NavGoal/NavState, and is stopped (NavCancel) when
pre-empted or too slow."""

from __future__ import annotations

from py_trees.common import Status

from behaviours.navigation import MoveTo
from svp.models import Pose2
from tests.behaviours.support import FakePeers, Harness


def _move(harness: Harness) -> MoveTo:
    return MoveTo("Move", target=lambda b: Pose2(x=3.0, y=1.8, yaw=0.5))


def test_move_succeeds_when_navigation_reports_arrival(harness: Harness, peers: FakePeers) -> None:
    move = _move(harness)
    assert harness.run(move) == Status.SUCCESS
    assert [(g.x, g.y, g.yaw) for g in peers.goals] == [(3.0, 1.8, 0.5)]
    assert harness.get("nav_state") is not None and harness.get("nav_state").x == 3.0
    assert peers.cancels == []


def test_move_fails_with_navigation_detail_when_aborted(harness: Harness, peers: FakePeers) -> None:
    peers.nav_mode = "abort"
    move = _move(harness)
    assert harness.run(move) == Status.FAILURE
    assert "aborted" in harness.get("failure") and "off the navigation grid" in harness.get(
        "failure"
    )


def test_preempted_move_sends_nav_cancel(harness: Harness, peers: FakePeers) -> None:
    peers.nav_mode = "hang"
    move = _move(harness)
    harness.run(move, until=lambda: bool(peers.goals))
    assert move.status == Status.RUNNING
    goal_id = peers.goals[-1].goal_id
    move.stop(Status.INVALID)  # what a parent does on pre-emption
    assert harness.wait_for(lambda: bool(peers.cancels))
    assert [c.goal_id for c in peers.cancels] == [goal_id]


def test_finished_move_is_not_cancelled_when_its_parent_resets(
    harness: Harness, peers: FakePeers
) -> None:
    move = _move(harness)
    assert harness.run(move) == Status.SUCCESS
    move.stop(Status.INVALID)  # parents also invalidate finished children
    harness.wait_for(lambda: bool(peers.cancels), guard_s=0.3)
    assert peers.cancels == []


def test_move_times_out_and_stops_the_robot(harness: Harness, peers: FakePeers) -> None:
    peers.nav_mode = "hang"
    move = _move(harness)
    # world seconds: 0.1 s at time scale 20
    bounded = harness.within(move, 2.0, "the robot did not arrive within 2 s")
    assert harness.run(bounded) == Status.FAILURE
    assert "did not arrive within 2 s" in harness.get("failure")
    assert harness.wait_for(lambda: bool(peers.cancels))
    assert [c.goal_id for c in peers.cancels] == [peers.goals[-1].goal_id]


def test_silent_navigation_fails_the_move_and_stops_the_robot(
    harness: Harness, peers: FakePeers
) -> None:
    peers.nav_mode = "hang"
    move = MoveTo(
        "Move",
        target=lambda b: Pose2(x=3.0, y=1.8),
        silence_s=2.0,
    )
    harness.run(move, until=lambda: bool(peers.goals))
    peers.stop()  # navigation dies: no more NavState
    assert harness.run(move) == Status.FAILURE
    assert harness.get("failure") == "navigation has not reported for 2 s"
