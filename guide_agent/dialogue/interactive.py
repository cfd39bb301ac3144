"""The dialogue typed at the keyboard (``guide-agent dialogue --interactive``): destinations and
answers read line by line, what the robot says printed as it comes."""

from __future__ import annotations

import logging
import sys
import threading
import uuid
from typing import Any

import zenoh

from guide_agent.dialogue.scripted import resolve_place, wait_for_token
from guide_agent.net.delivery import reliable_publisher, reliable_subscriber
from guide_agent.net.transport import decode
from guide_agent.places import PlaceMatcher
from guide_agent.timeline import format_result, format_utterance
from guide_msgs.keys import AGENT, DIALOGUE, Keys
from guide_msgs.messages import AnswerAct, GuidanceRequest, TaskResult, Utterance, VisitorAnswer

log = logging.getLogger(__name__)


_PROMPT = "where to? (a destination, or quit)"

_KEYBOARD_ANSWERS: dict[str, AnswerAct] = {
    "y": "yes",
    "yes": "yes",
    "n": "no",
    "no": "no",
    "s": "seen",
    "seen": "seen",
    "ns": "not_seen",
    "not_seen": "not_seen",
    "not seen": "not_seen",
}


def run_interactive(
    *,
    session: zenoh.Session,
    keys: Keys,
    visitor_id: str,
    agent_wait_s: float = 10.0,
    matcher: PlaceMatcher | None = None,
) -> int:
    """Type a destination to ask the way; answer the robot's questions with y/n. With a
    ``matcher`` the words are resolved first; words matching no destination are not sent: the
    closest destinations are offered ("did you mean ...?") and the visitor asked again."""
    pending: dict[str, Utterance] = {}
    mine: set[str] = set()  # history brings other visitors' words too
    lock = threading.Lock()
    out_lock = threading.Lock()  # callbacks run on several Zenoh threads

    def emit(*lines: str) -> None:
        with out_lock:
            for line in lines:
                print(line, flush=True)

    def on_say(sample: zenoh.Sample) -> None:
        u = decode(Utterance, sample.payload.to_bytes(), key=str(sample.key_expr))
        with lock:
            if u is None or u.request_id not in mine:
                return
        if u.act in ("check_seen", "ask_to_follow"):
            with lock:
                pending["question"] = u
            hint = "seen? [y/n]" if u.act == "check_seen" else "follow? [y/n]"
            emit(format_utterance(u), hint)
        else:
            emit(format_utterance(u))

    def on_result(sample: zenoh.Sample) -> None:
        r = decode(TaskResult, sample.payload.to_bytes(), key=str(sample.key_expr))
        with lock:
            if r is None or r.request_id not in mine:
                return
            pending.clear()
        emit(format_result(r), _PROMPT)

    handles: list[Any] = [
        reliable_subscriber(session, keys.dialogue_say, on_say),
        reliable_subscriber(session, keys.task_result, on_result),
        session.liveliness().declare_token(keys.alive(DIALOGUE)),
    ]
    pub_request = reliable_publisher(session, keys.dialogue_request)
    pub_answer = reliable_publisher(session, keys.dialogue_answer)
    if not wait_for_token(session, keys.alive(AGENT), timeout_s=agent_wait_s):
        print(f"dialogue: no agent on {keys.prefix} yet; asking anyway", file=sys.stderr)
    emit(_PROMPT)
    n = 0
    try:
        for raw in sys.stdin:
            line = raw.strip()
            if not line:
                continue
            if line in ("quit", "exit", "q"):
                break
            with lock:
                question = pending.pop("question", None)
            if question is not None:
                act = _KEYBOARD_ANSWERS.get(line.lower())
                if question.act == "check_seen" and act in ("yes", "no"):
                    act = "seen" if act == "yes" else "not_seen"
                if act is None:
                    emit("answer y or n")
                    with lock:
                        pending["question"] = question
                    continue
                pub_answer.put(VisitorAnswer(request_id=question.request_id, act=act).to_bytes())
                continue
            destination, note, _ = resolve_place(matcher, line)
            if note is not None:
                emit(note)
            if destination is None:
                emit(_PROMPT)
                continue
            n += 1
            request = GuidanceRequest(
                request_id=f"{visitor_id}-{n}-{uuid.uuid4().hex[:8]}",
                visitor_id=visitor_id,
                destination=destination,
            )
            with lock:
                mine.add(request.request_id)
            pub_request.put(request.to_bytes())
    finally:
        pub_request.undeclare()
        pub_answer.undeclare()
        for handle in reversed(handles):
            handle.undeclare()
    return 0
