"""A simulated dialogue: asks the robot the way, prints what it says and answers its questions."""

from __future__ import annotations

import logging
import queue
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

import zenoh

from guide_agent.net.delivery import reliable_publisher, reliable_subscriber
from guide_agent.net.transport import decode, undeclare_all
from guide_agent.places import PlaceMatch, PlaceMatcher
from guide_agent.timeline import format_result, format_utterance
from guide_msgs.keys import AGENT, DIALOGUE, Keys
from guide_msgs.messages import AnswerAct, GuidanceRequest, TaskResult, Utterance, VisitorAnswer

log = logging.getLogger(__name__)

_SEEN_ANSWERS: tuple[AnswerAct, ...] = ("seen", "not_seen")
_FOLLOW_ANSWERS: tuple[AnswerAct, ...] = ("yes", "no")


def wait_for_match(publisher: zenoh.Publisher, *, timeout_s: float, stop: threading.Event) -> bool:
    """Wait until a subscriber matches ``publisher`` (a message sent before is lost)."""
    deadline = time.monotonic() + timeout_s
    while not stop.is_set():
        # zenoh's stubs type matching_status as bool; it is a MatchingStatus object
        if getattr(publisher.matching_status, "matching", False):
            return True
        if time.monotonic() >= deadline:
            return False
        stop.wait(0.01)
    return False


def wait_for_token(
    session: zenoh.Session, key: str, *, timeout_s: float, stop: threading.Event | None = None
) -> bool:
    """Wait until a liveliness token matching ``key`` is alive.

    A process declares its token after its subscribers, and Zenoh keeps declarations in
    order, so a peer's token means its subscribers are known here too (a publisher's
    matching status alone may be met by some other process's wildcard subscriber)."""
    deadline = time.monotonic() + timeout_s
    stop = stop if stop is not None else threading.Event()
    while not stop.is_set():
        replies = session.liveliness().get(key, timeout=0.5)
        if any(reply.ok is not None for reply in replies):
            return True
        if time.monotonic() >= deadline:
            return False
        stop.wait(0.02)
    return False


def resolve_place(
    matcher: PlaceMatcher | None, text: str
) -> tuple[str | None, str | None, PlaceMatch | None]:
    """(destination to ask for, line to show, the match): the words as typed without a
    matcher; with one, the destination name they match (and a line saying so unless it is
    that name), or None and a "did you mean ...?" line."""
    if matcher is None:
        return text, None, None
    match = matcher.match(text)
    if match.destination is None:
        return None, f"dialogue: {match.reason()}", match
    if match.exact or match.best is None:
        return match.destination, None, match
    return match.destination, f"dialogue: {text!r} is {match.best.label}", match


def check_answers(answers: list[str]) -> None:
    """ValueError (one line) naming the first answer that is not seen, not_seen, yes or no."""
    bad = [a for a in answers if a not in (*_SEEN_ANSWERS, *_FOLLOW_ANSWERS)]
    if bad:
        raise ValueError(f"unknown answer {bad[0]!r}: expected seen, not_seen, yes or no")


class ScriptedDialogue:
    """Asks for each destination in turn and answers from a script.

    ``check_seen`` takes the next scripted answer if it is ``seen``/``not_seen`` (default
    ``seen``); ``ask_to_follow`` takes it if it is ``yes``/``no`` (default ``yes``).

    Scripted (a list of destinations asked in turn, a list of answers) for tests and the demo, or
    interactive from the keyboard. Requests go out one at a time: the next one only after the
    previous one's TaskResult, as a queue of visitors at a desk would.

    When it knows the scenario (``guide-agent dialogue SCENARIO``), what the visitor types is
    resolved to a destination name before it is sent (title, aliases, typos:
    guide_agent/places.py): "books" asks for the bookshop. Words that match no destination well
    enough (or several) are not sent: the dialogue says "did you mean ...?" with the closest
    destinations, and the interactive one asks again. Without a scenario the words go as typed and
    the agent resolves them (or rejects them, naming the closest destinations).
    """

    def __init__(
        self,
        *,
        session: zenoh.Session,
        keys: Keys,
        requests: list[str],
        answers: list[str],
        visitor_id: str = "visitor",
        pause_s: float = 0.2,
        agent_wait_s: float = 10.0,
        on_line: Callable[[str], None] | None = None,
        matcher: PlaceMatcher | None = None,
    ) -> None:
        """``pause_s``: wall time between one result and the next request (the next visitor
        steps up); ``agent_wait_s``: how long to wait for the agent's subscribers;
        ``on_line``: called with a readable line for every utterance and result;
        ``matcher``: the scenario's places, to resolve each of ``requests`` before it is sent
        (one that matches none is not sent: a "did you mean" line, and it is in
        ``unmatched``)."""
        check_answers(answers)
        self.session = session
        self.keys = keys
        self.requests = list(requests)
        self.visitor_id = visitor_id
        self.pause_s = pause_s
        self.agent_wait_s = agent_wait_s
        self.on_line = on_line
        self.matcher = matcher
        #: requests not sent: the words matched no destination (see ``matcher``)
        self.unmatched: list[PlaceMatch] = []
        self._answers: list[AnswerAct] = list(answers)  # type: ignore[arg-type]
        self.transcript: list[Utterance] = []
        self.results: list[TaskResult] = []
        self.sent: list[GuidanceRequest] = []
        self.error: str | None = None
        self._events: queue.SimpleQueue[Utterance | TaskResult | None] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._handles: list[Any] = []

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Subscribe, declare the liveliness token and start sending the requests."""
        if self._thread is not None:
            return
        k = self.keys
        # delivery (docs/interfaces.md): what the robot says and the results come through
        # AdvancedSubscribers, so a link that drops for a few seconds loses none of them
        self._handles.append(reliable_subscriber(self.session, k.dialogue_say, self._on_say))
        self._handles.append(reliable_subscriber(self.session, k.task_result, self._on_result))
        self._handles.append(self.session.liveliness().declare_token(k.alive(DIALOGUE)))
        self._thread = threading.Thread(target=self._work, name="dialogue", daemon=True)
        self._thread.start()

    def wait(self, timeout_s: float) -> list[TaskResult]:
        """The results so far, once every request has one or ``timeout_s`` has passed."""
        self._done.wait(timeout_s)
        with self._lock:
            return list(self.results)

    def finished(self, timeout_s: float) -> bool:
        """True once every request has its result (or the script gave up)."""
        return self._done.wait(timeout_s)

    def stop(self) -> None:
        self._stop.set()
        self._events.put(None)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        undeclare_all(self._handles)

    def __enter__(self) -> ScriptedDialogue:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    @property
    def lines(self) -> list[str]:
        """What the robot said, one readable line each."""
        with self._lock:
            return [format_utterance(u) for u in self.transcript]

    # -- Zenoh callbacks: decode and queue ---------------------------------------------------

    def _on_say(self, sample: zenoh.Sample) -> None:
        u = decode(Utterance, sample.payload.to_bytes(), key=str(sample.key_expr))
        if u is not None:
            self._events.put(u)

    def _on_result(self, sample: zenoh.Sample) -> None:
        r = decode(TaskResult, sample.payload.to_bytes(), key=str(sample.key_expr))
        if r is not None:
            self._events.put(r)

    # -- the script ---------------------------------------------------------------------------

    def _next_answer(self, allowed: tuple[AnswerAct, ...], default: AnswerAct) -> AnswerAct:
        if self._answers and self._answers[0] in allowed:
            return self._answers.pop(0)
        return default

    def _work(self) -> None:
        k = self.keys
        # AdvancedPublishers: the agent's subscribers fetch what they missed from their cache,
        # so a request put before the route exists (or while the link is down) still arrives
        pub_request = reliable_publisher(self.session, k.dialogue_request)
        pub_answer = reliable_publisher(self.session, k.dialogue_answer)
        try:
            if not wait_for_token(
                self.session, k.alive(AGENT), timeout_s=self.agent_wait_s, stop=self._stop
            ):
                if not self._stop.is_set():
                    self.error = f"no agent listening on {k.dialogue_request}"
                    log.warning("%s after %.1f s", self.error, self.agent_wait_s)
                return
            for words in self.requests:
                if self._stop.is_set():
                    return
                destination, line, match = resolve_place(self.matcher, words)
                if line is not None:
                    self._emit(line)
                if destination is None:
                    assert match is not None
                    with self._lock:
                        self.unmatched.append(match)
                    continue
                i = len(self.sent)
                if i > 0 and self.pause_s > 0.0:
                    self._stop.wait(self.pause_s)
                request = GuidanceRequest(
                    request_id=f"{self.visitor_id}-{i + 1}-{uuid.uuid4().hex[:8]}",
                    visitor_id=self.visitor_id,
                    destination=destination,
                )
                with self._lock:
                    self.sent.append(request)
                log.info("asking the way to %s (%s)", destination, request.request_id)
                pub_request.put(request.to_bytes())
                if not self._serve(request, pub_answer):
                    return
            self._linger()
        finally:
            self._done.set()
            pub_request.undeclare()
            pub_answer.undeclare()

    def _mine(self, request_id: str) -> bool:
        """Whether this dialogue sent ``request_id`` (history brings other visitors' too)."""
        with self._lock:
            return any(r.request_id == request_id for r in self.sent)

    def _serve(self, request: GuidanceRequest, pub_answer: Any) -> bool:
        """Answer the robot until this request's result comes; False when stopped."""
        while True:
            event = self._events.get()
            if event is None:
                return False
            if not self._mine(event.request_id):
                continue  # another visitor's (or an earlier robot's) words, from history
            if isinstance(event, TaskResult):
                self._emit(format_result(event))
                if event.request_id == request.request_id:
                    with self._lock:
                        self.results.append(event)
                    return True
                continue
            with self._lock:
                self.transcript.append(event)
            self._emit(format_utterance(event))
            if event.request_id != request.request_id:
                continue
            answer: AnswerAct | None = None
            if event.act == "check_seen":
                answer = self._next_answer(_SEEN_ANSWERS, "seen")
            elif event.act == "ask_to_follow":
                answer = self._next_answer(_FOLLOW_ANSWERS, "yes")
            if answer is not None:
                log.info("visitor answers %s", answer)
                pub_answer.put(VisitorAnswer(request_id=request.request_id, act=answer).to_bytes())

    def _linger(self, wait_s: float = 0.2) -> None:
        """Keep what the robot still says after the last result (other keys, other order)."""
        deadline = time.monotonic() + wait_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                event = self._events.get(timeout=left)
            except queue.Empty:
                return
            if isinstance(event, Utterance) and self._mine(event.request_id):
                with self._lock:
                    self.transcript.append(event)
                self._emit(format_utterance(event))
            elif event is None:
                return

    def _emit(self, line: str) -> None:
        if self.on_line is not None:
            self.on_line(line)
