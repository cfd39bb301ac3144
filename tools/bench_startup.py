#!/usr/bin/env python3
"""Benchmark of start-up: how long each process takes from exec to serving (not a test).

Each command (``guide-agent run``, ``sim``, ``kiosk``, ``ros2``) is started as a fresh process
on a warm cache (one untimed start first builds whatever is missing), joined to this script's
Zenoh session on loopback. Serving means its liveliness token (``guide/{r}/alive/...``) arrives
here, and for the kiosk also its first HTTP 200 on ``/``. The ``ros2`` bridge runs, with this
script, in a loopback-only network namespace. Target: 2 s for every process.

    python3 tools/bench_startup.py [--scenarios mall lab terminal] [--commands run sim kiosk]
                                   [--runs 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guide_agent.net.transport import ZenohOptions, free_port, open_session  # noqa: E402
from guide_msgs.keys import Keys  # noqa: E402

TARGET_S = 2.0
COMMANDS = ("run", "sim", "kiosk", "ros2")
#: the token each command holds once it serves
TOKEN = {"run": "agent", "sim": "sim", "kiosk": "kiosk", "ros2": "sim"}
#: a start that takes longer than this has failed
GIVE_UP_S = 120.0
_INSIDE = "SVP_BENCH_STARTUP_INSIDE"


class Tokens:
    """Liveliness tokens as they arrive, with their arrival time (monotonic)."""

    def __init__(self) -> None:
        self.seen: dict[str, float] = {}
        self.lock = threading.Lock()
        self.arrived = threading.Condition(self.lock)

    def on_token(self, sample: Any) -> None:
        import zenoh

        if sample.kind != zenoh.SampleKind.PUT:
            return
        with self.lock:
            self.seen.setdefault(str(sample.key_expr), time.monotonic())
            self.arrived.notify_all()

    def wait(self, key: str, *, deadline: float) -> float | None:
        with self.lock:
            while key not in self.seen:
                left = deadline - time.monotonic()
                if left <= 0 or not self.arrived.wait(min(left, 0.05)):
                    if time.monotonic() >= deadline:
                        return None
            return self.seen[key]


def _argv(
    command: str, scenario: str, *, endpoint: str, robot: str, tmp: Path
) -> tuple[list[str], int | None]:
    base = [sys.executable, "-m", "guide_agent.cli", command, scenario, "--robot", robot]
    peer = ["--connect", endpoint]
    if command == "run":
        return base + peer + ["--ledger", str(tmp / f"{robot}.sqlite")], None
    if command == "kiosk":
        port = free_port()
        return base + peer + ["--port", str(port)], port
    if command == "ros2":
        return base + peer + ["--ros-namespace", robot], None
    return base + peer, None


def _http_ok(port: int, *, deadline: float) -> float | None:
    url = f"http://127.0.0.1:{port}/"
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url, timeout=1.0) as reply:
                if reply.status == 200:
                    return time.monotonic()
        except OSError:
            pass
        time.sleep(0.005)
    return None


def start_once(
    command: str, scenario: str, *, endpoint: str, tokens: Tokens, tmp: Path, n: int
) -> dict[str, float]:
    """One start: seconds from exec to the token (and to HTTP 200 for the kiosk)."""
    robot = f"boot{os.getpid()}x{n}"
    argv, port = _argv(command, scenario, endpoint=endpoint, robot=robot, tmp=tmp)
    key = Keys(robot).alive(TOKEN[command])
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = t0 + GIVE_UP_S
    try:
        out: dict[str, float] = {}
        if port is not None:
            http = _http_ok(port, deadline=deadline)
            if http is None:
                raise SystemExit(f"{command} {scenario}: no HTTP 200 within {GIVE_UP_S:g} s")
            out["http_s"] = http - t0
        token = tokens.wait(key, deadline=deadline)
        if token is None:
            proc.terminate()
            _, err = proc.communicate(timeout=15)
            raise SystemExit(
                f"{command} {scenario}: no token within {GIVE_UP_S:g} s; it said: {err[-600:]}"
            )
        out["token_s"] = token - t0
        return out
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


def bench(
    scenarios: list[str], commands: list[str], runs: int, *, report: Any = sys.stdout
) -> list[dict[str, Any]]:
    import tempfile

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(ZenohOptions(listen=(endpoint,)))
    tokens = Tokens()
    sub = session.liveliness().declare_subscriber("guide/**", tokens.on_token)
    rows: list[dict[str, Any]] = []
    n = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for scenario in scenarios:
                for command in commands:
                    times: list[dict[str, float]] = []
                    for i in range(runs + 1):  # the first warms the cache, untimed
                        n += 1
                        t = start_once(
                            command,
                            scenario,
                            endpoint=endpoint,
                            tokens=tokens,
                            tmp=Path(tmp),
                            n=n,
                        )
                        if i > 0:
                            times.append(t)
                    row: dict[str, Any] = {"scenario": scenario, "command": command}
                    for name in times[0]:
                        values = [t[name] for t in times]
                        row[name] = {"median": statistics.median(values), "max": max(values)}
                    rows.append(row)
                    print(_line(row), file=report, flush=True)
    finally:
        sub.undeclare()
        session.close()
    return rows


def _line(row: dict[str, Any]) -> str:
    ready = row.get("http_s", row["token_s"])
    ok = "meets" if ready["max"] <= TARGET_S and row["token_s"]["max"] <= TARGET_S else "misses"
    http = f"{row['http_s']['median']:>9.2f}" if "http_s" in row else f"{'–':>9}"
    return (
        f"{row['scenario']:<10}{row['command']:<8}{row['token_s']['median']:>9.2f}"
        f"{row['token_s']['max']:>8.2f}{http}   {ok} {TARGET_S:g} s"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["mall", "lab", "terminal"])
    parser.add_argument("--commands", nargs="+", choices=COMMANDS, default=list(COMMANDS))
    parser.add_argument("--runs", type=int, default=5, help="timed starts per command")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args()
    if "ros2" in args.commands and not os.environ.get(_INSIDE):
        from guide_agent.ros2.isolation import loopback_argv, ros_env

        env = ros_env()
        env[_INSIDE] = "1"
        return subprocess.call(loopback_argv([sys.executable, *sys.argv]), env=env)
    report = sys.stderr if args.json else sys.stdout
    print(
        f"Start-up on a warm cache, exec to serving, {args.runs} starts each "
        f"(target: {TARGET_S:g} s; the paper has no figure for this)",
        file=report,
    )
    print(f"{'scenario':<10}{'command':<8}{'token s':>9}{'max s':>8}{'HTTP s':>9}", file=report)
    rows = bench(args.scenarios, args.commands, args.runs, report=report)
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
