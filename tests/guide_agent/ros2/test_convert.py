"""ROS 2 messages from plain numbers and back, checked by hand: headings, stamps, a path's
poses, the action status array."""

from __future__ import annotations

import math

import pytest
from action_msgs.msg import GoalStatus, GoalStatusArray

from guide_agent.ros2 import convert


@pytest.mark.parametrize("yaw", [0.0, 0.5, math.pi / 2, -2.0, 3.0])
def test_a_heading_survives_the_quaternion(yaw: float) -> None:
    q = convert.quaternion(yaw)
    assert (q.z, q.w) == pytest.approx((math.sin(yaw / 2), math.cos(yaw / 2)))
    assert convert.yaw_of(q) == pytest.approx(yaw)


def test_stamps_split_into_seconds_and_nanoseconds() -> None:
    t = convert.stamp_of(1798066680.25)
    assert (t.sec, t.nanosec) == (1798066680, 250_000_000)
    assert convert.seconds_of(t) == pytest.approx(1798066680.25)


def test_each_pose_of_a_path_faces_the_next_and_the_last_keeps_its_leg() -> None:
    path = convert.path(frame_id="map", now_s=0.0, points=[(0, 0), (2, 0), (2, 3)], z=0.5)
    assert [p.header.frame_id for p in path.poses] == ["map"] * 3
    headings = [math.degrees(convert.yaw_of(p.pose.orientation)) for p in path.poses]
    assert headings == pytest.approx([0.0, 90.0, 90.0])
    assert [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in path.poses] == [
        (0.0, 0.0, 0.5),
        (2.0, 0.0, 0.5),
        (2.0, 3.0, 0.5),
    ]
    (alone,) = convert.path(frame_id="map", now_s=0.0, points=[(1, 1)], z=0.0).poses
    assert convert.yaw_of(alone.pose.orientation) == 0.0


def test_a_status_array_reads_as_ids_codes_and_acceptance_times() -> None:
    s = GoalStatus(status=GoalStatus.STATUS_EXECUTING)
    s.goal_info.goal_id.uuid = list(range(16))
    s.goal_info.stamp.sec, s.goal_info.stamp.nanosec = 100, 500_000_000
    assert convert.goal_statuses(GoalStatusArray(status_list=[s])) == {bytes(range(16)): (2, 100.5)}
    request = convert.cancel_request(bytes(range(16)))
    assert bytes(request.goal_info.goal_id.uuid) == bytes(range(16))
