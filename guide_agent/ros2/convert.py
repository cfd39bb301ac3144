"""ROS 2 messages to and from plain numbers: poses, headers, paths, the action's status array. The
map frame is the scenario's frame (x, y as in the scenario, z up, REP 103): align the scenario's
mesh with the robot's map once and both speak the same coordinates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from action_msgs.msg import GoalStatusArray
from action_msgs.srv import CancelGoal
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PointStamped, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
from std_msgs.msg import Header


def stamp_of(seconds: float) -> Time:
    whole = math.floor(seconds)
    return Time(sec=int(whole), nanosec=min(int((seconds - whole) * 1e9), 999_999_999))


def seconds_of(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` as seconds (0 for an unset stamp)."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def header(frame_id: str, now_s: float) -> Header:
    return Header(frame_id=frame_id, stamp=stamp_of(now_s))


def quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def yaw_of(q: Any) -> float:
    """The heading (rotation about z) of a quaternion, whatever its tilt."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Pose:
    return Pose(position=Point(x=float(x), y=float(y), z=float(z)), orientation=quaternion(yaw))


def pose_stamped(
    *, frame_id: str, now_s: float, x: float, y: float, z: float = 0.0, yaw: float = 0.0
) -> PoseStamped:
    return PoseStamped(header=header(frame_id, now_s), pose=pose(x, y, z, yaw))


def point_stamped(*, frame_id: str, now_s: float, x: float, y: float, z: float) -> PointStamped:
    return PointStamped(
        header=header(frame_id, now_s), point=Point(x=float(x), y=float(y), z=float(z))
    )


def path(*, frame_id: str, now_s: float, points: Sequence[tuple[float, float]], z: float) -> Path:
    """A ``nav_msgs/Path`` through ``points``, each pose facing the next."""
    poses = []
    for i, (x, y) in enumerate(points):
        # toward the next point; the last one keeps the heading of the leg that reached it
        leg = min(i, len(points) - 2)
        if leg < 0:  # a single point: no heading
            yaw = 0.0
        else:
            (ax, ay), (bx, by) = points[leg], points[leg + 1]
            yaw = math.atan2(by - ay, bx - ax)
        poses.append(pose_stamped(frame_id=frame_id, now_s=now_s, x=x, y=y, z=z, yaw=yaw))
    return Path(header=header(frame_id, now_s), poses=poses)


def goal_statuses(message: GoalStatusArray) -> dict[bytes, tuple[int, float]]:
    """``{goal id: (status code, accepted at, s)}`` of a status array."""
    return {
        bytes(s.goal_info.goal_id.uuid): (int(s.status), seconds_of(s.goal_info.stamp))
        for s in message.status_list
    }


def cancel_request(nav2_id: bytes) -> Any:
    request = CancelGoal.Request()
    request.goal_info.goal_id.uuid = list(nav2_id)
    return request


#: action_msgs/srv/CancelGoal return codes, in words.
CANCEL_CODES = {0: "accepted", 1: "rejected", 2: "unknown goal id", 3: "goal already ended"}
