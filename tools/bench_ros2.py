#!/usr/bin/env python3
"""Benchmark of the ROS 2 bridge's latency (not a test: it prints figures).

The bridge (``guide-agent ros2 lab``) runs as its own process; this one holds a Zenoh session
and an rclpy node beside it, in a loopback-only network namespace so DDS stays on the machine.
Two paths, each message timed from its send to its arrival on the other side:

- Zenoh to ROS 2: a NavGoal put on ``guide/{r}/nav/goal`` arrives as ``goal_pose``;
- ROS 2 to Zenoh: a ``visitor_pose`` arrives as a HumanState on ``perception/human/visitor``.

For scale it also times one plain Zenoh hop and one plain DDS hop between the same two
processes' kinds of endpoint; what the bridge adds is a path minus one hop of each. Target: a
median of at most 5 ms per path.

    python3 tools/bench_ros2.py [--messages 300] [--json]     (needs the [ros2] extra)
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guide_agent.dialogue.scripted import wait_for_token  # noqa: E402
from guide_agent.net.transport import ZenohOptions, free_port, open_session  # noqa: E402
from guide_agent.ros2.isolation import loopback_argv, ros_env  # noqa: E402
from guide_msgs.keys import SIM, Keys  # noqa: E402
from guide_msgs.messages import NavGoal  # noqa: E402

TARGET_MS = 5.0
_INSIDE = "SVP_BENCH_ROS2_INSIDE"


def _median_ms(samples_s: list[float]) -> float:
    return statistics.median(samples_s) * 1000.0


def _p95_ms(samples_s: list[float]) -> float:
    return sorted(samples_s)[int(0.95 * (len(samples_s) - 1))] * 1000.0


def bench(messages: int) -> dict[str, Any]:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from guide_agent.ros2 import convert

    reliable = QoSProfile(
        depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
    )
    keys = Keys("bench")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(ZenohOptions(listen=(endpoint,)))
    bridge = subprocess.Popen(
        [sys.executable, "-m", "guide_agent.cli", "ros2", "lab", "--robot", "bench"]
        + ["--connect", endpoint, "--ros-namespace", "bench"],
        stderr=subprocess.DEVNULL,
    )
    rclpy.init()
    node = rclpy.create_node("bench", namespace="bench")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    arrivals: queue.SimpleQueue[tuple[str, float]] = queue.SimpleQueue()
    node.create_subscription(
        PoseStamped,
        "goal_pose",
        lambda m: arrivals.put((f"{m.pose.position.x:.0f}", time.perf_counter())),
        reliable,
    )
    visitor = node.create_publisher(PoseStamped, "visitor_pose", reliable)
    # the plain hops, for scale: a DDS topic to ourselves, a Zenoh key to ourselves
    echo = node.create_publisher(PoseStamped, "bench_echo", reliable)
    node.create_subscription(
        PoseStamped,
        "bench_echo",
        lambda m: arrivals.put((f"{m.pose.position.x:.0f}", time.perf_counter())),
        reliable,
    )
    session.declare_subscriber(
        keys.human("visitor"),
        lambda s: arrivals.put((json.loads(s.payload.to_bytes())["x"], time.perf_counter())),
    )
    session.declare_subscriber(
        f"{keys.prefix}/bench/echo",
        lambda s: arrivals.put((s.payload.to_bytes().decode(), time.perf_counter())),
    )
    try:
        if not wait_for_token(session, keys.alive(SIM), timeout_s=30.0):
            raise SystemExit("the bridge did not come up")
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not (
            node.count_subscribers("visitor_pose") and node.count_publishers("goal_pose")
        ):
            time.sleep(0.02)
        time.sleep(0.5)
        results: dict[str, list[float]] = {}

        def timed(name: str, send: Any, match: Any) -> None:
            samples = []
            for i in range(messages + 10):  # the first 10 warm up
                t0 = time.perf_counter()
                send(i)
                while True:
                    try:
                        tag, t1 = arrivals.get(timeout=2.0)
                    except queue.Empty:
                        raise SystemExit(f"{name}: message {i} never arrived") from None
                    if match(tag, i):
                        break
                if i >= 10:
                    samples.append(t1 - t0)
                time.sleep(0.005)
            results[name] = samples

        goal_pub = session.declare_publisher(keys.nav_goal)
        timed(
            "zenoh_to_ros2",
            lambda i: goal_pub.put(NavGoal(goal_id=f"g{i}", x=float(i), y=0.0).to_bytes()),
            lambda tag, i: tag == f"{i:.0f}",
        )

        def send_visitor(i: int) -> None:
            msg = convert.pose_stamped(frame_id="map", now_s=time.time(), x=float(i), y=0.0, z=1.6)
            visitor.publish(msg)

        timed("ros2_to_zenoh", send_visitor, lambda tag, i: tag == float(i))

        def send_echo(i: int) -> None:
            echo.publish(convert.pose_stamped(frame_id="map", now_s=0.0, x=float(i), y=0.0))

        timed("dds_hop", send_echo, lambda tag, i: tag == f"{i:.0f}")
        timed(
            "zenoh_hop",
            lambda i: session.put(f"{keys.prefix}/bench/echo", str(i)),
            lambda tag, i: tag == str(i),
        )
    finally:
        bridge.terminate()
        bridge.wait(timeout=10)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        session.close()
    hops_ms = _median_ms(results["dds_hop"]) + _median_ms(results["zenoh_hop"])
    out: dict[str, Any] = {"messages": messages, "target_median_ms": TARGET_MS}
    for name in ("zenoh_to_ros2", "ros2_to_zenoh"):
        out[name] = {
            "median_ms": _median_ms(results[name]),
            "p95_ms": _p95_ms(results[name]),
            "added_median_ms": _median_ms(results[name]) - hops_ms,
        }
    for name in ("dds_hop", "zenoh_hop"):
        out[name] = {"median_ms": _median_ms(results[name]), "p95_ms": _p95_ms(results[name])}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=300, help="messages per path")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args()
    if not os.environ.get(_INSIDE):  # run again inside a loopback-only network namespace
        env = ros_env()
        env[_INSIDE] = "1"
        argv = loopback_argv([sys.executable, *sys.argv])
        return subprocess.call(argv, env=env)
    out = bench(args.messages)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"ROS 2 bridge latency, {out['messages']} messages per path (target: median <= "
        f"{TARGET_MS:g} ms per path; the paper has no figure for this)"
    )
    print(f"{'path':<16}{'median ms':>11}{'p95 ms':>9}{'added ms':>10}")
    for name in ("zenoh_to_ros2", "ros2_to_zenoh", "dds_hop", "zenoh_hop"):
        row = out[name]
        added = f"{row['added_median_ms']:>10.2f}" if "added_median_ms" in row else f"{'':>10}"
        print(f"{name:<16}{row['median_ms']:>11.2f}{row['p95_ms']:>9.2f}{added}")
    worst = max(out["zenoh_to_ros2"]["median_ms"], out["ros2_to_zenoh"]["median_ms"])
    print(
        f"worst path median {worst:.2f} ms: {'meets' if worst <= TARGET_MS else 'misses'} "
        f"the {TARGET_MS:g} ms target"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
