"""The whole task against a robot that runs ROS 2 (issue 21): the real agent over Zenoh, the
bridge, and a stand-in rclpy robot (``robot_node.py``, no project code in it), with no
simulator, each case in its own loopback-only network namespace (``harness.py``) so DDS
discovery never leaves the machine.

Oracles: what the stand-in robot heard on ROS 2 (its own log), checked against what the agent
said and planned on Zenoh and against the scenario's geometry measured here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy  # noqa: F401 - fails, never skips, without the [ros2] extra (CI installs it)

from guide_agent.ros2.isolation import loopback_argv, ros_env
from svp.scenario import load_scenario

HARNESS = Path(__file__).with_name("harness.py")
BASE_XY = (6.0, 6.0)  # the lab's base: where the robot starts and returns
VISITOR_SPEED_MPS = 1.5  # the stand-in's defaults
EYE_HEIGHT_M = 1.6

pytestmark = pytest.mark.slow


@dataclass
class Report:
    outcome: str
    zenoh: list[dict[str, Any]]
    robot: list[dict[str, Any]]
    bridge_log: str

    def on(self, key: str) -> list[Any]:
        return [r["data"] for r in self.zenoh if r["key"] == key]

    def heard(self, topic: str) -> list[dict[str, Any]]:
        return [r for r in self.robot if r["topic"] == topic]

    @property
    def results(self) -> list[dict[str, Any]]:
        return self.on("task/result")

    def nav_ends(self) -> list[tuple[str, str, str]]:
        return sorted(
            {
                (s["goal_id"], s["status"], s["detail"])
                for s in self.on("nav/state")
                if s.get("status") not in (None, "active")
            }
        )


def run_case(out: Path, *args: str, timeout_s: float = 150.0) -> Report:
    argv = loopback_argv([sys.executable, str(HARNESS), "--out", str(out), *args])
    proc = subprocess.run(argv, env=ros_env(), capture_output=True, timeout=timeout_s)
    report_file = out / "report.json"
    assert report_file.exists(), proc.stderr.decode(errors="replace")[-3000:]
    data = json.loads(report_file.read_text())
    bridge_log = Path(data["logs"]["bridge"]).read_text(errors="replace")
    report = Report(data["outcome"], data["zenoh"], data["robot"], bridge_log)
    assert report.outcome == "result", f"no task result ({report.outcome}):\n{bridge_log[-2000:]}"
    assert len(report.results) == 1
    return report


def test_the_whole_task_runs_on_a_ros2_robot(tmp_path: Path) -> None:
    # a visitor id of the dialogue's own: the tracked person is published as the requester
    r = run_case(tmp_path, "--dialogue-arg=--visitor-id=v42")
    (result,) = r.results
    assert result["outcome"] == "succeeded", result
    plan = r.on("task/plan")[0]["result"]
    guide, visitor, landmark = plan["guide"], plan["visitor"], plan["landmark"]

    # Nav2 got the plan's placement, then the way back to base, both in the map frame
    goals = r.heard("goal_pose")
    assert [g["frame"] for g in goals] == ["map"] * len(goals)
    assert (goals[0]["x"], goals[0]["y"]) == pytest.approx((guide["x"], guide["y"]))
    assert (goals[-1]["x"], goals[-1]["y"]) == pytest.approx(BASE_XY)
    assert any(s["status"] == "succeeded" for s in r.on("nav/state"))

    # the arm points at the landmark's centre, measured here from the scenario's mesh
    (point,) = r.heard("point_at")
    centre = np.asarray(load_scenario("lab").landmark(landmark).mesh.bounds).mean(axis=0)
    assert point["frame"] == "map"
    assert (point["x"], point["y"], point["z"]) == pytest.approx(tuple(centre), abs=1e-4)

    # every utterance reached text-to-speech, in the order the agent said them
    said = [u["text"] for u in r.on("dialogue/say")]
    assert said and [s["text"] for s in r.heard("speech")] == said

    # RViz: the placements as bodies, the landmark, the pointing triangle, then the route
    first = r.heard("markers")[0]["markers"]
    assert first[0]["action"] == 3  # DELETEALL: only the last plan is shown
    parts = {(m["ns"], m["id"]): m for m in first[1:]}
    assert {ns for ns, _ in parts} == {"guide", "visitor", "landmark", "pointing"}
    body = parts[("visitor", 0)]
    assert body["xyz"][:2] == pytest.approx([visitor["x"], visitor["y"]])
    triangle = parts[("pointing", 0)]["points"]
    assert triangle[1] == pytest.approx(list(centre), abs=1e-4)
    assert triangle[0][:2] == pytest.approx([guide["x"], guide["y"]])
    route_said = [u for u in r.on("dialogue/say") if u["act"] == "route" and u.get("route")]
    (route,) = r.heard("route")
    assert route["frame"] == "map"
    said_path = route_said[0]["route"]["path"]
    assert np.allclose(route["points"], said_path) and len(route["points"]) == len(said_path)

    # the tracked visitor reached the agent: eye height from z, walking speed from the poses
    humans = r.on("perception/human/v42")
    assert humans and {h["eye_height_m"] for h in humans} == {EYE_HEIGHT_M}
    walking = [
        h
        for before, h in zip(humans, humans[1:], strict=False)
        if abs(h["x"] - before["x"]) + abs(h["y"] - before["y"]) > 0.01
    ]
    speeds = [h["speed_mps"] for h in walking if h["speed_mps"] is not None]
    assert speeds and float(np.median(speeds)) == pytest.approx(VISITOR_SPEED_MPS, abs=0.1)


def test_a_goal_nav2_aborts_fails_the_task_with_the_reason(tmp_path: Path) -> None:
    r = run_case(tmp_path, "--robot-arg=--abort-goals", "--robot-arg=1")
    first_goal = r.on("nav/goal")[0]["goal_id"]
    assert (first_goal, "aborted", "Nav2 aborted the goal") in r.nav_ends()
    (result,) = r.results
    replanned = len(r.on("task/plan")) > 1
    assert replanned or "Nav2 aborted the goal" in (result["reason"] or ""), result


def test_a_goal_nav2_never_takes_fails_with_that_reason(tmp_path: Path) -> None:
    r = run_case(tmp_path, "--robot-arg=--ignore-goals", "--bridge-arg=--goal-timeout-s=2")
    (result,) = r.results
    assert result["outcome"] == "failed"
    assert "Nav2 did not take the goal within 2 s" in result["reason"]
    assert r.heard("goal_pose")  # it was sent, only never taken


def test_another_goal_pre_empts_ours(tmp_path: Path) -> None:
    slow = ["--robot-arg=--speed-mps", "--robot-arg=0.1"]
    r = run_case(tmp_path, "--robot-arg=--foreign-goal", *slow, "--agent-arg=--max-replans=0")
    first_goal = r.on("nav/goal")[0]["goal_id"]
    ends = {(g, s) for g, s, d in r.nav_ends() if "pre-empted by another navigation goal" in d}
    assert ends == {(first_goal, "aborted")}
    (result,) = r.results
    assert result["outcome"] == "failed" and "pre-empted" in result["reason"]


def test_a_cancel_reaches_nav2s_cancel_service(tmp_path: Path) -> None:
    # the visitor never walks: the agent gives up on them and stops the robot mid-way
    r = run_case(
        tmp_path,
        "--robot-arg=--visitor-speed-mps",
        "--robot-arg=0",
        "--robot-arg=--speed-mps",
        "--robot-arg=0.1",
        "--agent-arg=--max-replans=0",
    )
    cancels = r.on("nav/cancel")
    assert cancels
    statuses = [s for s in r.heard("status") if s["goals"]]
    first_nav2_goal = statuses[0]["goals"][0][0]
    heard = [c["uuid"] for c in r.heard("cancel_goal")]
    assert heard and heard[0] == first_nav2_goal  # the agent's goal, by Nav2's own id
    # the robot never got there: canceled, or ended by the agent's next goal when that goal
    # overtook the cancel on the network (they go on different keys)
    ends = [dict(s["goals"])[first_nav2_goal] for s in statuses]
    assert ends[-1] in (5, 6), ends  # CANCELED, ABORTED


def test_a_visitor_no_longer_tracked_is_lost_with_a_log_line(tmp_path: Path) -> None:
    r = run_case(
        tmp_path,
        "--robot-arg=--visitor-lost-after-s=0.2",
        "--robot-arg=--speed-mps",
        "--robot-arg=0.1",
        "--agent-arg=--max-replans=0",
    )
    assert "visitor_pose: none for 5 s while guiding" in r.bridge_log
    first_goal_t = r.heard("goal_pose")[0]["t"]
    humans_t = [x["t"] for x in r.zenoh if x["key"] == "perception/human/visitor"]
    assert humans_t and max(humans_t) < first_goal_t + 1.0  # nothing made up after that
    (result,) = r.results
    assert result["outcome"] == "failed" and "visitor" in result["reason"], result


def test_poses_in_another_frame_are_dropped_once_said(tmp_path: Path) -> None:
    r = run_case(tmp_path, "--robot-arg=--visitor-frame=odom")
    line = "visitor_pose in frame 'odom', not 'map': dropped"
    assert r.bridge_log.count(line) == 1  # said once, not at the tracker's rate
    assert r.on("perception/human/visitor") == []
    (result,) = r.results
    assert result["outcome"] == "failed", result
    assert "Traceback" not in r.bridge_log


def test_the_bridge_killed_mid_task_is_the_agents_peer_death(tmp_path: Path) -> None:
    r = run_case(tmp_path, "--robot-arg=--speed-mps", "--robot-arg=0.1", "--kill-bridge-in=guiding")
    (result,) = r.results
    assert result["outcome"] == "failed"
    assert "died" in result["reason"], result
