"""Property-based fuzzing of every key the agent listens to and of its ``svp/plan`` queryable.

Hypothesis builds payloads from a valid message of each key by dropping fields, replacing
values with the wrong type, NaN and infinities (the JSON tokens ``NaN``/``Infinity`` and numbers
like ``1e400`` that overflow), huge numbers and strings, positions off the map and unknown
names, and mixes in raw and non-UTF-8 bytes, truncated and deeply nested JSON. Each test sends
at least 1,000 payloads without pausing, then checks what a user of the robot would notice:
the agent is still ticking, it logged exactly one single-line warning per rejected payload,
every well-formed request still got its one TaskResult, every query its one (single-line) reply
error, and a real request afterwards succeeds.
"""

from __future__ import annotations

import json
import logging
import re
import time
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

from guide_msgs.messages import (
    GestureState,
    GuidanceRequest,
    HumanState,
    NavState,
    VisitorAnswer,
)
from svp.models import PlanRequest
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.test_agent import System, agent_alive

EXAMPLES = 1000

_RAW = "@@RAW:"
_RAW_RE = re.compile(r'"@@RAW:([^"@]*)@@"')


def raw(text: str) -> str:
    """A JSON token written as is (``1e400``, ``NaN``): json.dumps cannot produce some."""
    return f"{_RAW}{text}@@"


def to_json(value: object) -> bytes:
    text = json.dumps(value, allow_nan=True)  # floats nan/inf become NaN/Infinity tokens
    return _RAW_RE.sub(lambda m: m.group(1), text).encode("utf-8", "surrogatepass")


NUMBER_TOKENS = st.sampled_from(
    ["1e400", "-1e400", "NaN", "Infinity", "-Infinity", "1" + "0" * 400, "-0", "1e-400"]
).map(raw)
HUGE_STRINGS = st.integers(min_value=1_000, max_value=40_000).map(lambda n: "x" * n)
NASTY_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 1e9, -1e9, 1e-300]),  # finite, far off any map
    NUMBER_TOKENS,
    st.text(max_size=40),
    st.sampled_from(["", "moon", "../../etc", "*", "guide/**", "\n\r\t", "ünïcødé", "\u202e"]),
    HUGE_STRINGS,
)
NASTY = st.recursive(
    NASTY_SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=10), inner, max_size=4)
    ),
    max_leaves=6,
)


def mutated(template: object) -> st.SearchStrategy[object]:
    """``template`` with any part kept, replaced by something nasty, or (in objects) dropped,
    plus unknown fields now and then."""
    if isinstance(template, dict):
        parts = {
            key: st.one_of(mutated(value), NASTY, st.just(_DROP)) for key, value in template.items()
        }
        extra = st.dictionaries(st.text(max_size=12), NASTY, max_size=2)

        def build(values: dict[str, object], more: dict[str, object]) -> dict[str, object]:
            out = {k: v for k, v in values.items() if v is not _DROP}
            for k, v in more.items():
                out.setdefault(k, v)
            return out

        return st.builds(build, st.fixed_dictionaries(parts), st.one_of(st.just({}), extra))
    if isinstance(template, list):
        return st.lists(mutated(template[0]), max_size=3) if template else st.just([])
    return st.one_of(st.just(template), NASTY)


_DROP = object()


def payloads(template: dict[str, Any]) -> st.SearchStrategy[bytes]:
    valid = to_json(template)
    return st.one_of(
        mutated(template).map(to_json),
        mutated(template).map(to_json),
        mutated(template).map(to_json),
        st.binary(max_size=64),
        st.binary(min_size=1, max_size=32).map(lambda b: b"\xff\xfe" + b),  # not UTF-8
        st.integers(min_value=0, max_value=len(valid) - 1).map(lambda n: valid[:n]),
        st.integers(min_value=1, max_value=5).map(lambda n: valid.replace(b'"', b"\xc3", n)),
        st.integers(min_value=100, max_value=20_000).map(lambda n: b"[" * n + b"]" * n),
        NASTY.map(to_json),
    )


def accepted(model: type[BaseModel], payload: bytes) -> BaseModel | None:
    try:
        return model.model_validate_json(payload)
    except (ValidationError, ValueError, RecursionError):
        return None


#: The messages each fuzzed key carries, from a valid one of the desk scene.
TEMPLATES: dict[str, tuple[type[BaseModel], dict[str, Any]]] = {
    "dialogue_request": (
        GuidanceRequest,
        {"request_id": "fz", "visitor_id": "visitor", "destination": "nowhere"},
    ),
    "dialogue_answer": (VisitorAnswer, {"request_id": "fz", "act": "seen"}),
    "human": (
        HumanState,
        {
            "visitor_id": "visitor",
            "x": 2.25,
            "y": 2.0,
            "yaw": 0.0,
            "eye_height_m": 1.6,
            "speed_mps": 0.8,
            "stamp": 1.0,
        },
    ),
    "nav_state": (
        NavState,
        {
            "x": 1.5,
            "y": 2.0,
            "yaw": 0.0,
            "goal_id": "g",
            "status": "active",
            "detail": "",
            "stamp": 1.0,
        },
    ),
    "gesture_state": (GestureState, {"gesture_id": "g", "status": "succeeded", "detail": ""}),
}

FUZZ_SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    phases=[Phase.generate],  # nothing fails inside: the checks come after the burst
    suppress_health_check=list(HealthCheck),
)


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


@pytest.fixture
def system(desk: Desk) -> Iterator[System]:
    s = System(desk=desk)
    yield s
    s.close()


def rejections(caplog: pytest.LogCaptureFixture, model: type[BaseModel], key_part: str) -> list:
    """The agent's one-line warnings about dropped payloads of ``model`` on a key."""
    return [
        r
        for r in caplog.records
        if r.name == "guide_agent.transport"
        and r.threadName != "sim-world"  # the sim decodes requests too, for its own use
        and r.getMessage().startswith(f"dropped malformed {model.__name__} on ")
        and key_part in r.getMessage()
    ]


def settle(predicate: Callable[[], bool], guard_s: float = 20.0) -> bool:
    """Wait until ``predicate`` holds, then a little longer so that extra records show up."""
    give_up = time.monotonic() + guard_s
    while time.monotonic() < give_up and not predicate():
        time.sleep(0.02)
    time.sleep(0.3)
    return predicate()


@pytest.mark.parametrize("key_name", list(TEMPLATES))
def test_fuzzed_payloads_are_dropped_one_log_line_each_and_the_agent_serves_on(
    system: System, key_name: str, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    s = system
    model, template = TEMPLATES[key_name]
    junk = s.net.peer()
    assert s._wait(lambda: agent_alive(junk, s.keys))
    key = s.keys.human("fuzzed") if key_name == "human" else getattr(s.keys, key_name)
    pub = junk.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    sent: list[bytes] = []

    @FUZZ_SETTINGS
    @given(payload=payloads(template))
    def publish(payload: bytes) -> None:
        sent.append(payload)
        pub.put(payload)

    publish()
    assert len(sent) >= EXAMPLES
    valid = [m for m in (accepted(model, p) for p in sent) if m is not None]
    n_bad = len(sent) - len(valid)
    assert n_bad > 0.8 * len(sent)  # the fuzzer mostly sends garbage
    key_part = key.rsplit("/", 1)[0] if key_name == "human" else key
    assert settle(lambda: len(rejections(caplog, model, key_part)) >= n_bad)
    records = rejections(caplog, model, key_part)
    assert len(records) == n_bad  # one per rejected payload, no more
    assert all("\n" not in r.getMessage() and "\r" not in r.getMessage() for r in records)
    assert all(len(r.getMessage()) < 800 for r in records)
    assert s.agent._thread is not None and s.agent._thread.is_alive()

    if model is GuidanceRequest:  # well-formed requests were answered, once each
        asked = Counter(m.request_id for m in valid)  # type: ignore[attr-defined]
        assert s.recorder.wait_for(
            lambda rec: len(rec.on("task/result")) >= sum(asked.values()), guard_s=20.0
        )
        answered = Counter(r["request_id"] for r in s.recorder.on("task/result"))
        assert answered == asked
        assert all(r["outcome"] == "rejected" for r in s.recorder.on("task/result"))

    d = s.serve(["hall"])
    assert [r.outcome for r in d.results] == ["succeeded"], [r.reason for r in d.results]


PLAN_TEMPLATE: dict[str, Any] = {
    "guide": {"x": 1.5, "y": 2.0},
    "visitor": {"x": 2.25, "y": 2.0},
    "destination": {"x": 11.0, "y": 4.0},
    "landmarks": [{"name": "hall_sign", "route_duration_s": 0.0, "route_complexity": 0}],
    "visitor_model": {"eye_height_m": 1.6, "speed_mps": 0.8},
    "guide_model": {"eye_height_m": 1.25},
    "params": {"resolution_m": 0.4},
}


def test_fuzzed_plan_queries_get_one_single_line_reply_error_each(
    system: System, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    s = system
    client = s.net.peer()
    assert s._wait(lambda: agent_alive(client, s.keys))
    sent: list[tuple[bytes, Any]] = []

    @FUZZ_SETTINGS
    @given(payload=payloads(PLAN_TEMPLATE))
    def query(payload: bytes) -> None:
        sent.append((payload, client.get(s.keys.svp_plan, payload=payload, timeout=30.0)))

    query()
    assert len(sent) >= EXAMPLES
    n_bad = 0
    for payload, handler in sent:
        replies = list(handler)
        assert len(replies) == 1, payload[:200]
        reply = replies[0]
        if accepted(PlanRequest, payload) is None:
            n_bad += 1
            assert reply.err is not None, payload[:200]
            message = reply.err.payload.to_string()
            assert message.startswith(("invalid PlanRequest: ", "empty query")), message
            assert "\n" not in message and len(message) < 800
        elif reply.err is not None:  # well-formed but off the map, unknown landmark, busy ...
            message = reply.err.payload.to_string()
            assert message.startswith(("bad request: ", "busy: ")), message
            assert "\n" not in message and len(message) < 800

    def invalid_records() -> list[logging.LogRecord]:
        return [
            r
            for r in caplog.records
            if r.getMessage().startswith("svp/plan: rejected an invalid PlanRequest: ")
        ]

    assert settle(lambda: len(invalid_records()) >= n_bad)
    assert len(invalid_records()) == n_bad  # one line per rejected payload
    assert all("\n" not in r.getMessage() for r in invalid_records())
    assert s.agent._thread is not None and s.agent._thread.is_alive()

    good = client.get(s.keys.svp_plan, payload=to_json(PLAN_TEMPLATE), timeout=30.0)
    (reply,) = list(good)
    assert reply.ok is not None, reply.err.payload.to_string() if reply.err else ""
    assert json.loads(reply.ok.payload.to_bytes())["status"] == "ok"
    d = s.serve(["hall"])
    assert [r.outcome for r in d.results] == ["succeeded"], [r.reason for r in d.results]
