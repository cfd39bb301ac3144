"""A visitor's words for a place, through the whole task: the scripted dialogue resolves them
with the scenario before it asks, and the agent serves a request whose words match a
destination (or rejects it, naming the closest ones). Agent, simulated world and dialogue in
this process, each on its own Zenoh session on loopback, at time scale 20, in the test hall
(tests/guide_agent/scenes.py) with its destinations renamed and given titles and aliases."""

from __future__ import annotations

import logging
from collections.abc import Callable

import pytest

from guide_agent.dialogue.scripted import ScriptedDialogue
from guide_agent.places import PlaceMatcher
from guide_agent.sim.config import WorldConfig
from guide_agent.task.config import AgentConfig
from svp.models import PlannerParams
from tests.guide_agent.conftest import (
    TEST_RESOLUTION_M,
    TEST_TIME_SCALE,
    Shops,
    TaskSystem,
)


@pytest.fixture
def in_shops(task_system: Callable[..., TaskSystem], shops: Shops) -> Callable[[], TaskSystem]:
    def make() -> TaskSystem:
        return task_system(
            scenario=shops.scenario,
            navgrid=shops.navgrid,
            planner=shops.planner,
            world=WorldConfig(time_scale=TEST_TIME_SCALE, resolution_m=TEST_RESOLUTION_M),
            agent=AgentConfig(
                time_scale=TEST_TIME_SCALE, params=PlannerParams(resolution_m=TEST_RESOLUTION_M)
            ),
        )

    return make


def results_for(system: TaskSystem, request_id: str) -> list[dict[str, object]]:
    return [r for r in system.recorder.on("task/result") if r["request_id"] == request_id]


def test_dialogue_asking_books_gets_the_bookshops_result(
    in_shops: Callable[[], TaskSystem], shops: Shops
) -> None:
    system = in_shops()
    lines: list[str] = []
    dialogue = ScriptedDialogue(
        session=system.net.session(),
        keys=system.keys,
        requests=["books", "zzz"],
        answers=[],
        visitor_id=system.world.config.visitor_id,
        on_line=lines.append,
        matcher=PlaceMatcher.from_scenario(shops.scenario),
    )
    system.dialogues.append(dialogue)
    dialogue.start()
    assert dialogue.finished(30.0), "the dialogue never finished"
    dialogue.stop()
    # "books" went out as the destination's name; "zzz" never went out
    assert [r.destination for r in dialogue.sent] == ["bookshop"]
    [result] = dialogue.results
    assert result.request_id == dialogue.sent[0].request_id
    assert result.outcome == "succeeded", result.reason
    assert result.landmark == "west_sign"  # the bookshop's own sign
    route = next(u for u in dialogue.transcript if u.act == "route")
    assert route.text == shops.scenario.route_text("bookshop", "west_sign")
    assert "dialogue: 'books' is Bookshop" in lines
    [unmatched] = dialogue.unmatched
    assert unmatched.query == "zzz" and unmatched.destination is None
    [hint] = [line for line in lines if "did you mean" in line]
    assert hint.startswith("dialogue: unknown destination 'zzz'; did you mean: ")
    assert all(c.label in hint for c in unmatched.candidates)
    assert all(c.name in hint.lower() for c in unmatched.candidates)


def test_agent_serves_a_typo_as_the_destination_it_matches(
    in_shops: Callable[[], TaskSystem], shops: Shops, caplog: pytest.LogCaptureFixture
) -> None:
    system = in_shops()
    with caplog.at_level(logging.INFO, logger="guide_agent.task.intake"):
        [result] = system.ask(["bokshop"])  # sent as typed: the dialogue knows no scenario
    assert result.outcome == "succeeded", result.reason
    assert result.landmark == "west_sign"
    assert any(
        "'bokshop' taken as destination bookshop" in r.getMessage() for r in caplog.records
    ), [r.getMessage() for r in caplog.records]
    assert system.recorder.wait_for(lambda _: len(results_for(system, result.request_id)) >= 1)
    [plan] = [p for p in system.recorder.on("task/plan") if p["request_id"] == result.request_id]
    goal = shops.scenario.destination("bookshop").position
    assert (plan["request"]["destination"]["x"], plan["request"]["destination"]["y"]) == goal


def test_agent_rejects_words_that_match_nothing_naming_the_closest(
    in_shops: Callable[[], TaskSystem], shops: Shops
) -> None:
    system = in_shops()
    rejected, served = system.ask(["zzz", "bread"])
    assert rejected.outcome == "rejected"
    reason = rejected.reason or ""
    assert reason.startswith("unknown destination 'zzz'; did you mean: "), reason
    offered = reason.split("did you mean: ", 1)[1].lower()
    named = [d.name for d in shops.scenario.spec.destinations if d.name in offered]
    assert len(named) >= 2, reason  # real destinations, by name
    apologies = [
        u for u in system.recorder.on("dialogue/say") if u["request_id"] == rejected.request_id
    ]
    assert [u["act"] for u in apologies] == ["apologize"]
    assert apologies[0]["text"] == f"Sorry: {reason}"  # ends with its own "?"
    assert served.outcome == "succeeded", served.reason  # "bread" is the bakery
    # exactly one result each
    assert system.recorder.wait_for(lambda _: len(results_for(system, served.request_id)) >= 1)
    assert len(results_for(system, rejected.request_id)) == 1
    assert len(results_for(system, served.request_id)) == 1


def test_agent_rejects_words_that_could_be_several(
    in_shops: Callable[[], TaskSystem],
) -> None:
    system = in_shops()
    [rejected] = system.ask(["bookshop or bakery"])
    assert rejected.outcome == "rejected"
    reason = rejected.reason or ""
    assert reason.startswith("'bookshop or bakery' could be several destinations; did you mean:")
    offered = reason.split("did you mean: ", 1)[1].lower()
    assert offered.startswith(("bookshop, bakery", "bakery, bookshop")), reason
