"""Talking with the visitor: utterances out, answers in (``dialogue/say``, ``dialogue/answer``)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping

from py_trees.common import Status

from behaviours.base import FAILS, TaskBehaviour
from behaviours.port import Outbound, TimedAnswer
from guide_msgs.messages import AnswerAct, GuidanceRequest, Utterance, UtteranceAct
from svp.models import Pose2
from svp.routes.models import Route

log = logging.getLogger(__name__)

#: Builds what to say from the behaviour (its blackboard): (text, landmark, target).
Compose = Callable[[TaskBehaviour], tuple[str, str | None, Pose2 | None]]


def landmark_words(name: str) -> str:
    """A landmark's name as the robot says it (``shop_b_sign`` -> ``shop b sign``)."""
    return name.replace("_", " ").replace("-", " ")


class Say(TaskBehaviour):
    """Publish one Utterance of the current request; succeeds at once (speech is the dialogue's
    business). Fails only when there is no request to speak about. ``reads``: the keys its
    ``compose`` and ``route_of`` read."""

    READS = ("request",)
    WRITES = FAILS

    def __init__(
        self,
        name: str,
        *,
        act: UtteranceAct,
        compose: Compose,
        route_of: Callable[[TaskBehaviour], Route | None] | None = None,
        reads: Iterable[str] = (),
    ) -> None:
        super().__init__(name, reads=reads)
        self.act = act
        self.compose = compose
        self.route_of = route_of

    def update(self) -> Status:
        request: GuidanceRequest | None = self.get("request")
        if request is None:
            return self.fail("nothing to say: no request")
        text, landmark, target = self.compose(self)
        route = self.route_of(self) if self.route_of is not None else None
        utterance = Utterance(
            request_id=request.request_id,
            act=self.act,
            text=text,
            landmark=landmark,
            target=target,
            route=route,
        )
        self.ctx.port.publish(Outbound.SAY, utterance)
        self.feedback_message = f"{self.act}: {text}"
        log.info("say [%s] %s: %s", request.request_id, self.act, text)
        return Status.SUCCESS


class WaitForAnswer(TaskBehaviour):
    """Wait for the visitor's next answer to the current request. Each answer act maps to
    SUCCESS or FAILURE (``last_answer`` is the act); an act not in ``outcomes`` is ignored.
    Only answers that arrive after this behaviour started count, so a late answer to an earlier
    question is not taken for this one. RUNNING until an answer: the Timeout around it decides
    what silence means (``last_answer`` stays None)."""

    READS = ("request", "answers", "next_answer_seq")
    WRITES = ("last_answer", *FAILS)

    def __init__(
        self,
        name: str,
        *,
        outcomes: Mapping[AnswerAct, Status],
        failure_reason: str = "the visitor said {answer}",
    ) -> None:
        super().__init__(name)
        self.outcomes = dict(outcomes)
        self.failure_reason = failure_reason
        self._since_seq = 0

    def initialise(self) -> None:
        self._since_seq = int(self.get("next_answer_seq") or 0)
        self.bb.set("last_answer", None)  # until this question is answered
        self.feedback_message = "waiting for an answer"

    def update(self) -> Status:
        request: GuidanceRequest | None = self.get("request")
        if request is None:
            return self.fail("no request to wait an answer for")
        answers: tuple[TimedAnswer, ...] = self.get("answers") or ()
        for timed in answers:
            if timed.seq < self._since_seq or timed.answer.request_id != request.request_id:
                continue
            self._since_seq = timed.seq + 1
            status = self.outcomes.get(timed.answer.act)
            if status is None:
                log.info("ignored answer %r to %s", timed.answer.act, self.name)
                continue
            self.bb.set("last_answer", timed.answer.act)
            if status == Status.FAILURE:
                return self.fail(self.failure_reason.format(answer=timed.answer.act))
            self.feedback_message = f"answered {timed.answer.act}"
            return status
        return Status.RUNNING
