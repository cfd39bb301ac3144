"""A stand-in ROS 2 robot for the bridge's tests, written with rclpy only (no project code):
a Nav2-like base that drives to each ``goal_pose`` and reports the goal on
``navigate_to_pose/_action/status``, serves ``navigate_to_pose/_action/cancel_goal``, publishes
``amcl_pose`` (transient local, as AMCL does) and a tracked visitor on ``visitor_pose`` (z = eye
height) who walks to the visitor's placement RViz would show (``svp/markers``, ns ``visitor``).

Everything it hears is written as one JSON line per message to ``--log``, so a test reads what
a real robot would have received. Faults on demand: ``--abort-goals N`` aborts the first N
goals, ``--ignore-goals`` never takes one, ``--foreign-goal`` has another client's goal
pre-empt the first goal, ``--visitor-lost-after-s S`` stops the tracker S s after the first
goal, ``--visitor-frame F`` reports the visitor in another frame.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
import uuid

import rclpy
from action_msgs.msg import GoalInfo, GoalStatus, GoalStatusArray
from action_msgs.srv import CancelGoal
from geometry_msgs.msg import PointStamped, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_action_status_default,
)
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

RELIABLE = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
RATE_HZ = 20.0


class Robot:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.node = rclpy.create_node("stand_in_robot", namespace=args.namespace or None)
        self.log_file = open(args.log, "a", buffering=1)  # noqa: SIM115 - one line per message
        self.lock = threading.Lock()
        self.robot = [*args.start, 0.0]
        self.visitor = [*args.visitor_start]
        self.visitor_target: tuple[float, float] | None = None
        self.goals: list[dict] = []  # {"uuid", "status", "x", "y", "stamp", "abort_at"}
        self.goal_count = 0
        self.first_goal_at: float | None = None
        self.foreign_at: float | None = None  # when another client's goal appears
        n = self.node
        self.amcl = n.create_publisher(PoseWithCovarianceStamped, "amcl_pose", LATCHED)
        self.visitor_pub = n.create_publisher(PoseStamped, "visitor_pose", RELIABLE)
        self.status = n.create_publisher(
            GoalStatusArray, "navigate_to_pose/_action/status", qos_profile_action_status_default
        )
        n.create_subscription(PoseStamped, "goal_pose", self.on_goal, RELIABLE)
        n.create_subscription(PointStamped, "point_at", self.on_point, RELIABLE)
        n.create_subscription(String, "speech", self.on_speech, RELIABLE)
        n.create_subscription(MarkerArray, "svp/markers", self.on_markers, LATCHED)
        n.create_subscription(Path, "svp/route", self.on_route, LATCHED)
        n.create_service(CancelGoal, "navigate_to_pose/_action/cancel_goal", self.on_cancel)
        n.create_timer(1.0 / RATE_HZ, self.step)
        n.create_timer(0.05, self.check_matched)
        self.matched = False
        self.write("up", namespace=n.get_namespace())

    def check_matched(self) -> None:
        """Say once that every topic the bridge uses has its other end (the test waits for it
        before the first message, as discovery takes up to a second)."""
        if self.matched:
            return
        n = self.node
        heard = ("goal_pose", "point_at", "speech", "svp/markers", "svp/route")
        sent = ("amcl_pose", "visitor_pose", "navigate_to_pose/_action/status")
        if all(n.count_publishers(t) for t in heard) and all(n.count_subscribers(t) for t in sent):
            self.matched = True
            self.write("matched")

    def write(self, topic: str, **fields: object) -> None:
        self.log_file.write(json.dumps({"topic": topic, "t": time.time(), **fields}) + "\n")

    # -- what the bridge sends --------------------------------------------------------------

    def on_goal(self, msg: PoseStamped) -> None:
        p = msg.pose.position
        self.write("goal_pose", frame=msg.header.frame_id, x=p.x, y=p.y)
        with self.lock:
            self.goal_count += 1
            if self.first_goal_at is None:
                self.first_goal_at = time.time()
            if self.args.ignore_goals:
                return
            for g in self.goals:
                if g["status"] in (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING):
                    g["status"] = GoalStatus.STATUS_ABORTED  # pre-empted by the new goal
            abort = self.goal_count <= self.args.abort_goals
            self.goals.append(
                self.new_goal(p.x, p.y, abort_at=time.time() + 0.3 if abort else None)
            )
            if self.args.foreign_goal and self.goal_count == 1:
                self.foreign_at = time.time() + 1.0
        self.publish_status()

    def new_goal(self, x: float, y: float, *, abort_at: float | None) -> dict:
        return {
            "uuid": uuid.uuid4().bytes,
            "status": GoalStatus.STATUS_EXECUTING,
            "x": x,
            "y": y,
            "stamp": time.time(),
            "abort_at": abort_at,
        }

    def on_cancel(self, request: CancelGoal.Request, response: CancelGoal.Response):
        wanted = bytes(request.goal_info.goal_id.uuid)
        self.write("cancel_goal", uuid=wanted.hex())
        with self.lock:
            match = [g for g in self.goals if g["uuid"] == wanted]
            if not match:
                response.return_code = CancelGoal.Response.ERROR_UNKNOWN_GOAL_ID
            elif match[0]["status"] not in (
                GoalStatus.STATUS_ACCEPTED,
                GoalStatus.STATUS_EXECUTING,
            ):
                response.return_code = CancelGoal.Response.ERROR_GOAL_TERMINATED
            else:
                match[0]["status"] = GoalStatus.STATUS_CANCELED
                response.return_code = CancelGoal.Response.ERROR_NONE
                response.goals_canceling = [GoalInfo(goal_id=request.goal_info.goal_id)]
        self.publish_status()
        return response

    def on_point(self, msg: PointStamped) -> None:
        p = msg.point
        self.write("point_at", frame=msg.header.frame_id, x=p.x, y=p.y, z=p.z)

    def on_speech(self, msg: String) -> None:
        self.write("speech", text=msg.data)

    def on_markers(self, msg: MarkerArray) -> None:
        parts = [
            {
                "ns": m.ns,
                "id": m.id,
                "type": m.type,
                "action": m.action,
                "frame": m.header.frame_id,
                "xyz": [m.pose.position.x, m.pose.position.y, m.pose.position.z],
                "points": [[q.x, q.y, q.z] for q in m.points],
            }
            for m in msg.markers
        ]
        for m in msg.markers:
            if m.ns == "visitor" and m.id == 0 and m.action == 0:
                with self.lock:
                    self.visitor_target = (m.pose.position.x, m.pose.position.y)
        self.write("markers", markers=parts, text=[m.text for m in msg.markers if m.text])

    def on_route(self, msg: Path) -> None:
        pts = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        self.write("route", frame=msg.header.frame_id, points=pts)

    # -- the world --------------------------------------------------------------------------

    def step(self) -> None:
        now = time.time()
        dt = 1.0 / RATE_HZ
        changed = False
        with self.lock:
            for g in self.goals:
                if g["status"] != GoalStatus.STATUS_EXECUTING:
                    continue
                if g["abort_at"] is not None and now >= g["abort_at"]:
                    g["status"] = GoalStatus.STATUS_ABORTED
                    changed = True
                    continue
                if move(self.robot, (g["x"], g["y"]), self.args.speed_mps * dt):
                    g["status"] = GoalStatus.STATUS_SUCCEEDED
                    changed = True
            if self.foreign_at is not None and now >= self.foreign_at:
                self.foreign_at = None
                for g in self.goals:
                    if g["status"] == GoalStatus.STATUS_EXECUTING:
                        g["status"] = GoalStatus.STATUS_ABORTED
                x, y = self.robot[0] + 0.5, self.robot[1]
                self.goals.append(self.new_goal(x, y, abort_at=None))
                changed = True
            if self.visitor_target is not None:
                move(self.visitor, self.visitor_target, self.args.visitor_speed_mps * dt)
            rx, ry, ryaw = self.robot
            vx, vy = self.visitor
            lost_after = self.args.visitor_lost_after_s
            tracked = not (
                lost_after is not None
                and self.first_goal_at is not None
                and now - self.first_goal_at > lost_after
            )
        if changed:
            self.publish_status()
        amcl = PoseWithCovarianceStamped()
        amcl.header.frame_id = "map"
        amcl.header.stamp = self.node.get_clock().now().to_msg()
        amcl.pose.pose.position.x, amcl.pose.pose.position.y = rx, ry
        amcl.pose.pose.orientation.z = math.sin(ryaw / 2)
        amcl.pose.pose.orientation.w = math.cos(ryaw / 2)
        self.amcl.publish(amcl)
        if tracked:
            v = PoseStamped()
            v.header.frame_id = self.args.visitor_frame
            v.header.stamp = amcl.header.stamp
            v.pose.position.x, v.pose.position.y = vx, vy
            v.pose.position.z = self.args.eye_height_m
            v.pose.orientation.w = 1.0
            self.visitor_pub.publish(v)

    def publish_status(self) -> None:
        with self.lock:
            statuses = []
            for g in self.goals:
                s = GoalStatus(status=g["status"])
                s.goal_info.goal_id.uuid = list(g["uuid"])
                whole = math.floor(g["stamp"])
                s.goal_info.stamp.sec = int(whole)
                s.goal_info.stamp.nanosec = int((g["stamp"] - whole) * 1e9)
                statuses.append(s)
            states = [(g["uuid"].hex(), g["status"]) for g in self.goals]
        self.status.publish(GoalStatusArray(status_list=statuses))
        self.write("status", goals=states)


def move(xy: list[float], target: tuple[float, float], step_m: float) -> bool:
    """Step ``xy`` (in place) toward ``target``; True once there. A third item is the yaw."""
    dx, dy = target[0] - xy[0], target[1] - xy[1]
    d = math.hypot(dx, dy)
    if d <= step_m:
        xy[0], xy[1] = target
        return True
    xy[0] += dx / d * step_m
    xy[1] += dy / d * step_m
    if len(xy) > 2:
        xy[2] = math.atan2(dy, dx)
    return False


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--namespace", default="")
    parser.add_argument("--log", required=True)
    parser.add_argument("--start", nargs=2, type=float, required=True)
    parser.add_argument("--visitor-start", nargs=2, type=float, required=True)
    parser.add_argument("--eye-height-m", type=float, default=1.6)
    parser.add_argument("--speed-mps", type=float, default=1.5)
    parser.add_argument("--visitor-speed-mps", type=float, default=1.5)
    parser.add_argument("--abort-goals", type=int, default=0)
    parser.add_argument("--ignore-goals", action="store_true")
    parser.add_argument("--foreign-goal", action="store_true")
    parser.add_argument("--visitor-lost-after-s", type=float, default=None)
    parser.add_argument("--visitor-frame", default="map")
    args = parser.parse_args()
    rclpy.init()
    robot = Robot(args)
    executor = SingleThreadedExecutor()
    executor.add_node(robot.node)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print(f"robot up pid {os.getpid()}", file=sys.stderr, flush=True)
    stop.wait()
    executor.shutdown(timeout_sec=1.0)
    robot.node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
