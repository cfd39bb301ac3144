"""The port through which behaviours reach the world, and an in-memory implementation of it,
so behaviours never see Zenoh (or any middleware) and the tree runs in tests without one.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType
from typing import Protocol

from guide_msgs.messages import GestureState, HumanState, Message, NavState, VisitorAnswer

#: Visitors remembered at once (the least recently perceived are forgotten first).
MAX_HUMANS = 64
#: Gestures remembered at once (old gestures are never asked about again).
MAX_GESTURES = 256
#: Answers remembered at once (a question only looks at answers given after it was asked).
MAX_ANSWERS = 256


class Outbound(StrEnum):
    """What behaviours publish; each value names its key in :class:`guide_msgs.keys.Keys`."""

    NAV_GOAL = "nav_goal"
    NAV_CANCEL = "nav_cancel"
    GESTURE_POINT = "gesture_point"
    GESTURE_CANCEL = "gesture_cancel"
    SAY = "dialogue_say"
    TASK_PLAN = "task_plan"


@dataclass(frozen=True)
class TimedAnswer:
    """A visitor answer and the order it arrived in (so a question only sees later answers)."""

    seq: int
    answer: VisitorAnswer


@dataclass(frozen=True, kw_only=True)
class Heard:
    """The latest of what the world reported, as of one instant (``at``, the port's clock).

    ``nav_state_at`` and the second element of each ``humans`` value are when the port received
    them (port clock), which is what the silence and perception-lost timeouts judge."""

    at: float
    nav_state: NavState | None = None
    nav_state_at: float | None = None
    humans: Mapping[str, tuple[HumanState, float]] = field(default_factory=dict)
    gestures: Mapping[str, GestureState] = field(default_factory=dict)
    answers: tuple[TimedAnswer, ...] = ()
    next_answer_seq: int = 0


class WorldPort(Protocol):
    """What a behaviour may do to the world: read the clock, see what was heard, publish.

    Behaviours publish commands through :meth:`publish` with a :class:`Outbound` topic, and
    what the world reports (navigation, perception, gestures, answers) reaches them on the
    blackboard, copied there once per tick by :class:`behaviours.perception.WorldToBlackboard`
    from :meth:`heard`. The agent's Zenoh bus (:class:`guide_agent.net.bus.Bus`) is one
    implementation; :class:`InMemoryPort` is another, for tests and for embedding the tree under
    another middleware.
    """

    def clock(self) -> float:
        """Monotonic seconds (wall time: the agent's waits divide world seconds by the scale)."""
        ...

    def heard(self) -> Heard: ...

    def publish(self, topic: Outbound, message: Message) -> None: ...


class LatestValues:
    """The bounded latest-value caches both ports keep (thread-safe; a public place sees many
    visitors and gestures over days, so each cache forgets its oldest entries)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._nav: NavState | None = None
        self._nav_at: float | None = None
        self._humans: dict[str, tuple[HumanState, float]] = {}
        self._gestures: dict[str, GestureState] = {}
        self._answers: deque[TimedAnswer] = deque(maxlen=MAX_ANSWERS)
        self._next_seq = 0

    def record(self, message: Message, now: float) -> None:
        """Keep one report; messages of other types are ignored."""
        with self._lock:
            if isinstance(message, NavState):
                self._nav, self._nav_at = message, now
            elif isinstance(message, HumanState):
                self._humans.pop(message.visitor_id, None)  # re-inserted last: newest
                self._humans[message.visitor_id] = (message, now)
                while len(self._humans) > MAX_HUMANS:
                    del self._humans[next(iter(self._humans))]
            elif isinstance(message, GestureState):
                self._gestures.pop(message.gesture_id, None)
                self._gestures[message.gesture_id] = message
                while len(self._gestures) > MAX_GESTURES:
                    del self._gestures[next(iter(self._gestures))]
            elif isinstance(message, VisitorAnswer):
                self._answers.append(TimedAnswer(seq=self._next_seq, answer=message))
                self._next_seq += 1

    def snapshot(self, now: float) -> Heard:
        with self._lock:
            return Heard(
                at=now,
                nav_state=self._nav,
                nav_state_at=self._nav_at,
                humans=MappingProxyType(dict(self._humans)),
                gestures=MappingProxyType(dict(self._gestures)),
                answers=tuple(self._answers),
                next_answer_seq=self._next_seq,
            )


class InMemoryPort:
    """A :class:`WorldPort` with no middleware: :meth:`hear` feeds it reports, ``published``
    records every command in order, and ``on_publish`` callbacks (a scripted world) may answer
    them at once. ``clock`` defaults to the monotonic clock; a test may pass a manual one."""

    def __init__(self, *, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._latest = LatestValues()
        self._lock = threading.Lock()
        self.published: list[tuple[Outbound, Message]] = []
        self._listeners: list[Callable[[Outbound, Message], None]] = []

    def clock(self) -> float:
        return self._clock()

    def heard(self) -> Heard:
        return self._latest.snapshot(self._clock())

    def hear(self, message: Message) -> None:
        """A report from the world (NavState, HumanState, GestureState or VisitorAnswer)."""
        self._latest.record(message, self._clock())

    def publish(self, topic: Outbound, message: Message) -> None:
        with self._lock:
            self.published.append((topic, message))
            listeners = list(self._listeners)
        for listener in listeners:
            listener(topic, message)

    def on_publish(self, listener: Callable[[Outbound, Message], None]) -> None:
        with self._lock:
            self._listeners.append(listener)

    def sent(self, topic: Outbound) -> list[Message]:
        """Everything published on ``topic``, in order."""
        with self._lock:
            return [m for t, m in self.published if t == topic]
