"""The kiosk's visitor desk: one visitor's task at a time, server-side, and every request's
result waited for.
"""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from guide_agent.kiosk.limits import ASK_TOO_FAST, TokenBucket, ask_bucket
from guide_agent.kiosk.models import (
    AnswerIn,
    Asked,
    AskIn,
    Busy,
    ErrorOut,
    Finished,
    Hello,
    KioskOut,
    Notice,
    PhaseNow,
    Question,
    RouteLinks,
    Said,
    SuggestIn,
    Suggestions,
)
from guide_agent.kiosk.routemap import RouteSheets
from guide_agent.kiosk.suggest import Places
from guide_msgs.messages import (
    GuidanceRequest,
    Phase,
    TaskResult,
    TaskStatus,
    Utterance,
    VisitorAnswer,
)
from svp.routes.words import default_wording

log = logging.getLogger(__name__)

#: Wall seconds a page shows the outcome before it resets for the next visitor.
RESET_AFTER_S = 8.0
#: Wall seconds without a result after which the desk gives up on a request (and logs it).
TASK_TIMEOUT_S = 900.0

#: The answers each question takes.
ANSWERS: dict[Question, tuple[str, ...]] = {"follow": ("yes", "no"), "seen": ("seen", "not_seen")}
#: What the robot is doing, in a visitor's words.
PHASE_WORDS: dict[Phase, str] = {
    "idle": "Waiting for a visitor",
    "received": "Listening",
    "planning": "Working out the best place to show you",
    "guiding": "Walking with you",
    "pointing": "Pointing",
    "checking": "Waiting for your answer",
    "route": "Giving you directions",
    "farewell": "Saying goodbye",
    "returning": "Going back to the desk",
    "done": "Finished",
}

BUSY_TEXT = "The robot is busy with another visitor. Please wait a moment."
FREE_TEXT = "The robot is free now."
NOT_READY_TEXT = "The robot is not ready yet. Please try again in a moment."


class Page(Protocol):
    """A visitor's open page: messages to it are queued, never awaited."""

    def send(self, message: KioskOut) -> None: ...


def outcome_text(result: TaskResult, title: str) -> str:
    """The outcome as the page shows it (one or two sentences)."""
    reason = " ".join((result.reason or "").split()).rstrip(".")
    if result.outcome == "succeeded":
        return f"Done: I showed you the way to {title}. Have a nice day!"
    if result.outcome == "rejected":
        return f"Sorry, I cannot take this request{': ' + reason if reason else ''}."
    return f"Sorry, I could not show you the way to {title}{': ' + reason if reason else ''}."


@dataclass
class Task:
    """The request in service at the desk and who asked it (None: the page was closed)."""

    request: GuidanceRequest
    title: str
    owner: Page | None
    asked_at_s: float
    question: Question | None = None


class Desk:
    """The visitor side of the kiosk. ``places`` None: the words go out as
    typed and the agent resolves them (no suggestions).

    The pages are views; the desk holds the truth. A page that asks while another visitor's task
    runs is told the robot is busy (whatever tab or device it is). A request goes out only when
    the agent is up (it holds its liveliness token) and the words name a destination; otherwise
    the page gets a notice or the closest destinations. Once a request is out the desk keeps it
    until its TaskResult comes, whether or not its page is still open: a visitor who walks away
    (closes the page) leaves a task that goes on and ends, and its result is logged. The desk
    only gives up on a request when the agent goes away or after ``task_timeout_s`` without a
    result (then it logs an error and frees itself).

    Everything here runs on the server's event loop (the Zenoh side hands messages over with
    ``call_soon_threadsafe``): no locks.
    """

    def __init__(
        self,
        *,
        places: Places | None,
        send_request: Callable[[GuidanceRequest], None],
        send_answer: Callable[[VisitorAnswer], None],
        ready: Callable[[], bool],
        visitor_id: str = "visitor",
        reset_after_s: float = RESET_AFTER_S,
        task_timeout_s: float = TASK_TIMEOUT_S,
        clock: Callable[[], float] = time.monotonic,
        sheets: RouteSheets | None = None,
        route_links: Callable[[str], RouteLinks] | None = None,
    ) -> None:
        self.places = places
        self.send_request = send_request
        self.send_answer = send_answer
        self.ready = ready
        self.visitor_id = visitor_id
        self.reset_after_s = reset_after_s
        self.task_timeout_s = task_timeout_s
        self.clock = clock
        #: the routes told, for the map and the phone page (``route_links`` says where)
        self.sheets = sheets if sheets is not None else RouteSheets()
        self.route_links = route_links
        self.pages: set[Page] = set()
        self._asks: dict[Page, TokenBucket] = {}  # each page's Asks, as fast as a person
        self.task: Task | None = None
        #: the task that ended last and when, whose late words still reach its page (below)
        self._ended: tuple[Task, float] | None = None
        #: results of requests whose page had been closed (request_id -> outcome), bounded
        self.orphan_results: dict[str, str] = {}
        self._asked = 0

    # --- pages ------------------------------------------------------------------------------

    def join(self, page: Page) -> None:
        self.pages.add(page)
        self._asks[page] = ask_bucket(self.clock)
        page.send(
            Hello(
                ready=self.ready(),
                busy=self.task is not None,
                reset_after_s=self.reset_after_s,
                places=self.places is not None,
            )
        )

    def leave(self, page: Page) -> None:
        self.pages.discard(page)
        self._asks.pop(page, None)
        if self.task is not None and self.task.owner is page:
            self.task.owner = None
            log.info(
                "the visitor left during %s: the task goes on; waiting for its result",
                self.task.request.request_id,
            )

    # --- what a page sends ------------------------------------------------------------------

    def suggest(self, page: Page, msg: SuggestIn) -> None:
        if self.places is None:
            page.send(Suggestions(seq=msg.seq, query=msg.text, items=[]))
        else:
            page.send(self.places.suggest(msg.text, seq=msg.seq))

    def ask(self, page: Page, msg: AskIn) -> None:
        bucket = self._asks.setdefault(page, ask_bucket(self.clock))
        if not bucket.take():  # Ask pressed in a loop: told so, nothing else is done
            page.send(Notice(message=ASK_TOO_FAST))
            return
        if self.task is not None:
            mine = self.task.owner is page
            page.send(
                Busy(
                    busy=True,
                    message="The robot is still busy with your request." if mine else BUSY_TEXT,
                )
            )
            return
        text = " ".join(msg.text.split())
        if not text and msg.destination is None:
            page.send(Notice(message="Type where you would like to go, then press Ask."))
            return
        if self.places is None:
            destination, title = text or str(msg.destination), text or str(msg.destination)
        else:
            found, suggestions = self.places.resolve(text, msg.destination)
            if found is None:
                assert suggestions is not None
                page.send(suggestions)
                return
            destination, title = found, self.places.title(found)
        if not self.ready():
            page.send(Notice(message=NOT_READY_TEXT))
            return
        self._asked += 1
        request = GuidanceRequest(
            request_id=f"kiosk-{self._asked}-{uuid.uuid4().hex[:8]}",
            visitor_id=self.visitor_id,
            destination=destination,
        )
        self.task = Task(request=request, title=title, owner=page, asked_at_s=self.clock())
        self._ended = None
        log.info("visitor asks the way to %s (%s)", destination, request.request_id)
        self.send_request(request)
        page.send(Asked(request_id=request.request_id, destination=destination, title=title))
        self._tell_others(page, Busy(busy=True, message=BUSY_TEXT))

    def answer(self, page: Page, msg: AnswerIn) -> None:
        task = self.task
        if task is None or task.owner is not page:
            page.send(ErrorOut(message="there is no question of yours to answer"))
            return
        if task.question is None or msg.act not in ANSWERS[task.question]:
            page.send(ErrorOut(message=f"the robot is not waiting for '{msg.act}' now"))
            return
        task.question = None
        log.info("visitor answers %s (%s)", msg.act, task.request.request_id)
        self.send_answer(VisitorAnswer(request_id=task.request.request_id, act=msg.act))

    # --- what the agent says ------------------------------------------------------------------

    def _mine(self, request_id: str) -> Task | None:
        task = self.task
        return task if task is not None and task.request.request_id == request_id else None

    def _ended_late(self, request_id: str) -> Task | None:
        """The task that just ended, if ``request_id`` is its own and its page has not reset.

        Zenoh keeps the order of one key's samples, not across keys: a result can overtake the
        words said before it (a sample recovered from the publisher's cache after a miss comes
        a heartbeat later), and the route must still reach the visitor who is reading it."""
        if self._ended is None:
            return None
        task, at_s = self._ended
        if task.request.request_id != request_id or self.clock() - at_s > self.reset_after_s:
            return None
        return task

    def heard_say(self, u: Utterance) -> None:
        task = self._mine(u.request_id)
        late = task is None
        if task is None:
            task = self._ended_late(u.request_id)
        if task is None:
            log.debug("robot's %s for %s: not the task in service", u.act, u.request_id)
            return
        expects: Question | None = (
            "follow" if u.act == "ask_to_follow" else "seen" if u.act == "check_seen" else None
        )
        if late:  # its result came first: the words are shown, a question is not asked any more
            log.info("robot's %s for %s came after its result", u.act, u.request_id)
            expects = None
        task.question = expects  # a new utterance closes an unanswered question
        sheet = self.sheets.heard(u, title=default_wording().named(task.title))
        links = None
        if sheet is not None and self.route_links is not None:
            links = self.route_links(u.request_id)
        if task.owner is not None:
            text = " ".join(u.text.split())
            task.owner.send(
                Said(request_id=u.request_id, act=u.act, text=text, expects=expects, route=links)
            )

    def heard_status(self, s: TaskStatus) -> None:
        task = self._mine(s.request_id) if s.request_id else None
        if task is not None and task.owner is not None:
            task.owner.send(
                PhaseNow(request_id=s.request_id or "", phase=s.phase, text=PHASE_WORDS[s.phase])
            )

    def heard_result(self, r: TaskResult) -> None:
        task = self._mine(r.request_id)
        if task is None:
            return
        self._finish(task, r)

    def agent_down(self) -> None:
        """The agent's token went away: it will not answer the request in service."""
        if self.task is not None:
            log.error("the agent went away during %s", self.task.request.request_id)
            self._give_up(self.task, "the robot stopped")

    def expire(self) -> None:
        """Called now and then: give up on a request that waited ``task_timeout_s``."""
        task = self.task
        if task is not None and self.clock() - task.asked_at_s > self.task_timeout_s:
            log.error(
                "no result for %s after %.0f s: giving up on it",
                task.request.request_id,
                self.task_timeout_s,
            )
            self._give_up(task, "the robot did not answer")

    # --- helpers ------------------------------------------------------------------------------

    def _give_up(self, task: Task, reason: str) -> None:
        self._finish(
            task, TaskResult(request_id=task.request.request_id, outcome="failed", reason=reason)
        )

    def _finish(self, task: Task, r: TaskResult) -> None:
        self.task = None
        self._ended = (task, self.clock())
        text = outcome_text(r, task.title)
        if task.owner is not None:
            log.info("result for %s: %s", r.request_id, r.outcome)
            task.owner.send(
                Finished(
                    request_id=r.request_id,
                    outcome=r.outcome,
                    reason=r.reason,
                    text=text,
                    reset_after_s=self.reset_after_s,
                )
            )
        else:
            log.info(
                "result for %s (its visitor had left): %s%s",
                r.request_id,
                r.outcome,
                f" ({r.reason})" if r.reason else "",
            )
            self.orphan_results[r.request_id] = r.outcome
            while len(self.orphan_results) > 100:
                self.orphan_results.pop(next(iter(self.orphan_results)))
        self._tell_others(task.owner, Busy(busy=False, message=FREE_TEXT))

    def _tell_others(self, page: Page | None, message: KioskOut) -> None:
        for other in list(self.pages):
            if other is not page:
                other.send(message)
