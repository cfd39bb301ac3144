"""The bus: malformed payloads are logged in one line and dropped; good ones still get through."""

from __future__ import annotations

import logging

import pytest

from guide_msgs.messages import HumanState, NavState
from tests.behaviours.support import FakePeers, Harness

BAD_PAYLOADS = [
    b"",
    b"not json",
    b"{}",
    b'{"x": "left", "y": 0}',
    b'{"x": NaN, "y": 1}',
    b"\xff\xfe",
]


def test_malformed_nav_states_are_dropped_with_one_line_each(
    harness: Harness, peers: FakePeers, caplog: pytest.LogCaptureFixture
) -> None:
    peers.stop()  # only this test's payloads on the key
    harness.bus.poll()
    harness.bus.nav_state = None
    sender = peers.session
    k = harness.bus.keys
    with caplog.at_level(logging.WARNING, logger="guide_agent.transport"):
        for payload in BAD_PAYLOADS:
            sender.put(k.nav_state, payload)
        sender.put(k.nav_state, NavState(x=4.0, y=1.0).to_bytes())
        assert harness.wait_for(lambda: harness.bus.nav_state is not None)
    assert harness.bus.nav_state == NavState(x=4.0, y=1.0)
    dropped = [r for r in caplog.records if "dropped malformed NavState" in r.getMessage()]
    assert len(dropped) == len(BAD_PAYLOADS)
    assert all("\n" not in r.getMessage() for r in dropped)


def test_human_states_are_kept_per_visitor(harness: Harness, peers: FakePeers) -> None:
    k = harness.bus.keys
    peers.session.put(
        k.human("child"), HumanState(visitor_id="child", x=1, y=2, eye_height_m=1.1).to_bytes()
    )
    peers.session.put(k.human("child"), b'{"visitor_id": "child", "x": 1e999, "y": 0}')
    assert harness.wait_for(lambda: harness.bus.human("child") is not None)
    child = harness.bus.human("child")
    assert child is not None and child[0].eye_height_m == 1.1
    assert harness.wait_for(lambda: harness.bus.human("visitor") is not None)
