"""The agent's Zenoh bus: the behaviours' :class:`behaviours.port.WorldPort` over Zenoh, plus the
guidance-request intake and the agent's own publishing (results, status).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import zenoh
from pydantic import BaseModel

from behaviours.port import Heard, LatestValues, Outbound
from guide_agent.net.delivery import (
    DEFAULT_DELIVERY,
    DeliveryConfig,
    reliable_publisher,
    reliable_subscriber,
)
from guide_agent.net.transport import decode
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
#: Capacity of the FIFO of guidance requests; a burst beyond it waits in Zenoh's own buffers.
REQUEST_FIFO_CAPACITY = 1024


class Inbox(Generic[M]):
    """One subscription whose samples the tick thread pulls with :meth:`drain`.

    ``ring``: decoded on arrival, the latest ``RING_CAPACITY`` valid ones kept; else a FIFO
    channel decoded at drain time. ``reliable``: through an AdvancedSubscriber (history and
    recovery across link drops, guide_agent/net/delivery.py). ``received`` counts samples,
    ``dropped`` malformed ones."""

    def __init__(
        self,
        *,
        session: zenoh.Session,
        key: str,
        model: type[M],
        ring: bool = True,
        reliable: bool = False,
        delivery: DeliveryConfig = DEFAULT_DELIVERY,
    ) -> None:
        self.key = key
        self.model = model
        self.received = 0
        self.dropped = 0
        self._lock = threading.Lock()
        self._ring: deque[M] = deque(maxlen=RING_CAPACITY)
        self._fifo: Any = None  # a (advanced) subscriber with a FIFO handler: try_recv()
        self._cb: Any = None  # a (advanced) subscriber with a callback
        handler: Any = (
            self._on_sample if ring else zenoh.handlers.FifoChannel(REQUEST_FIFO_CAPACITY)
        )
        declared: Any
        if reliable:
            declared = reliable_subscriber(session, key, handler, config=delivery)
        else:
            declared = session.declare_subscriber(key, handler)
        if ring:
            self._cb = declared
        else:
            self._fifo = declared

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


class Bus:
    """What the agent hears and says over Zenoh, refreshed once per tick by :meth:`poll`.

    As a :class:`behaviours.port.WorldPort`: :meth:`heard` is the latest navigation state,
    human states, gesture states and answers as of the last poll, and :meth:`publish` sends a
    behaviour's command on its key. ``clock`` is monotonic seconds.

    Delivery (docs/interfaces.md): ``dialogue/say``, ``task/status`` and ``task/result`` go out
    through AdvancedPublishers and ``dialogue/request`` and ``dialogue/answer`` come in through
    AdvancedSubscribers, so a link that drops for a few seconds loses nothing.

    Every declaration the agent makes goes through the bus (the plan queryable and the peers'
    liveliness subscriber too), so one :meth:`Bus.close` releases them all.

    Behaviours never block a tick, so nothing here waits. Where only the latest samples matter
    (navigation, perception, gestures, answers) the Zenoh callback decodes each sample as it comes
    and keeps the valid ones in a bounded ring, so every malformed payload is logged, one line
    each, however fast they arrive; guidance requests, none of which may be lost, go through a
    ``FifoChannel`` (Zenoh holds back the sender when it is full) that :meth:`Inbox.drain` empties
    with ``try_recv``. Malformed payloads are decoded by :func:`guide_agent.net.transport.decode`,
    which logs one line and drops them.
    """

    def __init__(
        self,
        *,
        session: zenoh.Session,
        keys: Keys,
        clock: Callable[[], float] = time.monotonic,
        delivery: DeliveryConfig = DEFAULT_DELIVERY,
    ) -> None:
        self.session = session
        self.keys = keys
        self.delivery = delivery
        self._clock = clock
        self._reliable_keys = (keys.dialogue_say, keys.task_status, keys.task_result)
        self._reliable: dict[str, Any] = {}
        self._latest = LatestValues()
        self._heard = Heard(at=clock())
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._inboxes: list[Inbox[BaseModel]] = []
        self._reports: list[Inbox[BaseModel]] = []
        self.requests: Inbox[GuidanceRequest] | None = None
        self._declared: list[Any] = []  # wake subscribers, tokens, queryables, watchers

    def open(self, *, on_arrival: Callable[[], None] | None = None) -> None:
        """Declare the subscriptions (the house's ``setup`` step for the whole agent).
        ``on_arrival`` is called on a Zenoh thread when a request or an answer arrives (to
        tick at once rather than at the next period)."""
        s, k = self.session, self.keys
        if on_arrival is not None:
            for key in (k.dialogue_request, k.dialogue_answer):
                self._declared.append(s.declare_subscriber(key, lambda _s: on_arrival()))
        self._reports = [
            Inbox(session=s, key=k.nav_state, model=NavState),
            Inbox(session=s, key=k.humans, model=HumanState),
            Inbox(session=s, key=k.gesture_state, model=GestureState),
            Inbox(
                session=s,
                key=k.dialogue_answer,
                model=VisitorAnswer,
                reliable=True,
                delivery=self.delivery,
            ),
        ]
        self.requests = Inbox(
            session=s,
            key=k.dialogue_request,
            model=GuidanceRequest,
            ring=False,
            reliable=True,
            delivery=self.delivery,
        )
        for key in self._reliable_keys:  # declared now: late subscribers find them at once
            self._reliable[key] = reliable_publisher(s, key, config=self.delivery)
        self._inboxes = [*self._reports, self.requests]  # type: ignore[list-item]

    def poll(self) -> None:
        """Pull everything that arrived since the last tick into the latest-value caches."""
        if not self._reports:
            raise RuntimeError("Bus.poll() before Bus.open()")
        now = self._clock()
        for inbox in self._reports:
            for message in inbox.drain():
                self._latest.record(message, now)  # type: ignore[arg-type]
        self._heard = self._latest.snapshot(now)

    # --- the port ---------------------------------------------------------------------------

    def clock(self) -> float:
        return self._clock()

    def heard(self) -> Heard:
        return self._heard

    def publish(self, topic: Outbound, message: Message) -> None:
        self.put(getattr(self.keys, topic.value), message)

    # --- for the agent ----------------------------------------------------------------------

    @property
    def nav_state(self) -> NavState | None:
        return self._heard.nav_state

    def human(self, visitor_id: str) -> tuple[HumanState, float] | None:
        return self._heard.humans.get(visitor_id)

    def _publisher(self, key: str) -> zenoh.Publisher:
        """Results, utterances and commands block rather than drop when the link is congested
        (a burst of 100 rejections must all arrive); status snapshots may be dropped."""
        pub = self._publishers.get(key)
        if pub is None:
            k = self.keys
            must_arrive = key in (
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
        """Publish one message as JSON (a declared publisher per key, reused; the reliable
        keys through their AdvancedPublisher)."""
        reliable = self._reliable.get(key)
        if reliable is not None:
            reliable.put(message.to_bytes())
        else:
            self._publisher(key).put(message.to_bytes())

    def heard_by_someone(self, key: str) -> bool:
        """Whether any subscriber matches ``key`` right now (e.g. is navigation listening?);
        plain keys only (an AdvancedPublisher's subscribers get its history anyway)."""
        if key in self._reliable_keys:
            raise ValueError(f"{key} is published reliably: no matching status to ask")
        # zenoh's stubs type matching_status as bool; it is a MatchingStatus object (always
        # truthy): its ``matching`` field is the answer
        return bool(getattr(self._publisher(key).matching_status, "matching", False))

    def announce(self, component: str) -> None:
        """Hold ``component``'s liveliness token (``alive/{component}``) until :meth:`close`."""
        self._declared.append(self.session.liveliness().declare_token(self.keys.alive(component)))

    def queryable(self, key: str, handler: Callable[[zenoh.Query], None]) -> Any:
        """Declare a queryable on ``key``; :meth:`undeclare` it, or :meth:`close` does."""
        declared = self.session.declare_queryable(key, handler)
        self._declared.append(declared)
        return declared

    def liveliness_watch(self, key: str, handler: Callable[[zenoh.Sample], None]) -> Any:
        """Subscribe to the liveliness tokens under ``key``, those already declared too."""
        declared = self.session.liveliness().declare_subscriber(key, handler, history=True)
        self._declared.append(declared)
        return declared

    def undeclare(self, declared: Any) -> None:
        """Undeclare one declaration made here (a closed session has nothing left to undo)."""
        if declared in self._declared:
            self._declared.remove(declared)
        try:
            declared.undeclare()
        except Exception as exc:
            log.debug("undeclare failed: %s", exc)

    def withdraw(self) -> None:
        """Withdraw the liveliness tokens, subscriptions' wake-ups, queryables and watchers,
        keeping the publishers and their caches (a stopping agent's last seconds: peers see it
        go while what it said can still be recovered). The inboxes stay until :meth:`close`."""
        for declared in reversed(list(self._declared)):
            self.undeclare(declared)

    def close(self) -> None:
        self.withdraw()
        for inbox in self._inboxes:
            inbox.close()
        self._inboxes.clear()
        self._reports.clear()
        for pub in [*self._publishers.values(), *self._reliable.values()]:
            pub.undeclare()
        self._publishers.clear()
        self._reliable.clear()
