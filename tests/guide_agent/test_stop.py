"""Each command stopped by SIGINT or SIGTERM at seeded random instants, while it starts and while
it serves: it exits as documented (a server 0; the dialogue, cut short, 130 or 143), with no
traceback, native abort or hang, and its liveliness tokens go at once (a closed session, not a
lease running out); a task the agent was serving still gets its TaskResult."""

from __future__ import annotations

import os
import random
import re
import signal
import sqlite3
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zenoh

from guide_agent.net.delivery import reliable_publisher, reliable_subscriber
from guide_agent.net.transport import ZenohOptions, free_port, open_session
from guide_msgs.keys import Keys
from guide_msgs.messages import GuidanceRequest
from tests.guide_agent.conftest import TEST_RESOLUTION_M, Hall

#: one worker runs the five in turn: each starts a process after another, and four at once on
#: two cores would starve the suite's timing-sensitive tests (browsers, ROS 2 nodes)
pytestmark = pytest.mark.xdist_group("stop")

#: Instants per command (20; SVP_STOP_INSTANTS=N for more or fewer).
INSTANTS = int(os.environ.get("SVP_STOP_INSTANTS", "20"))
SEED = 25
#: A clean exit withdraws the tokens at once; a process that dies leaves them for its lease
#: (10 s): 2 s tells one from the other.
WITHDRAWN_S = 2.0
#: How long a stop may take (a plan under way is not interrupted, its worker is waited for).
EXIT_S = 15.0
#: What a process must never print.
BAD_WORDS = ("Traceback", "FATAL", "panicked", "core dumped", "Segmentation fault")


@dataclass
class Hub:
    """The test's Zenoh session: every liveliness token's comings and goings under guide/."""

    endpoint: str
    session: zenoh.Session
    events: list[tuple[str, bool, float]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_token(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.events.append(
                (str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT, time.monotonic())
            )

    def alive(self, prefix: str) -> set[str]:
        """The tokens under ``prefix`` held now."""
        held: set[str] = set()
        with self.lock:
            for key, put, _ in self.events:
                if key.startswith(prefix):
                    (held.add if put else held.discard)(key)
        return held

    def ever(self, prefix: str) -> set[str]:
        with self.lock:
            return {k for k, put, _ in self.events if put and k.startswith(prefix)}


@pytest.fixture(scope="module")
def hub() -> Iterator[Hub]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(ZenohOptions(listen=(endpoint,)))
    h = Hub(endpoint=endpoint, session=session)
    sub = session.liveliness().declare_subscriber("guide/**", h.on_token, history=True)
    yield h
    sub.undeclare()
    session.close()


def _argv(command: str, *, hub: Hub, hall: Hall, robot: str, tmp: Path) -> list[str]:
    peer = ["--connect", hub.endpoint, "--robot", robot]
    res = ["--resolution-m", str(TEST_RESOLUTION_M)]
    return {
        "run": ["run", str(hall.root), *peer, "--listen", "tcp/127.0.0.1:0"]
        + ["--ledger", str(tmp / "ledger.sqlite"), "--time-scale", "10"],
        "sim": ["sim", str(hall.root), *peer, "--listen", "tcp/127.0.0.1:0", *res],
        "kiosk": ["kiosk", str(hall.root), *peer, "--port", str(free_port())],
        "dialogue": ["dialogue", str(hall.root), *peer, "--destination", "cafe"],
        "router": ["router", "--listen", f"tcp/127.0.0.1:{free_port()}", "--connect", hub.endpoint],
        "ros2": ["ros2", str(hall.root), *peer, "--ros-namespace", robot],
    }[command]


#: the component whose token says the command is serving (None: it holds none)
SERVING_TOKEN = {
    "run": "agent",
    "sim": "sim",
    "kiosk": "kiosk",
    "dialogue": "dialogue",
    "ros2": "sim",  # the bridge stands in for the simulated world
}
#: Set inside the loopback-only network namespace the ros2 case runs in.
INSIDE = "SVP_STOP_TEST_INSIDE"


def _wait_for(predicate: object, timeout_s: float) -> bool:
    give_up = time.monotonic() + timeout_s
    while time.monotonic() < give_up:
        if predicate():  # type: ignore[operator]
            return True
        time.sleep(0.02)
    return False


def _request_once_serving(hub: Hub, keys: Keys) -> tuple[str, list[str], object, object]:
    """A request sent the moment the agent serves, and a subscriber collecting its results."""
    request_id = f"stop-{uuid.uuid4().hex[:8]}"
    results: list[str] = []

    def on_result(sample: zenoh.Sample) -> None:
        text = sample.payload.to_bytes().decode()
        if request_id in text:
            results.append(text)

    sub = reliable_subscriber(hub.session, keys.task_result, on_result)
    pub = reliable_publisher(hub.session, keys.dialogue_request)
    pub.put(
        GuidanceRequest(request_id=request_id, visitor_id="visitor", destination="cafe").to_bytes()
    )
    return request_id, results, sub, pub


def _stop_once(
    command: str,
    *,
    sig: signal.Signals,
    serving: bool,
    delay_s: float,
    hub: Hub,
    hall: Hall,
    tmp: Path,
) -> list[str]:
    """Start ``command``, signal it ``delay_s`` after exec (or after it serves), and say what
    went wrong."""
    robot = f"stop{uuid.uuid4().hex[:8]}"
    keys = Keys(robot)
    prefix = f"{keys.prefix}/"
    argv = _argv(command, hub=hub, hall=hall, robot=robot, tmp=tmp)
    proc = subprocess.Popen(
        [sys.executable, "-m", "guide_agent", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONFAULTHANDLER": "1"},  # a native abort shows every stack
    )
    asked = None
    where = f"{command} {sig.name} {delay_s:.2f} s after " + ("serving" if serving else "exec")
    if serving:
        token = keys.alive(SERVING_TOKEN[command])
        if not _wait_for(lambda: token in hub.alive(prefix), 30.0):
            proc.kill()
            return [f"{where}: never served ({proc.communicate()[1][-500:]})"]
        if command == "run":
            asked = _request_once_serving(hub, keys)
    time.sleep(delay_s)
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=EXIT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        return [f"{where}: still running {EXIT_S:g} s after the signal"]
    problems = []
    rc = proc.returncode
    # the dialogue cut short says so; done, its request failed (no agent runs here)
    expected = {128 + sig, 1} if command == "dialogue" else {0}
    if rc == -sig:  # the signal came before Python had started the command: its default
        if serving or delay_s > 1.0:
            problems.append(f"{where}: killed by the signal after it had begun")
    elif rc not in expected:
        problems.append(f"{where}: exit {rc}, expected {sorted(expected)}: {err[-3000:]}")
    bad = [line for line in err.splitlines() if any(w in line for w in BAD_WORDS)]
    if bad:
        problems.append(f"{where}: printed {bad[:2]}")
    if not _wait_for(lambda: not hub.alive(prefix), WITHDRAWN_S):
        problems.append(f"{where}: tokens {sorted(hub.alive(prefix))} left after exit")
    if asked is not None:
        problems += _result_owed(where, tmp / "ledger.sqlite", *asked)
    return problems


def _result_owed(
    where: str, ledger: Path, request_id: str, results: list[str], sub: object, pub: object
) -> list[str]:
    """The request the agent took (its ledger has it) got one TaskResult, and the ledger says
    so; one it never took is not its to answer."""
    problems = []
    with sqlite3.connect(ledger) as db:
        row = db.execute(
            "SELECT finished_at FROM requests WHERE request_id = ?", (request_id,)
        ).fetchone()
    if row is not None:
        if row[0] is None:
            problems.append(f"{where}: the ledger still owes {request_id} a result")
        if not _wait_for(lambda: bool(results), 5.0):
            problems.append(f"{where}: no TaskResult for {request_id}")
        elif len(results) > 1:
            problems.append(f"{where}: {len(results)} results for {request_id}")
    sub.undeclare()  # type: ignore[attr-defined]
    pub.undeclare()  # type: ignore[attr-defined]
    return problems


@pytest.mark.parametrize("command", ["run", "sim", "kiosk", "dialogue", "router", "ros2"])
def test_a_command_stopped_at_any_instant_stops_cleanly(
    command: str, hub: Hub, hall: Hall, tmp_path: Path
) -> None:
    if command == "ros2" and not os.environ.get(INSIDE):
        _run_inside_a_loopback_namespace(f"{__file__}::{_this_test_id(command)}")
        return
    rng = random.Random(f"{SEED}:{command}")
    problems: list[str] = []
    for i in range(INSTANTS):
        sig = rng.choice([signal.SIGINT, signal.SIGTERM])
        serving = command in SERVING_TOKEN and rng.random() < 0.5
        # from 0.4 s: the interpreter's own start-up (tens of milliseconds, more on a busy
        # machine) runs before any of the project's code, with Python's default handlers
        delay_s = rng.uniform(0.0, 0.6) if serving else rng.uniform(0.4, 2.5)
        tmp = tmp_path / f"run{i}"
        tmp.mkdir()
        problems += [
            f"#{i} {p}"
            for p in _stop_once(
                command, sig=sig, serving=serving, delay_s=delay_s, hub=hub, hall=hall, tmp=tmp
            )
        ]
    assert problems == []


def _this_test_id(command: str) -> str:
    return f"test_a_command_stopped_at_any_instant_stops_cleanly[{command}]"


def _run_inside_a_loopback_namespace(node_id: str) -> None:
    """The ros2 bridge's DDS must not leave the machine: this test case again, in a network
    namespace that holds only loopback (guide_agent/ros2/isolation.py), hub and bridge both
    inside it."""
    import rclpy  # noqa: F401 - fails, never skips, without the [ros2] extra (CI installs it)

    from guide_agent.ros2.isolation import loopback_argv, ros_env

    env = ros_env()
    env[INSIDE] = "1"
    argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"]
    run = subprocess.run(
        loopback_argv([*argv, node_id]), env=env, capture_output=True, text=True, timeout=900
    )
    assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]
    assert re.search(r"\b1 passed", run.stdout), run.stdout[-2000:]
