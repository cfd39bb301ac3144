"""The bridge's bookkeeping, without ROS: which Nav2 goal is ours and how it ends, and what of
a people tracker's poses reaches the agent. Oracles: the action status codes of action_msgs
and poses whose speed is known by hand."""

from __future__ import annotations

import math

from guide_agent.ros2.tracking import (
    STATUS_ABORTED,
    STATUS_ACCEPTED,
    STATUS_CANCELED,
    STATUS_EXECUTING,
    STATUS_SUCCEEDED,
    Dropped,
    GoalTracker,
    VisitorFix,
    VisitorTrack,
)

OLD, OURS, OTHER = b"o" * 16, b"u" * 16, b"x" * 16


def test_our_goal_is_the_new_one_and_its_end_is_reported() -> None:
    tracker = GoalTracker()
    tracker.status({OLD: (STATUS_SUCCEEDED, 10.0)})  # Nav2's history before we sent anything
    assert tracker.sent("g1", now_s=100.0).status == "active"
    assert tracker.status({OLD: (STATUS_SUCCEEDED, 10.0)}) is None  # not ours: still active
    assert tracker.report is not None and tracker.report.status == "active"
    assert tracker.status({OLD: (STATUS_SUCCEEDED, 10.0), OURS: (STATUS_EXECUTING, 100.1)}) is None
    assert tracker.nav2_id == OURS
    end = tracker.status({OLD: (STATUS_SUCCEEDED, 10.0), OURS: (STATUS_SUCCEEDED, 100.1)})
    assert end is not None and (end.goal_id, end.status) == ("g1", "succeeded")


def test_aborted_and_canceled_by_nav2_say_so() -> None:
    for code, status in ((STATUS_ABORTED, "aborted"), (STATUS_CANCELED, "canceled")):
        tracker = GoalTracker()
        tracker.sent("g1", now_s=0.0)
        tracker.status({OURS: (STATUS_ACCEPTED, 0.1)})
        end = tracker.status({OURS: (code, 0.1)})
        assert end is not None and end.status == status and "Nav2" in end.detail


def test_a_quick_goal_first_seen_ended_is_ours_only_if_accepted_after_we_sent_it() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=100.0)
    # an ended goal accepted long before ours (another client's, seen late) is not ours
    assert tracker.status({OLD: (STATUS_SUCCEEDED, 50.0)}) is None
    assert tracker.nav2_id is None
    end = tracker.status({OLD: (STATUS_SUCCEEDED, 50.0), OURS: (STATUS_SUCCEEDED, 100.2)})
    assert end is not None and end.status == "succeeded" and tracker.nav2_id == OURS


def test_another_goal_pre_empts_ours() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    end = tracker.status({OURS: (STATUS_EXECUTING, 0.1), OTHER: (STATUS_EXECUTING, 3.0)})
    assert end is not None and end.status == "aborted" and "pre-empted" in end.detail
    # what Nav2 says of ours afterwards changes nothing: the agent already heard "aborted"
    assert tracker.status({OURS: (STATUS_SUCCEEDED, 0.1), OTHER: (STATUS_EXECUTING, 3.0)}) is None
    assert tracker.report is not None and tracker.report.status == "aborted"


def test_nav2_ending_ours_as_it_takes_another_is_a_pre_emption() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    end = tracker.status({OURS: (STATUS_ABORTED, 0.1), OTHER: (STATUS_EXECUTING, 3.0)})
    assert end is not None and end.status == "aborted" and "pre-empted" in end.detail


def test_ours_succeeding_as_another_comes_is_a_success() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    end = tracker.status({OURS: (STATUS_SUCCEEDED, 0.1), OTHER: (STATUS_EXECUTING, 3.0)})
    assert end is not None and end.status == "succeeded"


def test_our_own_next_goal_replaces_the_last_without_failing_it() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    tracker.sent("g2", now_s=1.0)
    end = tracker.status({OURS: (STATUS_ABORTED, 0.1), OTHER: (STATUS_EXECUTING, 1.1)})
    assert end is None  # g1's end is Nav2 replacing it with g2, which is ours now
    assert tracker.nav2_id == OTHER
    assert tracker.report is not None and (tracker.report.goal_id, tracker.report.status) == (
        "g2",
        "active",
    )


def test_a_goal_nav2_never_takes_fails_after_the_timeout() -> None:
    tracker = GoalTracker(taken_timeout_s=5.0)
    tracker.sent("g1", now_s=100.0)
    assert tracker.tick(now_s=104.9) is None
    end = tracker.tick(now_s=105.0)
    assert end is not None and end.status == "aborted" and "did not take the goal" in end.detail
    assert tracker.tick(now_s=106.0) is None  # said once


def test_a_goal_taken_in_time_does_not_time_out() -> None:
    tracker = GoalTracker(taken_timeout_s=5.0)
    tracker.sent("g1", now_s=100.0)
    tracker.status({OURS: (STATUS_EXECUTING, 100.5)})
    assert tracker.tick(now_s=200.0) is None


def test_a_cancel_before_nav2_took_the_goal_waits_for_its_id() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    assert tracker.cancel("g1") is None  # no Nav2 id yet
    assert tracker.cancel_due() is None
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    assert tracker.cancel_due() == OURS
    assert tracker.cancel_due() is None  # once


def test_a_cancel_that_comes_after_the_next_goal_still_names_the_old_one() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    tracker.sent("g2", now_s=1.0)  # the agent's next goal overtook its cancel of g1
    assert tracker.cancel("g1") == OURS
    assert tracker.report is not None and tracker.report.goal_id == "g2"


def test_a_cancel_of_another_goal_is_ignored() -> None:
    tracker = GoalTracker()
    tracker.sent("g1", now_s=0.0)
    tracker.status({OURS: (STATUS_EXECUTING, 0.1)})
    assert tracker.cancel("g0") is None
    assert tracker.cancel("g1") == OURS


def _pose(track: VisitorTrack, x: float, y: float, t: float, **kw: object) -> VisitorFix | Dropped:
    fields: dict = {"frame_id": "map", "x": x, "y": y, "z": 1.6, "yaw": 0.0}
    fields.update(kw)
    return track.update(stamp_s=t, now_s=t, **fields)


def test_walking_speed_from_successive_poses() -> None:
    track = VisitorTrack()
    first = _pose(track, 0.0, 0.0, 10.0)
    assert isinstance(first, VisitorFix) and first.speed_mps is None  # not walked yet
    # 0.3 m then 0.4 m sideways in 0.5 s each: 0.6 m/s, then 0.8 m/s
    a = _pose(track, 0.3, 0.0, 10.5)
    assert isinstance(a, VisitorFix) and a.speed_mps is not None
    assert math.isclose(a.speed_mps, 0.6)
    b = _pose(track, 0.3, 0.4, 11.0)
    assert isinstance(b, VisitorFix) and b.speed_mps is not None
    assert math.isclose(b.speed_mps, 0.7 * 0.6 + 0.3 * 0.8)
    # standing still keeps their walking speed (the planner needs how fast they walk)
    c = _pose(track, 0.3, 0.4, 12.0)
    assert isinstance(c, VisitorFix) and c.speed_mps == b.speed_mps
    assert (c.x, c.y, c.eye_height_m) == (0.3, 0.4, 1.6)


def test_poses_the_agent_must_not_get_are_dropped_with_a_reason() -> None:
    track = VisitorTrack(frame_id="map", stale_s=5.0)
    odom = _pose(track, 1.0, 1.0, 10.0, frame_id="odom")
    assert isinstance(odom, Dropped) and "'odom'" in odom.line and "'map'" in odom.line
    nan = _pose(track, math.nan, 1.0, 10.0)
    assert isinstance(nan, Dropped) and "non-finite" in nan.line
    old = track.update(frame_id="map", x=1.0, y=1.0, z=1.6, yaw=0.0, stamp_s=1.0, now_s=10.0)
    assert isinstance(old, Dropped) and "stale" in old.line
    assert track.last_seen_s is None  # none of them counts as seeing the visitor
    assert isinstance(_pose(track, 1.0, 1.0, 10.0, frame_id="/map"), VisitorFix)


def test_a_z_that_is_no_eye_height_is_sent_without_one() -> None:
    track = VisitorTrack()
    floor = _pose(track, 1.0, 1.0, 10.0, z=0.0)  # a tracker that reports feet on the floor
    assert isinstance(floor, VisitorFix) and floor.eye_height_m is None
    child = _pose(track, 1.0, 1.0, 10.1, z=1.1)
    assert isinstance(child, VisitorFix) and child.eye_height_m == 1.1
