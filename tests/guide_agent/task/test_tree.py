"""The task tree as data: who reads and writes which blackboard key, that it builds and prints
with no middleware, and that the guiding decision is locked when the plan arrives.

Run on the in-memory port (no sockets): the scripted peers of the behaviour tests play
navigation, gestures and perception."""

from __future__ import annotations

import math
from collections import defaultdict

import py_trees
from py_trees.common import Status

from behaviours.base import TASK_KEYS, WORLD_KEYS, TaskBehaviour
from behaviours.perception import WorldToBlackboard
from behaviours.planning import PlanPlacement
from behaviours.task import Check, DecideGuiding, TakeRequest
from guide_agent.task.config import AgentConfig
from guide_agent.task.intake import RequestQueue
from guide_agent.task.tree import TreeBuilder, build_tree, render
from svp.models import PlanResult
from tests.behaviours.support import FakePeers, Harness


def _access(harness: Harness) -> tuple[py_trees.behaviour.Behaviour, dict[str, set[str]]]:
    """The whole tree set up on the harness's context, and key -> names of its writers."""
    root = harness.setup(build_tree(config=AgentConfig(), queue=RequestQueue(2)))
    writers: dict[str, set[str]] = defaultdict(set)
    for node in root.iterate():
        client = getattr(node, "bb", None)
        if client is None:
            continue
        for key in client.write:
            writers[key.rsplit("/", 1)[-1]].add(type(node).__name__)
    return root, writers


def test_the_tree_builds_and_prints_without_any_middleware() -> None:
    text = render(build_tree(config=AgentConfig(), queue=RequestQueue(2)))
    assert "Plan placement (SVP)" in text and "Guide or reposition?" in text
    assert "World to blackboard" in text.splitlines()[1]  # the first branch, before the task


def test_each_key_has_the_writers_the_design_says(harness: Harness) -> None:
    _, writers = _access(harness)
    # TakeRequest clears the task's keys for the next request; otherwise one writer each
    assert writers["plan"] == {"TakeRequest", "PlanPlacement"}
    assert writers["guiding"] == {"TakeRequest", "DecideGuiding"}
    assert writers["request"] == {"TakeRequest"}
    assert writers["seen"] == {"TakeRequest", "RecordSeen"}
    for key in WORLD_KEYS:
        assert writers[key] == {"WorldToBlackboard"}, key
    # nothing but TakeRequest may write every task key (before: every behaviour could)
    wide = {n for n in writers["plan"] if all(n in writers[k] for k in TASK_KEYS)}
    assert wide == {"TakeRequest"}


def test_conditions_and_speech_write_nothing_but_a_failure(harness: Harness) -> None:
    root, _ = _access(harness)
    for node in root.iterate():
        if isinstance(node, Check):
            assert not node.bb.write, f"{node.name} writes {node.bb.write}"
    says = [n for n in root.iterate() if type(n).__name__ == "Say"]
    assert says and all(
        {k.rsplit("/", 1)[-1] for k in n.bb.write} <= {"failure", "retryable"} for n in says
    )


def test_every_key_read_is_written_by_someone(harness: Harness) -> None:
    root, writers = _access(harness)
    read_by: dict[str, set[str]] = defaultdict(set)
    for node in root.iterate():
        if isinstance(node, TaskBehaviour):
            for key in node.reads:
                read_by[key].add(node.name)
    unwritten = {k: sorted(v) for k, v in read_by.items() if not writers.get(k)}
    assert unwritten == {}
    assert any(isinstance(n, WorldToBlackboard) for n in root.iterate())
    assert sum(isinstance(n, TakeRequest) for n in root.iterate()) == 1


def test_a_guiding_move_that_aborts_after_the_visitor_arrived_is_not_retried_as_a_reposition(
    harness: Harness, peers: FakePeers
) -> None:
    """The visitor walks to their placement while the robot's move aborts. The plan said
    guide: the step fails with navigation's reason, it is not retried silently as a plain
    reposition because live perception now puts the visitor at their placement."""
    config = AgentConfig(time_scale=20.0)
    subtree = harness.setup(
        TreeBuilder(config=config, queue=RequestQueue(1)).plan_and_guide("Plan and guide")
    )
    harness.request("office")
    assert harness.wait_for(lambda: harness.get("visitor") is not None)
    peers.nav_mode, peers.nav_delay_s = "abort", 0.4
    harness.run(subtree, until=lambda: bool(peers.goals))
    plan: PlanResult = harness.get("plan")
    assert plan.guiding and plan.visitor is not None  # the scene: the visitor must step round
    start_xy = harness.get("visitor")
    away_m = math.hypot(start_xy.x - plan.visitor.x, start_xy.y - plan.visitor.y)
    assert away_m >= config.ask_to_move_m and harness.get("guiding") is True
    peers.visitor_xy = (plan.visitor.x, plan.visitor.y)  # the visitor arrives at once
    assert harness.run(subtree) == Status.FAILURE
    assert harness.get("failure").startswith("navigation aborted")
    assert len(peers.goals) == 1, "the aborted guiding move was retried as a reposition"
    assert harness.get("guiding") is True


def test_decide_guiding_keeps_a_visitor_already_in_place_where_they_are(
    harness: Harness, peers: FakePeers
) -> None:
    decide = DecideGuiding("Guide or reposition?", ask_to_move_m=0.5)
    harness.request("office")
    assert harness.wait_for(lambda: harness.get("visitor") is not None)
    here = harness.get("visitor")
    near = PlanResult.model_validate(
        {
            "status": "ok",
            "guide": {"x": here.x - 1.0, "y": here.y},
            "visitor": {"x": here.x + 0.3, "y": here.y},  # 0.3 m: no need to ask
            "landmark": "office_sign",
            "guiding": True,
        }
    )
    harness.set("plan", near)
    assert harness.tick(decide) == Status.SUCCESS
    assert harness.get("guiding") is False
    far = near.model_copy(update={"visitor": near.visitor.model_copy(update={"x": here.x + 0.6})})  # type: ignore[union-attr]
    harness.set("plan", far)
    assert harness.tick(decide) == Status.SUCCESS
    assert harness.get("guiding") is True
    assert isinstance(PlanPlacement("p"), TaskBehaviour)
