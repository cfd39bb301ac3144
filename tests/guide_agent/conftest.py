"""Fixtures for the guide agent's tests: free loopback ports, connected Zenoh sessions, the
test hall (tests/guide_agent/scenes.py) and a recorder of everything said on the robot's keys.

Every session connects to one listening hub session on a fresh port; the others listen on an
ephemeral loopback port too, so the peers find each other through the hub (Zenoh peers do not
route for one another). Every session is closed at teardown.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh

from guide_agent.keys import Keys
from guide_agent.sim import LEAF_LISTEN
from guide_agent.transport import ZenohOptions, open_session
from svp.navgrid import NavGrid
from svp.scenario import Scenario, load_scenario
from tests.guide_agent.scenes import make_hall

#: The resolution every test of the whole flow uses (fast, fine enough for the hall).
TEST_RESOLUTION_M = 0.4
#: Simulated seconds per wall second in tests.
TEST_TIME_SCALE = 20.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ZenohNet:
    """A hub session listening on a free loopback port, and peers connected to it."""

    def __init__(self) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self._sessions: list[zenoh.Session] = []
        self.hub = self._open(ZenohOptions(listen=(self.endpoint,)))

    def _open(self, options: ZenohOptions) -> zenoh.Session:
        s = open_session(options)
        self._sessions.append(s)
        return s

    def session(self) -> zenoh.Session:
        """A new peer session connected to the hub (closed at teardown)."""
        return self._open(ZenohOptions(listen=(LEAF_LISTEN,), connect=(self.endpoint,)))

    def close(self) -> None:
        for s in reversed(self._sessions):
            try:
                s.close()
            except Exception:  # already closed by the test
                pass
        self._sessions.clear()


@pytest.fixture
def zenoh_net() -> Iterator[ZenohNet]:
    net = ZenohNet()
    try:
        yield net
    finally:
        net.close()


@pytest.fixture
def keys() -> Keys:
    return Keys("testbot")


@dataclass(frozen=True)
class Hall:
    root: Path
    scenario: Scenario
    navgrid: NavGrid


@pytest.fixture(scope="session")
def hall(tmp_path_factory: pytest.TempPathFactory) -> Hall:
    """The test hall, loaded once, with its navigation grid."""
    from guide_agent.sim import load_navgrid

    root = make_hall(tmp_path_factory.mktemp("hall"), resolution_m=TEST_RESOLUTION_M)
    scenario = load_scenario(root)
    return Hall(
        root=root,
        scenario=scenario,
        navgrid=load_navgrid(scenario, resolution_m=TEST_RESOLUTION_M),
    )


@dataclass(frozen=True)
class Record:
    """One sample seen on the robot's keys: wall time, key suffix after guide/{r}/, JSON."""

    t: float
    key: str
    data: Any


class Recorder:
    """Subscribes to guide/{r}/** and keeps every JSON sample, in arrival order."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self.records: list[Record] = []
        self._lock = threading.RLock()  # predicates of wait_for read the records too
        self._cond = threading.Condition(self._lock)
        self._sub = session.declare_subscriber(f"{keys.prefix}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)[len(self.keys.prefix) + 1 :]
        try:
            data = json.loads(sample.payload.to_bytes())
        except ValueError:
            data = sample.payload.to_bytes()
        with self._cond:
            self.records.append(Record(time.monotonic(), key, data))
            self._cond.notify_all()

    def on(self, key: str) -> list[Any]:
        """Payloads seen on one key suffix (e.g. ``nav/state``)."""
        with self._lock:
            return [r.data for r in self.records if r.key == key]

    def wait_for(
        self, predicate: Callable[[list[Record]], bool], *, timeout_s: float = 10.0
    ) -> bool:
        """Wait until ``predicate(records)`` holds (a deadline, not a timed assertion)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate(self.records):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture
def recorder(zenoh_net: ZenohNet, keys: Keys) -> Iterator[Recorder]:
    rec = Recorder(zenoh_net.session(), keys)
    try:
        yield rec
    finally:
        rec.close()
