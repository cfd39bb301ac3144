"""The agent's Zenoh bus (the behaviours' port over Zenoh): malformed payloads are logged in one
line and dropped, good ones get through, and a behaviour's command goes out on its key."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable, Iterator

import pytest
import zenoh

from behaviours.port import Outbound
from guide_agent.net.bus import Bus
from guide_agent.net.transport import decode
from guide_msgs.keys import Keys
from guide_msgs.messages import HumanState, NavGoal, NavState, VisitorAnswer
from tests.guide_agent.loopback import Net

BAD_PAYLOADS = [
    b"",
    b"not json",
    b"{}",
    b'{"x": "left", "y": 0}',
    b'{"x": NaN, "y": 1}',
    b"\xff\xfe",
]


@pytest.fixture
def net() -> Iterator[Net]:
    n = Net()
    try:
        yield n
    finally:
        n.close()


@pytest.fixture
def keys() -> Keys:
    return Keys(f"bus{uuid.uuid4().hex[:6]}")


@pytest.fixture
def bus(net: Net, keys: Keys) -> Iterator[Bus]:
    b = Bus(session=net.peer(), keys=keys)
    b.open()
    try:
        yield b
    finally:
        b.close()


def _until(bus: Bus, predicate: Callable[[], bool], guard_s: float = 5.0) -> bool:
    give_up = time.monotonic() + guard_s
    while time.monotonic() < give_up:
        bus.poll()
        if predicate():
            return True
        time.sleep(0.01)
    return False


def _routed(sender: zenoh.Session, key: str, bus: Bus) -> None:
    """Wait until the bus's subscription is known to the sender (a put before that is lost)."""
    pub = sender.declare_publisher(key)
    try:
        assert _until(bus, lambda: bool(getattr(pub.matching_status, "matching", False))), (
            "no route to the bus"
        )
    finally:
        pub.undeclare()


def test_malformed_nav_states_are_dropped_with_one_line_each(
    net: Net, keys: Keys, bus: Bus, caplog: pytest.LogCaptureFixture
) -> None:
    sender = net.peer()
    _routed(sender, keys.nav_state, bus)
    with caplog.at_level(logging.WARNING, logger="guide_agent.net.transport"):
        for payload in BAD_PAYLOADS:
            sender.put(keys.nav_state, payload)
        sender.put(keys.nav_state, NavState(x=4.0, y=1.0).to_bytes())
        assert _until(bus, lambda: bus.heard().nav_state is not None)
    assert bus.heard().nav_state == NavState(x=4.0, y=1.0)
    dropped = [r for r in caplog.records if "dropped malformed NavState" in r.getMessage()]
    assert len(dropped) == len(BAD_PAYLOADS)
    assert all("\n" not in r.getMessage() for r in dropped)


def test_human_states_are_kept_per_visitor_and_answers_in_order(
    net: Net, keys: Keys, bus: Bus
) -> None:
    sender = net.peer()
    _routed(sender, keys.human("child"), bus)
    _routed(sender, keys.dialogue_answer, bus)
    sender.put(
        keys.human("child"), HumanState(visitor_id="child", x=1, y=2, eye_height_m=1.1).to_bytes()
    )
    sender.put(keys.human("child"), b'{"visitor_id": "child", "x": 1e999, "y": 0}')
    sender.put(keys.human("adult"), HumanState(visitor_id="adult", x=5, y=2).to_bytes())
    for act in ("yes", "seen"):
        sender.put(
            keys.dialogue_answer,
            VisitorAnswer(request_id="r1", act=act).to_bytes(),  # type: ignore[arg-type]
        )
    assert _until(bus, lambda: len(bus.heard().humans) == 2 and len(bus.heard().answers) == 2)
    heard = bus.heard()
    child, _ = heard.humans["child"]
    assert (child.x, child.eye_height_m) == (1, 1.1)  # the overflowing one was dropped
    assert [(a.seq, a.answer.act) for a in heard.answers] == [(0, "yes"), (1, "seen")]
    assert heard.next_answer_seq == 2


def test_a_behaviours_command_goes_out_on_its_key(net: Net, keys: Keys, bus: Bus) -> None:
    listener = net.peer()
    got: list[NavGoal] = []
    arrived = threading.Event()

    def on_goal(sample: zenoh.Sample) -> None:
        goal = decode(NavGoal, sample.payload.to_bytes(), key=str(sample.key_expr))
        if goal is not None:
            got.append(goal)
            arrived.set()

    sub = listener.declare_subscriber(keys.nav_goal, on_goal)
    try:
        assert _until(bus, lambda: bus.heard_by_someone(keys.nav_goal))
        bus.publish(Outbound.NAV_GOAL, NavGoal(goal_id="g1", x=1.0, y=2.0))
        assert arrived.wait(5.0)
        assert [(g.goal_id, g.x, g.y) for g in got] == [("g1", 1.0, 2.0)]
    finally:
        sub.undeclare()
