"""The kiosk's desk, suggestions and the agent's tree feed, alone: no sockets, no browser, a
fake clock. The desk is where "one visitor at a time" and "every request waits for its
result" are decided, so each rule is pinned here; the browser tests show them end to end."""

from __future__ import annotations

from dataclasses import dataclass, field

import py_trees
import pytest
from py_trees.common import Status

from guide_agent.kiosk.desk import BUSY_TEXT, Desk, outcome_text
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
    Said,
    SuggestIn,
    Suggestions,
)
from guide_agent.kiosk.suggest import Places
from guide_agent.task.feed import TreeFeed
from guide_msgs.messages import GuidanceRequest, TaskResult, TaskTree, Utterance, VisitorAnswer
from svp.scenario import DestinationSpec, RouteSpec


def place(name: str, title: str, *aliases: str) -> DestinationSpec:
    return DestinationSpec(
        name=name,
        title=title,
        aliases=list(aliases),
        position=(1.0, 2.0),
        routes=[RouteSpec(landmark="sign")],
    )


PLACES = Places(
    [
        place("l2", "Bookshop", "books", "bookstore"),
        place("l1", "Bakery", "bread", "pastries"),
        place("r1", "Cafe", "coffee", "coffee shop"),
        place("c2", "Shoe shop", "shoes"),
    ]
)


@dataclass(eq=False)
class FakePage:
    got: list[KioskOut] = field(default_factory=list)

    def send(self, message: KioskOut) -> None:
        self.got.append(message)

    def last(self) -> KioskOut:
        return self.got[-1]


@dataclass
class Clock:
    now: float = 100.0

    def __call__(self) -> float:
        return self.now


@dataclass
class Rig:
    desk: Desk
    requests: list[GuidanceRequest]
    answers: list[VisitorAnswer]
    clock: Clock
    ready: list[bool]


@pytest.fixture
def rig() -> Rig:
    requests: list[GuidanceRequest] = []
    answers: list[VisitorAnswer] = []
    clock = Clock()
    ready = [True]
    desk = Desk(
        places=PLACES,
        send_request=requests.append,
        send_answer=answers.append,
        ready=lambda: ready[0],
        reset_after_s=5.0,
        task_timeout_s=60.0,
        clock=clock,
    )
    return Rig(desk=desk, requests=requests, answers=answers, clock=clock, ready=ready)


def ask(text: str, destination: str | None = None) -> AskIn:
    return AskIn(type="ask", text=text, destination=destination)


def say(request_id: str, act: str, text: str = "words") -> Utterance:
    return Utterance.model_validate({"request_id": request_id, "act": act, "text": text})


# --- suggestions --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("typed", "titles"),
    [
        ("b", ["Bakery", "Bookshop"]),  # word starts, titles first
        ("book", ["Bookshop"]),
        ("cof", ["Cafe"]),  # by its alias
        ("shop", ["Cafe", "Shoe shop"]),  # a word of a title or an alias, not inside a word
        ("bokshop", ["Bookshop"]),  # a typo
        ("", []),
        ("zzz", []),
    ],
)
def test_suggestions_come_by_title_and_alias(typed: str, titles: list[str]) -> None:
    got = PLACES.suggest(typed, seq=7)
    assert got.seq == 7
    assert sorted(i.title for i in got.items) == sorted(titles)


def test_a_suggestion_names_the_alias_that_matched() -> None:
    [item] = PLACES.suggest("cof").items
    assert (item.name, item.title, item.matched) == ("r1", "Cafe", "coffee")
    [item] = PLACES.suggest("bo").items
    assert item.matched is None  # the title itself


def test_internal_names_are_not_suggested() -> None:
    assert PLACES.suggest("l").items == []


# --- asking -------------------------------------------------------------------------------------


def test_one_visitor_at_a_time(rig: Rig) -> None:
    first, second = FakePage(), FakePage()
    rig.desk.join(first)
    rig.desk.join(second)
    assert isinstance(first.last(), Hello) and not first.last().busy  # type: ignore[union-attr]
    rig.desk.ask(first, ask("books"))
    [request] = rig.requests
    assert request.destination == "l2" and request.visitor_id == "visitor"
    assert isinstance(first.last(), Asked)
    assert second.last() == Busy(busy=True, message=BUSY_TEXT)
    rig.desk.ask(second, ask("bread"))
    assert second.last() == Busy(busy=True, message=BUSY_TEXT)
    rig.desk.ask(first, ask("bread"))
    assert isinstance(first.last(), Busy) and "your request" in first.last().message  # type: ignore[union-attr]
    assert len(rig.requests) == 1
    late = FakePage()
    rig.desk.join(late)
    assert late.last().busy  # type: ignore[union-attr]
    rig.desk.heard_result(TaskResult(request_id=request.request_id, outcome="succeeded"))
    assert isinstance(first.last(), Finished)
    assert second.last() == Busy(busy=False, message="The robot is free now.")
    rig.desk.ask(second, ask("bread"))
    assert len(rig.requests) == 2


def test_a_picked_suggestion_asks_for_its_destination(rig: Rig) -> None:
    page = FakePage()
    rig.desk.ask(page, ask("Shoe shop", destination="c2"))
    assert rig.requests[0].destination == "c2"
    assert page.last() == Asked(
        request_id=rig.requests[0].request_id, destination="c2", title="Shoe shop"
    )


def test_words_matching_nothing_get_suggestions_not_a_request(rig: Rig) -> None:
    page = FakePage()
    rig.desk.ask(page, ask("zzz"))
    got = page.last()
    assert isinstance(got, Suggestions) and got.unmatched and got.items
    assert "zzz" in got.message
    rig.desk.ask(page, ask("shop"))  # several places
    got = page.last()
    assert isinstance(got, Suggestions) and "several" in got.message
    assert rig.requests == [] and rig.desk.task is None


def test_no_request_before_the_agent_is_up_or_without_words(rig: Rig) -> None:
    page = FakePage()
    rig.ready[0] = False
    rig.desk.ask(page, ask("books"))
    assert isinstance(page.last(), Notice) and "not ready" in page.last().message  # type: ignore[union-attr]
    rig.ready[0] = True
    rig.desk.ask(page, ask("   "))
    assert isinstance(page.last(), Notice)
    assert rig.requests == []


def test_without_a_scenario_the_words_go_as_typed(rig: Rig) -> None:
    requests: list[GuidanceRequest] = []
    desk = Desk(places=None, send_request=requests.append, send_answer=print, ready=lambda: True)
    page = FakePage()
    desk.suggest(page, SuggestIn(type="suggest", text="boo", seq=2))
    assert page.last() == Suggestions(seq=2, query="boo", items=[])
    desk.ask(page, ask("  the   bookshop "))
    assert requests[0].destination == "the bookshop"


# --- questions and answers ----------------------------------------------------------------------


def test_answers_fit_the_question_and_go_once(rig: Rig) -> None:
    page, other = FakePage(), FakePage()
    rig.desk.ask(page, ask("books"))
    rid = rig.requests[0].request_id
    rig.desk.answer(page, AnswerIn(type="answer", act="seen"))
    assert isinstance(page.last(), ErrorOut)  # no question yet
    rig.desk.heard_say(say("someone-else", "check_seen"))
    assert not any(isinstance(m, Said) for m in page.got)  # another request's words
    rig.desk.heard_say(say(rid, "ask_to_follow", "Please\ncome   with me."))
    assert page.last() == Said(
        request_id=rid, act="ask_to_follow", text="Please come with me.", expects="follow"
    )
    rig.desk.answer(page, AnswerIn(type="answer", act="seen"))
    assert isinstance(page.last(), ErrorOut)  # not the answer to this question
    rig.desk.answer(other, AnswerIn(type="answer", act="yes"))
    assert isinstance(other.last(), ErrorOut)  # not their question
    rig.desk.answer(page, AnswerIn(type="answer", act="yes"))
    assert rig.answers == [VisitorAnswer(request_id=rid, act="yes")]
    rig.desk.answer(page, AnswerIn(type="answer", act="yes"))
    assert len(rig.answers) == 1  # answered already
    rig.desk.heard_say(say(rid, "check_seen"))
    rig.desk.heard_say(say(rid, "point"))  # the robot moved on: the question is closed
    assert page.last().expects is None  # type: ignore[union-attr]
    rig.desk.answer(page, AnswerIn(type="answer", act="seen"))
    assert len(rig.answers) == 1


def test_words_that_come_after_their_result_still_reach_the_page_until_it_resets(
    rig: Rig,
) -> None:
    """Zenoh orders one key's samples, not two keys': the route said before the result can be
    heard after it (recovered from the publisher's cache a heartbeat later). The visitor still
    gets those words, without a question, until the page resets or the next request."""
    page = FakePage()
    rig.desk.join(page)
    rig.desk.ask(page, ask("books"))
    rid = rig.requests[0].request_id
    rig.desk.heard_result(TaskResult(request_id=rid, outcome="succeeded"))
    assert isinstance(page.last(), Finished)
    rig.desk.heard_say(say(rid, "route", "Turn left at the sign."))
    assert page.last() == Said(
        request_id=rid, act="route", text="Turn left at the sign.", expects=None
    )
    rig.desk.heard_say(say(rid, "check_seen"))  # a late question is shown, not asked
    assert page.last().expects is None  # type: ignore[union-attr]
    rig.desk.answer(page, AnswerIn(type="answer", act="seen"))
    assert isinstance(page.last(), ErrorOut) and rig.answers == []
    rig.desk.heard_say(say("someone-else", "route"))  # another request's words: not shown
    assert isinstance(page.last(), ErrorOut)
    rig.desk.ask(page, ask("cafe"))  # the next request: the last one's words stay out
    assert isinstance(page.last(), Asked)
    rig.desk.heard_say(say(rid, "farewell"))
    assert isinstance(page.last(), Asked)
    cafe = rig.requests[1].request_id
    rig.desk.heard_result(TaskResult(request_id=cafe, outcome="succeeded"))
    rig.clock.now += 4.9
    rig.desk.heard_say(say(cafe, "route"))
    assert isinstance(page.last(), Said)
    rig.clock.now += 0.2  # past the reset (reset_after_s=5): the page shows a new visitor now
    rig.desk.heard_say(say(cafe, "farewell"))
    assert page.last().act == "route"  # type: ignore[union-attr]


# --- every request waits for its result ---------------------------------------------------------


def test_a_visitor_who_leaves_still_has_the_result_waited_for(
    rig: Rig, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level("INFO", logger="guide_agent.kiosk.desk")
    page, next_visitor = FakePage(), FakePage()
    rig.desk.join(page)
    rig.desk.ask(page, ask("books"))
    rid = rig.requests[0].request_id
    rig.desk.leave(page)
    rig.desk.join(next_visitor)
    assert next_visitor.last().busy  # type: ignore[union-attr]
    rig.desk.heard_say(say(rid, "check_seen"))  # nobody to tell: no error
    rig.desk.heard_result(TaskResult(request_id=rid, outcome="failed", reason="not seen"))
    assert rig.desk.task is None and rig.desk.orphan_results == {rid: "failed"}
    assert next_visitor.last() == Busy(busy=False, message="The robot is free now.")
    assert any("had left" in r.getMessage() and rid in r.getMessage() for r in caplog.records)


def test_the_desk_gives_up_when_the_agent_goes_or_never_answers(rig: Rig) -> None:
    page = FakePage()
    rig.desk.ask(page, ask("books"))
    rig.desk.agent_down()
    got = page.last()
    assert isinstance(got, Finished) and got.outcome == "failed"
    assert got.reason == "the robot stopped" and rig.desk.task is None
    rig.desk.ask(page, ask("bread"))
    rig.clock.now += 59.0
    rig.desk.expire()
    assert rig.desk.task is not None
    rig.clock.now += 2.0
    rig.desk.expire()
    assert rig.desk.task is None
    assert page.last().reason == "the robot did not answer"  # type: ignore[union-attr]
    # a result that comes after all is ignored
    rig.desk.heard_result(TaskResult(request_id=rig.requests[1].request_id, outcome="succeeded"))
    assert rig.desk.task is None


@pytest.mark.parametrize(
    ("outcome", "reason", "text"),
    [
        ("succeeded", None, "Done: I showed you the way to Bakery. Have a nice day!"),
        (
            "failed",
            "the visitor did not follow.",
            "Sorry, I could not show you the way to Bakery: the visitor did not follow.",
        ),
        (
            "rejected",
            "busy: 8 request(s) already waiting",
            "Sorry, I cannot take this request: busy: 8 request(s) already waiting.",
        ),
        ("failed", None, "Sorry, I could not show you the way to Bakery."),
    ],
)
def test_outcome_words(outcome: str, reason: str | None, text: str) -> None:
    result = TaskResult.model_validate({"request_id": "r", "outcome": outcome, "reason": reason})
    assert outcome_text(result, "Bakery") == text


# --- the agent's tree feed ----------------------------------------------------------------------


class Flip(py_trees.behaviour.Behaviour):
    """Succeeds or runs as told."""

    def __init__(self) -> None:
        super().__init__("Flip")
        self.next = Status.RUNNING

    def update(self) -> Status:
        return self.next


def test_the_tree_feed_publishes_changes_at_most_5_hz_and_the_last_one_always() -> None:
    flip = Flip()
    root = py_trees.composites.Sequence("Root", memory=False, children=[flip])
    sent: list[TaskTree] = []
    clock = Clock(0.0)
    feed = TreeFeed(root=root, publish=sent.append, clock=clock)
    assert feed.update(None) and len(sent) == 1  # the first snapshot
    assert not feed.update(None)  # nothing changed
    root.tick_once()
    clock.now = 0.05
    assert not feed.update("r1")  # changed, too soon
    clock.now = 0.25
    assert feed.update("r1")  # published once the period is over
    assert sent[-1].request_id == "r1" and "Flip [*]" in sent[-1].tree
    flip.next = Status.SUCCESS
    root.tick_once()
    clock.now = 0.3
    assert not feed.update("r1")
    clock.now = 0.5
    assert feed.update("r1") and "Flip [✓]" in sent[-1].tree
    clock.now = 5.0
    assert not feed.update("r1") and len(sent) == 3


def test_ask_pressed_in_a_loop_is_told_to_wait_and_asks_nothing(rig: Rig) -> None:
    """Three Asks at once are a person correcting themselves; then one every 5 s. Past that a
    page is told to wait and nothing reaches the robot; another page is not held up by it."""
    from guide_agent.kiosk.limits import ASK_EVERY_S, ASK_TOO_FAST

    page, other = FakePage(), FakePage()
    rig.desk.join(page)
    rig.desk.join(other)
    for text in ("zzz", "qqq", "books"):  # two typos, then the shop
        rig.desk.ask(page, ask(text))
    assert [r.destination for r in rig.requests] == ["l2"]
    rig.desk.heard_result(TaskResult(request_id=rig.requests[0].request_id, outcome="failed"))
    rig.desk.ask(page, ask("bread"))  # a fourth at once
    assert page.last() == Notice(message=ASK_TOO_FAST) and len(rig.requests) == 1
    rig.desk.ask(other, ask("bread"))  # not this page's limit
    assert isinstance(other.last(), Asked) and len(rig.requests) == 2
    rig.desk.heard_result(TaskResult(request_id=rig.requests[1].request_id, outcome="failed"))
    rig.clock.now += ASK_EVERY_S * 0.9
    rig.desk.ask(page, ask("bread"))
    assert page.last() == Notice(message=ASK_TOO_FAST) and len(rig.requests) == 2
    rig.clock.now += ASK_EVERY_S * 0.2  # one Ask's worth of waiting
    rig.desk.ask(page, ask("bread"))
    assert isinstance(page.last(), Asked) and len(rig.requests) == 3
