"""Zenoh plumbing for behaviours: subscriptions polled from the tick thread, typed publishing.

Behaviours never block a tick, so nothing here waits. Where only the latest samples matter
(navigation, perception, gestures, answers) the Zenoh callback decodes each sample as it comes
and keeps the valid ones in a bounded ring, so every malformed payload is logged, one line
each, however fast they arrive; guidance requests, none of which may be lost, go through a
``FifoChannel`` (Zenoh holds back the sender when it is full) that :meth:`Inbox.drain` empties
with ``try_recv``. Malformed payloads are decoded by :func:`guide_agent.transport.decode`,
which logs one line and drops them.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import zenoh
from pydantic import BaseModel

from guide_agent.transport import decode
from guide_msgs.keys import Keys
from guide_msgs.messages import (
    GestureState,
    GuidanceRequest,
    HumanState,
    Message,
    NavState,
    VisitorAnswer,
)

log = logging.getLogger(__name__)

M = TypeVar("M", bound=BaseModel)

#: Capacity of the ring buffers of latest-value keys (10 Hz streams polled at >= 10 Hz).
RING_CAPACITY = 64
#: Visitors remembered at once (the least recently perceived are forgotten first).
MAX_HUMANS = 64
#: Capacity of the FIFO of guidance requests; a burst beyond it waits in Zenoh's own buffers.
REQUEST_FIFO_CAPACITY = 1024


class Inbox(Generic[M]):
    """One subscription whose samples the tick thread pulls with :meth:`drain`.

    ``ring``: decoded on arrival, the latest ``RING_CAPACITY`` valid ones kept; else a FIFO
    channel decoded at drain time. ``received`` counts samples, ``dropped`` malformed ones."""

    def __init__(
        self, *, session: zenoh.Session, key: str, model: type[M], ring: bool = True
    ) -> None:
        self.key = key
        self.model = model
        self.received = 0
        self.dropped = 0
        self._lock = threading.Lock()
        self._ring: deque[M] = deque(maxlen=RING_CAPACITY)
        self._fifo: zenoh.Subscriber[zenoh.handlers.Handler[zenoh.Sample]] | None = None
        self._cb: zenoh.Subscriber[None] | None = None
        if ring:
            self._cb = session.declare_subscriber(key, self._on_sample)
        else:
            self._fifo = session.declare_subscriber(
                key, zenoh.handlers.FifoChannel(REQUEST_FIFO_CAPACITY)
            )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh thread: decode now (one log line per malformed payload), keep the valid."""
        try:
            msg = decode(self.model, sample.payload.to_bytes(), key=str(sample.key_expr))
        except Exception as exc:  # never raise into Zenoh
            log.warning("dropped a sample on %s: %s", self.key, type(exc).__name__)
            msg = None
        with self._lock:
            self.received += 1
            if msg is None:
                self.dropped += 1
            else:
                self._ring.append(msg)

    def drain(self, limit: int = 10_000) -> list[M]:
        """Every valid sample received since the last call; malformed ones are dropped."""
        if self._fifo is None:
            with self._lock:
                out = list(self._ring)
                self._ring.clear()
            return out
        out = []
        for _ in range(limit):
            sample = self._fifo.try_recv()
            if sample is None:
                break
            msg = decode(self.model, sample.payload.to_bytes(), key=str(sample.key_expr))
            with self._lock:
                self.received += 1
                if msg is None:
                    self.dropped += 1
            if msg is not None:
                out.append(msg)
        return out

    def close(self) -> None:
        for sub in (self._cb, self._fifo):
            if sub is not None:
                sub.undeclare()
        self._cb = self._fifo = None


@dataclass
class TimedAnswer:
    """A visitor answer and the order it arrived in (so a question only sees later answers)."""

    seq: int
    answer: VisitorAnswer


class Bus:
    """What the agent hears and says over Zenoh, refreshed once per tick by :meth:`poll`.

    Behaviours read the latest navigation state, human states, gesture states and answers from
    here and publish through :meth:`put`. ``clock`` is monotonic seconds.
    """

    def __init__(
        self, *, session: zenoh.Session, keys: Keys, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.session = session
        self.keys = keys
        self.clock = clock
        self.nav_state: NavState | None = None
        self.nav_state_at: float | None = None
        self.humans: dict[str, tuple[HumanState, float]] = {}
        self.gestures: dict[str, GestureState] = {}
        self.answers: deque[TimedAnswer] = deque(maxlen=256)
        self._next_seq = 0
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._inboxes: list[Inbox[BaseModel]] = []
        self._nav: Inbox[NavState] | None = None
        self._humans: Inbox[HumanState] | None = None
        self._gestures: Inbox[GestureState] | None = None
        self._answers: Inbox[VisitorAnswer] | None = None
        self.requests: Inbox[GuidanceRequest] | None = None

    def open(self) -> None:
        """Declare the subscriptions (the house's ``setup`` step for the whole agent)."""
        s, k = self.session, self.keys
        self._nav = Inbox(session=s, key=k.nav_state, model=NavState)
        self._humans = Inbox(session=s, key=k.humans, model=HumanState)
        self._gestures = Inbox(session=s, key=k.gesture_state, model=GestureState)
        self._answers = Inbox(session=s, key=k.dialogue_answer, model=VisitorAnswer)
        self.requests = Inbox(session=s, key=k.dialogue_request, model=GuidanceRequest, ring=False)
        self._inboxes = [self._nav, self._humans, self._gestures, self._answers, self.requests]  # type: ignore[list-item]

    def poll(self) -> None:
        """Pull everything that arrived since the last tick into the latest-value caches."""
        if self._nav is None or self._humans is None or self._gestures is None:
            raise RuntimeError("Bus.poll() before Bus.open()")
        assert self._answers is not None
        now = self.clock()
        for nav in self._nav.drain():
            self.nav_state, self.nav_state_at = nav, now
        for human in self._humans.drain():
            self.humans[human.visitor_id] = (human, now)
        if len(self.humans) > MAX_HUMANS:  # a public place sees many visitors over days
            by_age = sorted(self.humans, key=lambda vid: self.humans[vid][1])
            for vid in by_age[: len(self.humans) - MAX_HUMANS]:
                del self.humans[vid]
        for gesture in self._gestures.drain():
            self.gestures[gesture.gesture_id] = gesture
        if len(self.gestures) > 256:  # old gestures are never asked about again
            for gid in list(self.gestures)[: len(self.gestures) - 256]:
                del self.gestures[gid]
        for answer in self._answers.drain():
            self.answers.append(TimedAnswer(seq=self._next_seq, answer=answer))
            self._next_seq += 1

    def next_answer_seq(self) -> int:
        """Sequence number the next answer will get: a question asked now waits for >= this."""
        return self._next_seq

    def human(self, visitor_id: str) -> tuple[HumanState, float] | None:
        return self.humans.get(visitor_id)

    def _publisher(self, key: str) -> zenoh.Publisher:
        """Results, utterances and commands block rather than drop when the link is congested
        (a burst of 100 rejections must all arrive); status snapshots may be dropped."""
        pub = self._publishers.get(key)
        if pub is None:
            k = self.keys
            must_arrive = key in (
                k.task_result,
                k.dialogue_say,
                k.nav_goal,
                k.nav_cancel,
                k.gesture_point,
                k.gesture_cancel,
            )
            pub = self.session.declare_publisher(
                key,
                encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=(
                    zenoh.CongestionControl.BLOCK if must_arrive else zenoh.CongestionControl.DROP
                ),
            )
            self._publishers[key] = pub
        return pub

    def put(self, key: str, message: Message) -> None:
        """Publish one message as JSON (a declared publisher per key, reused)."""
        self._publisher(key).put(message.to_bytes())

    def heard_by_someone(self, key: str) -> bool:
        """Whether any subscriber matches ``key`` right now (e.g. is navigation listening?)."""
        return bool(self._publisher(key).matching_status)

    def close(self) -> None:
        for inbox in self._inboxes:
            inbox.close()
        self._inboxes.clear()
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()
