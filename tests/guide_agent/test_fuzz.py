"""Property-based fuzzing of every key the agent listens to and of its ``svp/plan`` queryable.

Hypothesis draws a valid message of each key from what its documentation allows (a
:class:`Spec` per field, written here from the messages' documentation, not read from the
models), then applies one named corruption, or none, and records which: a required field
dropped, a value of the wrong JSON type, NaN, an infinity or an overflowing number
(``1e400``), a value out of its documented range or an unknown value of an enumeration, an
unknown field where none is allowed, a repeated landmark, a JSON value that is no object,
non-UTF-8 or binary bytes, truncated JSON, a quote turned into a stray byte, deep nesting.
Whether the agent must accept or reject a payload follows from that record alone. Each test
sends at least 1,000 payloads without pausing, then checks what a user of the robot would
notice: the agent is still ticking, it logged exactly one single-line warning per corrupted
payload and none for a valid one, every valid request still got its one TaskResult, every
query its one (single-line) reply, an error exactly when it was corrupted, and a real request
afterwards succeeds.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import re
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

import pytest
import zenoh
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from pydantic_core import from_json

from guide_msgs.messages import GuidanceRequest
from tests.behaviours.scenes import BASE_XY, VISITOR_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.task.test_agent import System, agent_alive

EXAMPLES = 1000

_RAW = "@@RAW:"
_RAW_RE = re.compile(r'"@@RAW:([^"@]*)@@"')


def raw(text: str) -> str:
    """A JSON token written as is (``1e400``, ``NaN``): json.dumps cannot produce some."""
    return f"{_RAW}{text}@@"


def to_json(value: object, *, indent: int | None = None) -> bytes:
    text = json.dumps(value, allow_nan=False, indent=indent)
    return _RAW_RE.sub(lambda m: m.group(1), text).encode("utf-8")


# --- what each message allows, from its documentation ----------------------------------------


@dataclass(frozen=True, eq=False)
class Spec:
    """One value of a message as documented: its JSON type, whether it must be there, whether
    it may be null, its bounds (numbers), lengths (strings, lists), choices (enumerations),
    fields (objects, with unknown fields ``ignored`` or ``forbidden``). ``valid`` narrows the
    valid values drawn (keeping plans cheap, destinations unknown); corruptions use the rest."""

    kind: Literal["float", "int", "str", "enum", "object", "list"]
    required: bool = True
    nullable: bool = False
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    open_hi: bool = False
    min_len: int = 0
    max_len: int | None = None
    choices: tuple[str, ...] = ()
    fields: dict[str, Spec] = field(default_factory=dict)
    extra: Literal["ignored", "forbidden"] = "ignored"
    item: Spec | None = None
    unique_by: tuple[str, ...] = ()
    valid: st.SearchStrategy[Any] | None = None


def number(**kw: Any) -> Spec:
    return Spec(kind="float", **kw)


def integer(**kw: Any) -> Spec:
    return Spec(kind="int", **kw)


def text(**kw: Any) -> Spec:
    return Spec(kind="str", **kw)


def enum(*choices: str, **kw: Any) -> Spec:
    return Spec(kind="enum", choices=choices, **kw)


def obj(fields: dict[str, Spec], **kw: Any) -> Spec:
    return Spec(kind="object", fields=fields, **kw)


def ident(**kw: Any) -> Spec:
    """Request, visitor, goal and gesture ids: non-empty strings of at most 128 characters."""
    return text(min_len=1, max_len=128, **kw)


def point(**kw: Any) -> Spec:
    return obj({"x": number(), "y": number()}, extra="forbidden", **kw)


def optional(spec: Spec, *, nullable: bool = True) -> Spec:
    return Spec(**{**spec.__dict__, "required": False, "nullable": nullable})


def between(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


#: Where a valid plan request puts people: mostly on the desk scene's floor (12 m x 8 m), so
#: that plans are computed, now and then anywhere at all (off the map: a bad request).
ON_OR_OFF_THE_MAP = st.one_of(
    *[between(0.0, 12.0)] * 20, st.floats(allow_nan=False, allow_infinity=False)
)

# messages.py: numbers are finite, unknown fields are ignored; svp/models.py: the planner's
# models forbid unknown fields, and a request names each (landmark, route) once
GUIDANCE_REQUEST = obj(
    {
        "request_id": ident(),
        "visitor_id": ident(),
        # valid ones ask for no destination of the scene: each is answered "rejected" at once
        "destination": text(min_len=1, max_len=200, valid=st.just("nowhere")),
    }
)
VISITOR_ANSWER = obj({"request_id": ident(), "act": enum("yes", "no", "seen", "not_seen")})
HUMAN_STATE = obj(
    {
        "visitor_id": ident(valid=st.just("fuzzed")),  # its key's id: not the desk's visitor
        "x": number(),
        "y": number(),
        "yaw": optional(number(), nullable=False),
        "eye_height_m": optional(number(lo=0.3, hi=2.5, open_lo=True, open_hi=True)),
        "speed_mps": optional(number(lo=0.0, hi=5.0)),
        "stamp": optional(number()),
    }
)
NAV_STATE = obj(
    {
        "x": number(),
        "y": number(),
        "yaw": optional(number(), nullable=False),
        "goal_id": optional(text()),
        "status": optional(enum("active", "succeeded", "aborted", "canceled")),
        "detail": optional(text(), nullable=False),
        "stamp": optional(number()),
    }
)
GESTURE_STATE = obj(
    {
        "gesture_id": ident(),
        "status": enum("active", "succeeded", "aborted"),
        "detail": optional(text(), nullable=False),
    }
)
ON_MAP_POINT = obj(
    {"x": number(valid=ON_OR_OFF_THE_MAP), "y": number(valid=ON_OR_OFF_THE_MAP)},
    extra="forbidden",
)
LANDMARK_REQUEST = obj(
    {
        "name": text(
            min_len=1,
            max_len=200,
            valid=st.sampled_from(["hall_sign", "office_sign", "exit_sign"]),
        ),
        "route_duration_s": optional(number(lo=0.0, hi=3600.0, valid=between(0.0, 60.0))),
        "route_complexity": optional(integer(lo=0, hi=100, valid=st.integers(0, 5))),
        "route": optional(text(max_len=200, valid=st.sampled_from(["a", "b"]))),
        "destination": optional(ON_MAP_POINT),
    },
    extra="forbidden",
)


def model(fields: dict[str, Spec]) -> Spec:
    """An optional planner model: every field has a default."""
    return obj(fields, required=False, extra="forbidden")


PLAN_REQUEST = obj(
    {
        "guide": ON_MAP_POINT,
        "visitor": ON_MAP_POINT,
        "destination": ON_MAP_POINT,
        "landmarks": Spec(
            kind="list", item=LANDMARK_REQUEST, min_len=1, max_len=200, unique_by=("name", "route")
        ),
        "base": optional(ON_MAP_POINT),
        "visitor_model": model(
            {
                "eye_height_m": optional(
                    number(lo=0.3, hi=2.5, open_lo=True, open_hi=True, valid=between(1.0, 2.0)),
                    nullable=False,
                ),
                "speed_mps": optional(
                    number(lo=0.0, hi=5.0, open_lo=True, valid=between(0.3, 2.0)), nullable=False
                ),
                "acuity": optional(
                    number(lo=0.05, hi=4.0, open_lo=True, valid=between(0.5, 2.0)), nullable=False
                ),
                "urgency": optional(number(lo=0.0, hi=1.0), nullable=False),
            }
        ),
        "guide_model": model(
            {
                "eye_height_m": optional(
                    number(lo=0.3, hi=2.5, open_lo=True, open_hi=True, valid=between(1.0, 1.5)),
                    nullable=False,
                ),
                "max_range_m": optional(
                    number(lo=0.0, hi=200.0, valid=between(0.0, 8.0)), nullable=False
                ),
            }
        ),
        "params": model(
            {
                "resolution_m": optional(number(lo=0.05, hi=5.0, open_lo=True, valid=st.just(0.4))),
                "search": optional(
                    enum("exhaustive", "propagation", "propagation_restart"), nullable=False
                ),
                "visitor_directions": optional(
                    integer(lo=4, hi=72, valid=st.sampled_from([8, 24])), nullable=False
                ),
            }
        ),
    },
    extra="forbidden",
)

#: Corruptions of one value of a valid message, and of its bytes.
FIELD_CORRUPTIONS = (
    "missing",
    "wrong_type",
    "non_finite",
    "out_of_range",
    "unknown_field",
    "duplicate",
    "deep_nesting",
)
BYTE_CORRUPTIONS = ("not_an_object", "not_utf8", "binary", "truncated", "stray_byte", "deep_array")


@dataclass(frozen=True)
class Case:
    """A payload and how it was made: ``corruption`` is None for a valid message."""

    payload: bytes
    corruption: str | None
    message: dict[str, Any]

    @property
    def valid(self) -> bool:
        return self.corruption is None


def valid_value(spec: Spec) -> st.SearchStrategy[Any]:
    """Values the documentation allows (null aside: see :func:`valid_field`)."""
    if spec.valid is not None:
        return spec.valid
    if spec.kind == "float":
        return st.floats(
            min_value=spec.lo,
            max_value=spec.hi,
            exclude_min=spec.open_lo and spec.lo is not None,
            exclude_max=spec.open_hi and spec.hi is not None,
            allow_nan=False,
            allow_infinity=False,
        )
    if spec.kind == "int":
        return st.integers(
            min_value=None if spec.lo is None else int(spec.lo),
            max_value=None if spec.hi is None else int(spec.hi),
        )
    if spec.kind == "str":
        return st.text(min_size=spec.min_len, max_size=min(spec.max_len or 40, 40))
    if spec.kind == "enum":
        return st.sampled_from(spec.choices)
    if spec.kind == "list":
        assert spec.item is not None
        keys = spec.unique_by
        return st.lists(
            valid_value(spec.item),
            min_size=max(spec.min_len, 1),
            max_size=3,
            unique_by=(lambda d: tuple(d.get(k) for k in keys)) if keys else None,
        )
    required = {k: valid_field(s) for k, s in spec.fields.items() if s.required}
    optional_ = {k: valid_field(s) for k, s in spec.fields.items() if not s.required}
    return st.fixed_dictionaries(required, optional=optional_)


def valid_field(spec: Spec) -> st.SearchStrategy[Any]:
    return st.one_of(st.none(), valid_value(spec)) if spec.nullable else valid_value(spec)


def valid_message(spec: Spec) -> st.SearchStrategy[dict[str, Any]]:
    """A valid message, with unknown fields now and then where they are ignored."""
    base = valid_value(spec)
    if spec.extra == "forbidden":
        return base
    extra = st.dictionaries(
        st.text(min_size=1, max_size=12).filter(lambda k: k not in spec.fields),
        st.one_of(st.none(), st.integers(), st.text(max_size=20)),
        max_size=2,
    )
    return st.builds(lambda m, more: {**more, **m}, base, extra)


Path = tuple[str | int, ...]


def values_in(spec: Spec, value: Any, path: Path = ()) -> Iterator[tuple[Path, Spec, Any]]:
    """Every value of a message with its spec and path; fields of an object that are absent
    come with ``_ABSENT`` (a value can be put there)."""
    yield path, spec, value
    if spec.kind == "object" and isinstance(value, dict):
        for key, sub in spec.fields.items():
            yield from values_in(sub, value.get(key, _ABSENT), (*path, key))
    elif spec.kind == "list" and isinstance(value, list) and spec.item is not None:
        for i, item in enumerate(value):
            yield from values_in(spec.item, item, (*path, i))


_ABSENT = object()


def put(message: dict[str, Any], path: Path, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(message)
    parent: Any = out
    for step in path[:-1]:
        parent = parent[step]
    if value is _ABSENT:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return out


def wrong_type(spec: Spec) -> st.SearchStrategy[Any]:
    """JSON values of another type than ``spec``'s (numeric strings and booleans are left out
    of what numbers get: the documentation does not say how those read)."""
    others: list[Any]
    if spec.kind in ("float", "int"):
        others = ["left", "", "1.5 m", [1.5], {"value": 1.5}]
        if spec.kind == "int":
            others.append(1.5)
    elif spec.kind in ("str", "enum"):
        others = [7, 1.5, True, ["a"], {"a": "b"}]
    elif spec.kind == "list":
        others = ["x", 3, True, {"a": 1}]
    else:
        others = ["x", 3, True, [1, 2]]
    if not spec.nullable:
        others.append(None)
    return st.sampled_from(others)


def out_of_range(spec: Spec) -> st.SearchStrategy[Any] | None:
    """Values just or far outside what ``spec`` documents, None when it documents no range."""
    options: list[st.SearchStrategy[Any]] = []
    if spec.kind in ("float", "int"):
        step = 1 if spec.kind == "int" else 1e-6
        if spec.lo is not None:
            lo = spec.lo
            options.append(st.just(lo) if spec.open_lo else st.just(lo - step))
            options.append(st.integers(1, 10**6).map(lambda d: lo - d))
        if spec.hi is not None:
            hi = spec.hi
            options.append(st.just(hi) if spec.open_hi else st.just(hi + step))
            options.append(st.integers(1, 10**6).map(lambda d: hi + d))
    elif spec.kind == "str":
        if spec.min_len > 0:
            options.append(st.just(""))
        if spec.max_len is not None:
            too_long = st.integers(spec.max_len + 1, spec.max_len + 40_000)
            options.append(too_long.map(lambda n: "x" * n))
    elif spec.kind == "enum":
        options.append(
            st.one_of(
                st.sampled_from(["", "moon", "*", "ACTIVE", "Seen"]), st.text(max_size=10)
            ).filter(lambda v: v not in spec.choices)
        )
    elif spec.kind == "list" and spec.min_len > 0:
        options.append(st.just([]))
    return st.one_of(options) if options else None


NON_FINITE = st.sampled_from(["NaN", "Infinity", "-Infinity", "1e400", "-1e400"]).map(raw)


#: What each case is: every corruption, and a valid message twice as often.
KINDS: tuple[str | None, ...] = (*FIELD_CORRUPTIONS, *BYTE_CORRUPTIONS, None, None)


def burst(spec: Spec, send: Callable[[Case], None]) -> None:
    """At least ``EXAMPLES`` cases of ``spec``, each kind of ``KINDS`` in turn getting its
    share, so how often each is sent does not hang on the draws' luck (drawn one among 15,
    a kind came 6 times in 1,000 once)."""
    share = math.ceil(EXAMPLES / len(KINDS))
    for kind in KINDS:

        @settings(FUZZ_SETTINGS, max_examples=share)
        @given(c=case(spec, kind))
        def send_one(c: Case) -> None:
            send(c)

        send_one()


@st.composite
def case(draw: st.DrawFn, spec: Spec, corruption: str | None) -> Case:
    """A valid message of ``spec``, then the named corruption of it (None: none)."""
    message = draw(valid_message(spec))
    if corruption is None:  # sent as it is, compact or indented
        return Case(to_json(message, indent=draw(st.sampled_from([None, 2]))), None, message)
    targets: list[tuple[Path, Any]] = []  # (where, what to put there)
    for path, sub, value in values_in(spec, message):
        present = value is not _ABSENT
        in_object = bool(path) and isinstance(path[-1], str)
        if corruption == "missing" and present and in_object and sub.required:
            targets.append((path, _ABSENT))
        elif corruption == "wrong_type" and path:
            targets.append((path, draw(wrong_type(sub))))
        elif corruption == "non_finite" and sub.kind == "float":
            targets.append((path, draw(NON_FINITE)))
        elif corruption == "out_of_range" and (bad := out_of_range(sub)) is not None:
            targets.append((path, draw(bad)))
        elif corruption == "unknown_field" and isinstance(value, dict):
            if sub.extra == "forbidden":
                known = frozenset(sub.fields)
                key = draw(st.text(min_size=1, max_size=12).filter(lambda k: k not in known))  # noqa: B023
                targets.append(((*path, key), draw(st.one_of(st.none(), st.integers()))))
        elif corruption == "duplicate" and isinstance(value, list) and value and sub.unique_by:
            targets.append((path, [*value, draw(st.sampled_from(value))]))
        elif corruption == "deep_nesting" and path and sub.kind != "list":
            depth = draw(st.integers(100, 20_000))
            targets.append((path, raw("[" * depth + "]" * depth)))
    if targets:
        where, what = draw(st.sampled_from(targets))
        return Case(to_json(put(message, where, what)), corruption, message)
    if corruption not in BYTE_CORRUPTIONS:  # nothing of that kind here: corrupt its bytes
        corruption = draw(st.sampled_from(BYTE_CORRUPTIONS))
    return Case(corrupt_bytes(draw, corruption, message), corruption, message)


def corrupt_bytes(draw: st.DrawFn, corruption: str, message: dict[str, Any]) -> bytes:
    valid = to_json(message)
    if corruption == "not_an_object":
        return to_json(
            draw(st.sampled_from([[message], list(message), "a message", 42, None, True]))
        )
    if corruption == "not_utf8":  # 0xFF never appears in UTF-8, let alone starts JSON
        return b"\xff\xfe" + draw(st.sampled_from([valid, draw(st.binary(max_size=32))]))
    if corruption == "binary":  # NUL is no JSON token
        return b"\x00" + draw(st.binary(max_size=64))
    if corruption == "truncated":  # a proper prefix of an object never closes it
        return valid[: draw(st.integers(min_value=0, max_value=len(valid) - 1))]
    if corruption == "stray_byte":  # the first quote, the key's, becomes a lone UTF-8 lead
        return valid.replace(b'"', b"\xc3", draw(st.integers(min_value=1, max_value=5)))
    assert corruption == "deep_array"  # valid JSON, deeply nested, and no object
    depth = draw(st.integers(min_value=100, max_value=20_000))
    return b"[" * depth + b"]" * depth


#: The messages each fuzzed key carries.
TEMPLATES: dict[str, tuple[str, Spec]] = {
    "dialogue_request": ("GuidanceRequest", GUIDANCE_REQUEST),
    "dialogue_answer": ("VisitorAnswer", VISITOR_ANSWER),
    "human": ("HumanState", HUMAN_STATE),
    "nav_state": ("NavState", NAV_STATE),
    "gesture_state": ("GestureState", GESTURE_STATE),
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


def rejections(caplog: pytest.LogCaptureFixture, model: str, key_part: str) -> list:
    """The agent's one-line warnings about dropped payloads of ``model`` on a key."""
    return [
        r
        for r in caplog.records
        if r.name == "guide_agent.net.transport"
        and r.threadName != "sim-world"  # the sim decodes requests too, for its own use
        and r.getMessage().startswith(f"dropped malformed {model} on ")
        and key_part in r.getMessage()
    ]


def settle(predicate: Callable[[], bool], guard_s: float = 20.0) -> bool:
    """Wait until ``predicate`` holds, then a little longer so that extra records show up."""
    give_up = time.monotonic() + guard_s
    while time.monotonic() < give_up and not predicate():
        time.sleep(0.02)
    time.sleep(0.3)
    return predicate()


def as_recorded(payload: Any) -> str:
    """A payload as the test's recorder keeps it (its JSON, or None), comparable and hashable."""
    if isinstance(payload, bytes):
        try:
            payload = from_json(payload)  # the recorder's parser (tests/guide_agent/loopback.py)
        except ValueError:
            payload = None
    try:
        return json.dumps(payload, sort_keys=True)
    except (ValueError, RecursionError):
        return "deep"


def until_quiet(count: Callable[[], int], *, still_s: float = 0.5, guard_s: float = 20.0) -> bool:
    """Wait until ``count`` has not changed for ``still_s``; False if it still changes after
    ``guard_s``."""
    give_up = time.monotonic() + guard_s
    last, since = count(), time.monotonic()
    while time.monotonic() < give_up:
        time.sleep(0.05)
        now = count()
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= still_s:
            return True
    return False


def assert_every_kind_was_made(cases: list[Case]) -> Counter[str | None]:
    """Valid messages and every corruption of bytes were sent, and many of fields."""
    made = Counter(c.corruption for c in cases)
    # each kind its share (burst): a field corruption the message has no place for becomes
    # one of bytes, so those only grow
    rounds = len(cases) // len(KINDS)
    assert made[None] >= 2 * rounds, made
    assert all(made[k] >= rounds for k in BYTE_CORRUPTIONS), made
    assert sum(made[k] for k in FIELD_CORRUPTIONS) >= 200, made
    return made


@pytest.mark.parametrize("key_name", list(TEMPLATES))
def test_fuzzed_payloads_are_dropped_one_log_line_each_and_the_agent_serves_on(
    system: System, key_name: str, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    s = system
    model, spec = TEMPLATES[key_name]
    junk = s.net.peer()
    assert s._wait(lambda: agent_alive(junk, s.keys))
    key = s.keys.human("fuzzed") if key_name == "human" else getattr(s.keys, key_name)
    pub = junk.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    cases: list[Case] = []

    def publish(c: Case) -> None:
        cases.append(c)
        pub.put(c.payload)

    burst(spec, publish)
    assert len(cases) >= EXAMPLES
    assert_every_kind_was_made(cases)
    n_bad = sum(not c.valid for c in cases)
    key_part = key.rsplit("/", 1)[0] if key_name == "human" else key
    assert settle(lambda: len(rejections(caplog, model, key_part)) >= n_bad)
    records = rejections(caplog, model, key_part)
    assert len(records) == n_bad  # one per corrupted payload, none for a valid one
    assert all("\n" not in r.getMessage() and "\r" not in r.getMessage() for r in records)
    assert all(len(r.getMessage()) < 800 for r in records)
    assert s.agent._thread is not None and s.agent._thread.is_alive()
    # the burst is over for the other peers too (the test's recorder has stopped hearing it),
    # so what follows is not served behind it: at time scale 20, half a wall second behind it
    # is navigation silent for 10 s. (Not "has every payload": a peer may lose a few of a
    # burst while its direct link to the sender comes up, which is Zenoh's business.)
    suffix = key[len(s.keys.prefix) + 1 :]
    sent = {as_recorded(c.payload) for c in cases}  # not what the sim says on the same key
    assert until_quiet(lambda: sum(as_recorded(d) in sent for d in s.recorder.on(suffix)))

    if key_name == "dialogue_request":  # valid requests were answered, once each
        # (a request_id sent twice is one request: guide_agent/task/ledger.py)
        asked = {c.message["request_id"] for c in cases if c.valid}
        assert s.recorder.wait_for(
            lambda rec: len(rec.on("task/result")) >= len(asked), guard_s=20.0
        )
        # an ordered sentinel, not a sleep: requests are served in turn, so a second service
        # of one of them would be queued, and answered, before this one is
        sentinel = f"sentinel-{uuid.uuid4().hex[:6]}"
        pub.put(
            GuidanceRequest(
                request_id=sentinel, visitor_id="visitor", destination="nowhere"
            ).to_bytes()
        )
        assert s.recorder.wait_for(
            lambda rec: any(r["request_id"] == sentinel for r in rec.on("task/result")),
            guard_s=20.0,
        )
        answered = Counter(r["request_id"] for r in s.recorder.on("task/result"))
        assert answered == Counter([*asked, sentinel])
        # they ask for no destination of the scene: each is refused, naming what was asked
        results = s.recorder.on("task/result")
        assert all(r["outcome"] == "rejected" and "nowhere" in r["reason"] for r in results)

    d = s.serve(["hall"])
    assert [r.outcome for r in d.results] == ["succeeded"], [r.reason for r in d.results]


def test_fuzzed_plan_queries_get_one_single_line_reply_error_each(
    system: System, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    s = system
    client = s.net.peer()
    assert s._wait(lambda: agent_alive(client, s.keys))
    sent: list[tuple[Case, Any]] = []

    def query(c: Case) -> None:
        sent.append((c, client.get(s.keys.svp_plan, payload=c.payload, timeout=30.0)))

    burst(PLAN_REQUEST, query)
    assert len(sent) >= EXAMPLES
    assert_every_kind_was_made([c for c, _ in sent])
    n_bad = 0
    for c, handler in sent:
        replies = list(handler)
        assert len(replies) == 1, (c.corruption, c.payload[:200])
        reply = replies[0]
        if not c.valid:
            n_bad += 1
            assert reply.err is not None, (c.corruption, c.payload[:200])
            message = reply.err.payload.to_string()
            assert message.startswith(("invalid PlanRequest: ", "empty query")), (
                c.corruption,
                message,
            )
            assert "\n" not in message and len(message) < 800
        elif reply.err is not None:  # valid, but off the map, an unknown landmark, busy ...
            message = reply.err.payload.to_string()
            assert message.startswith(("bad request: ", "busy: ")), (c.payload[:300], message)
            assert "\n" not in message and len(message) < 800
        else:
            result = json.loads(reply.ok.payload.to_bytes())
            assert result["status"] in ("ok", "no_solution"), result
    # how many random valid requests land on the map and find the queue free is chance (a
    # burst fills the 32 places): a known-good request after the burst must be planned
    control = s.desk.planner.request_for("office", guide_xy=BASE_XY, visitor_xy=VISITOR_XY)
    (answer,) = list(client.get(s.keys.svp_plan, payload=control.model_dump_json(), timeout=30.0))
    assert answer.ok is not None, answer.err.payload.to_string() if answer.err else ""
    assert json.loads(answer.ok.payload.to_bytes())["status"] == "ok"

    def invalid_records() -> list[logging.LogRecord]:
        return [
            r
            for r in caplog.records
            if r.getMessage().startswith("svp/plan: rejected an invalid PlanRequest: ")
        ]

    assert settle(lambda: len(invalid_records()) >= n_bad)
    assert len(invalid_records()) == n_bad  # one line per corrupted payload
    assert all("\n" not in r.getMessage() for r in invalid_records())
    assert s.agent._thread is not None and s.agent._thread.is_alive()

    good = client.get(s.keys.svp_plan, payload=to_json(PLAN_TEMPLATE), timeout=30.0)
    (reply,) = list(good)
    assert reply.ok is not None, reply.err.payload.to_string() if reply.err else ""
    assert json.loads(reply.ok.payload.to_bytes())["status"] == "ok"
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
