"""Say and WaitForAnswer: what the robot says, and which answers count for a question."""

from __future__ import annotations

from py_trees.common import Status

from behaviours.dialogue import Say, WaitForAnswer
from guide_msgs.messages import AnswerAct
from svp.models import Pose2
from tests.behaviours.support import FakePeers, Harness, answer

SEEN: dict[AnswerAct, Status] = {"seen": Status.SUCCESS, "not_seen": Status.FAILURE}


def test_say_publishes_the_utterance_of_the_current_request(
    harness: Harness, peers: FakePeers
) -> None:
    req = harness.request("office")
    target = Pose2(x=0.6, y=3.4, yaw=1.0)
    say = Say(
        "Ask to follow",
        ctx=harness.ctx,
        act="ask_to_follow",
        compose=lambda b: ("Come with me", None, target),
    )
    assert harness.tick(say) == Status.SUCCESS
    assert harness.wait_for(lambda: bool(peers.said))
    (u,) = peers.said
    assert (u.request_id, u.act, u.text, u.target) == (
        req.request_id,
        "ask_to_follow",
        "Come with me",
        target,
    )


def test_answer_maps_to_status_and_other_requests_are_ignored(
    harness: Harness, peers: FakePeers
) -> None:
    req = harness.request()
    wait = WaitForAnswer("Seen?", ctx=harness.ctx, outcomes=SEEN, timeout_s=100.0)
    assert harness.tick(wait) == Status.RUNNING
    visitor = peers.session
    answer(visitor, harness.bus.keys, "someone-else", "seen")
    answer(visitor, harness.bus.keys, req.request_id, "not_seen")
    assert harness.run(wait) == Status.FAILURE
    assert harness.get("failure") == "the visitor said not_seen"


def test_an_answer_given_before_the_question_does_not_count(
    harness: Harness, peers: FakePeers
) -> None:
    req = harness.request()
    visitor = peers.session
    answer(visitor, harness.bus.keys, req.request_id, "seen")
    assert harness.wait_for(lambda: len(harness.bus.answers) == 1)
    wait = WaitForAnswer("Seen?", ctx=harness.ctx, outcomes=SEEN, timeout_s=100.0)
    assert harness.tick(wait) == Status.RUNNING
    answer(visitor, harness.bus.keys, req.request_id, "not_seen")
    assert harness.run(wait) == Status.FAILURE


def test_silence_times_out_with_the_chosen_status(harness: Harness, peers: FakePeers) -> None:
    harness.request()
    strict = WaitForAnswer("Seen?", ctx=harness.ctx, outcomes=SEEN, timeout_s=1.0)
    assert harness.run(strict) == Status.FAILURE
    assert harness.get("failure") == "no answer within 1 s"
    lenient = WaitForAnswer(
        "Follow?",
        ctx=harness.ctx,
        outcomes={"yes": Status.SUCCESS, "no": Status.FAILURE},
        timeout_s=1.0,
        on_timeout=Status.SUCCESS,
    )
    assert harness.run(lenient) == Status.SUCCESS
