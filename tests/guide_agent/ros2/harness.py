"""One guide task against the stand-in ROS 2 robot, run inside a loopback-only network
namespace (``guide_agent.ros2.isolation``): the agent, the bridge, the rclpy robot and the
scripted dialogue as processes, on a Zenoh hub this script holds, with no simulator.

It writes ``report.json`` into ``--out``: everything published under the robot's Zenoh prefix
(key, JSON, time), the robot's log of what it heard on ROS 2, and each child's stderr file.
``--kill-bridge-in PHASE`` kills the bridge (SIGKILL) when the task reaches that phase.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from guide_agent.dialogue.scripted import wait_for_token
from guide_agent.net.transport import ZenohOptions, free_port, open_session
from guide_msgs.keys import AGENT, SIM, Keys

ROBOT_NODE = Path(__file__).with_name("robot_node.py")


class Children:
    def __init__(self, out: Path) -> None:
        self.out = out
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def spawn(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        err = open(self.out / f"{name}.log", "wb")  # noqa: SIM115 - the child holds it
        proc = subprocess.Popen(argv, stdout=err, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 5.0
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _wait_for_line(path: Path, text: str, *, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.05)
    return False


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--scenario", default="lab")
    p.add_argument("--destination", default="office_1")
    p.add_argument("--start", nargs=2, type=float, default=(6.0, 6.0))
    p.add_argument("--visitor-start", nargs=2, type=float, default=(6.0, 6.75))
    p.add_argument("--timeout-s", type=float, default=90.0)
    p.add_argument("--kill-bridge-in", default=None, metavar="PHASE")
    p.add_argument("--namespace", default="robot1")
    p.add_argument("--agent-arg", action="append", default=[])
    p.add_argument("--bridge-arg", action="append", default=[])
    p.add_argument("--robot-arg", action="append", default=[])
    p.add_argument("--dialogue-arg", action="append", default=[])
    a = p.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    keys = Keys("guide")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    hub = open_session(ZenohOptions(listen=(endpoint,)))
    records: list[tuple[str, Any, float]] = []
    lock = threading.Lock()
    phase_seen = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)[len(keys.prefix) + 1 :]
        try:
            data = json.loads(sample.payload.to_bytes())
        except ValueError:
            data = None
        with lock:
            records.append((key, data, time.time()))
        if (
            a.kill_bridge_in
            and key == "task/status"
            and isinstance(data, dict)
            and data.get("phase") == a.kill_bridge_in
        ):
            phase_seen.set()

    sub = hub.declare_subscriber(f"{keys.prefix}/**", on_sample)
    py = sys.executable
    common = ["--connect", endpoint]
    children = Children(a.out)
    robot_log = a.out / "robot.jsonl"
    outcome = "timeout"
    try:
        children.spawn(
            "robot",
            [
                py,
                str(ROBOT_NODE),
                "--namespace",
                a.namespace,
                "--log",
                str(robot_log),
                "--start",
                *map(str, a.start),
                "--visitor-start",
                *map(str, a.visitor_start),
                *a.robot_arg,
            ],
        )
        ledger = ["--ledger", str(a.out / "ledger.sqlite")]
        cli = [py, "-m", "guide_agent.cli"]
        children.spawn("agent", [*cli, "run", a.scenario, *ledger, *common, *a.agent_arg])
        bridge = children.spawn(
            "bridge",
            [*cli, "ros2", a.scenario, "--ros-namespace", a.namespace, *common, *a.bridge_arg],
        )
        for component in (AGENT, SIM):
            if not wait_for_token(hub, keys.alive(component), timeout_s=60.0):
                outcome = f"{component} not up"
                return 1
        if not _wait_for_line(robot_log, '"topic": "matched"', timeout_s=30.0):
            outcome = "ROS 2 topics not matched"
            return 1
        children.spawn(
            "dialogue",
            [
                *cli,
                "dialogue",
                a.scenario,
                "--destination",
                a.destination,
                *common,
                *a.dialogue_arg,
            ],
        )
        deadline = time.monotonic() + a.timeout_s
        while time.monotonic() < deadline:
            with lock:
                done = any(k == "task/result" for k, _, _ in records)
            if done:
                outcome = "result"
                break
            if phase_seen.is_set() and bridge.poll() is None:
                bridge.send_signal(signal.SIGKILL)
                bridge.wait()
            time.sleep(0.05)
        time.sleep(1.0)  # what the robot hears last (the farewell, the return)
        return 0
    finally:
        children.stop()
        sub.undeclare()
        hub.close()
        with lock:
            recorded = [{"key": k, "data": d, "t": t} for k, d, t in records]
        heard = []
        if robot_log.exists():
            heard = [json.loads(line) for line in robot_log.read_text().splitlines() if line]
        report = {
            "outcome": outcome,
            "zenoh": recorded,
            "robot": heard,
            "logs": {name: str(a.out / f"{name}.log") for name in children.procs},
            "env": {k: v for k, v in os.environ.items() if k.startswith("ROS_")},
        }
        (a.out / "report.json").write_text(json.dumps(report))


if __name__ == "__main__":
    sys.exit(main())
