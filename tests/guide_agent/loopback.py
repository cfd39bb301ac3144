"""Zenoh on loopback for the agent's tests: a hub session and peers connected to it, and a
recorder of everything published under a robot's prefix."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh
from pydantic_core import from_json

from guide_agent.net.transport import ZenohOptions, free_port, open_session
from guide_msgs.keys import Keys


class Net:
    """A hub session on a free loopback port and peers connected to it; all closed at the end."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self._sessions: list[zenoh.Session] = []
        self.hub = self._open(ZenohOptions(listen=(self.endpoint,)))

    def _open(self, options: ZenohOptions) -> zenoh.Session:
        s = open_session(options)
        self._sessions.append(s)
        return s

    def peer(self) -> zenoh.Session:
        return self._open(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(self.endpoint,)))

    def close(self) -> None:
        for s in reversed(self._sessions):
            try:
                s.close()
            except Exception:
                pass


class Recorder:
    """Everything published under the robot's prefix, in arrival order (key suffix, JSON)."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self._lock = threading.Lock()
        self.records: list[tuple[str, Any]] = []
        self._sub = session.declare_subscriber(f"{keys.prefix}/**", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)[len(self.keys.prefix) + 1 :]
        try:
            # pydantic-core's parser: json's would recurse in this callback thread, which aborts
            # the process when hypothesis lowers the recursion limit meanwhile (issue 11)
            data = from_json(sample.payload.to_bytes())
        except ValueError:  # junk, or nested deeper than its limit
            data = None
        with self._lock:
            self.records.append((key, data))

    def on(self, key: str) -> list[Any]:
        with self._lock:
            return [d for k, d in self.records if k == key]

    def wait_for(self, predicate: Callable[[Recorder], bool], guard_s: float = 10.0) -> bool:
        give_up = time.monotonic() + guard_s
        while time.monotonic() < give_up:
            if predicate(self):
                return True
            time.sleep(0.01)
        return predicate(self)

    def close(self) -> None:
        self._sub.undeclare()
