"""The task's decorators. WorldTimeout: the task's clock, world seconds, the child stopped, the
reason kept; Replan: only retryable failures re-run the child, a bounded number of times.

A manual clock is the oracle: the deadline is plain arithmetic on it (duration / time scale)."""

from __future__ import annotations

import uuid
from concurrent.futures import ThreadPoolExecutor

import py_trees
import pytest
from py_trees.common import Status

from behaviours.base import TaskBehaviour, TaskContext
from behaviours.decorators import WorldTimeout
from behaviours.port import InMemoryPort
from tests.behaviours.support import Desk


class ManualClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


class Forever(TaskBehaviour):
    """RUNNING until told otherwise; remembers how it was terminated."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.result = Status.RUNNING
        self.terminations: list[Status] = []

    def update(self) -> Status:
        return self.result

    def terminate(self, new_status: Status) -> None:
        self.terminations.append(new_status)


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock()


@pytest.fixture
def ctx(clock: ManualClock, desk: Desk) -> TaskContext:
    return TaskContext(
        port=InMemoryPort(clock=clock),
        scenario=desk.scenario,
        planner=desk.planner,
        executor=ThreadPoolExecutor(max_workers=1),
        namespace=f"/timeout_{uuid.uuid4().hex[:8]}",  # the storage is global
        report=lambda _r: None,
        time_scale=4.0,
    )


def _failure(ctx: TaskContext) -> object:
    bb = py_trees.blackboard.Client(name="reader", namespace=ctx.namespace)
    bb.register_key(key="failure", access=py_trees.common.Access.READ)
    return bb.get("failure") if bb.exists("failure") else None


def test_world_seconds_are_divided_by_the_time_scale(clock: ManualClock, ctx: TaskContext) -> None:
    child = Forever("Wait")
    bounded = WorldTimeout("Within 2 s", child=child, duration_s=2.0, reason="too slow")
    py_trees.trees.setup(bounded, ctx=ctx)
    bounded.tick_once()
    clock.now_s += 0.49  # 2 s of world time at x4 is 0.5 s
    bounded.tick_once()
    assert bounded.status == Status.RUNNING
    clock.now_s += 0.02
    bounded.tick_once()
    assert bounded.status == Status.FAILURE
    assert _failure(ctx) == "too slow"
    # the child was stopped while running, so it could cancel what it had started
    assert child.terminations[-1] == Status.INVALID and child.status == Status.INVALID


def test_compute_time_is_not_scaled(clock: ManualClock, ctx: TaskContext) -> None:
    child = Forever("Plan")
    bounded = WorldTimeout(
        "Within 2 s", child=child, duration_s=2.0, reason="slow", world_time=False
    )
    py_trees.trees.setup(bounded, ctx=ctx)
    bounded.tick_once()
    clock.now_s += 1.9
    bounded.tick_once()
    assert bounded.status == Status.RUNNING
    clock.now_s += 0.2
    bounded.tick_once()
    assert bounded.status == Status.FAILURE


def test_a_child_that_finishes_in_time_decides(clock: ManualClock, ctx: TaskContext) -> None:
    child = Forever("Answer")
    bounded = WorldTimeout("Within 2 s", child=child, duration_s=2.0, reason="silence")
    py_trees.trees.setup(bounded, ctx=ctx)
    bounded.tick_once()
    child.result = Status.FAILURE
    clock.now_s += 0.1
    bounded.tick_once()
    assert bounded.status == Status.FAILURE and not bounded.timed_out
    assert _failure(ctx) is None  # the child's own reason (none here), not the timeout's


def test_silence_may_let_the_task_go_on(clock: ManualClock, ctx: TaskContext) -> None:
    child = Forever("Will you follow?")
    bounded = WorldTimeout(
        "Within 2 s",
        child=child,
        duration_s=2.0,
        reason="no answer: going on",
        on_timeout=Status.SUCCESS,
    )
    py_trees.trees.setup(bounded, ctx=ctx)
    bounded.tick_once()
    clock.now_s += 1.0
    bounded.tick_once()
    assert bounded.status == Status.SUCCESS and bounded.timed_out
    assert bounded.feedback_message == "no answer: going on"
    assert _failure(ctx) is None


def test_restarting_restarts_the_clock(clock: ManualClock, ctx: TaskContext) -> None:
    child = Forever("Wait")
    bounded = WorldTimeout("Within 2 s", child=child, duration_s=2.0, reason="slow")
    py_trees.trees.setup(bounded, ctx=ctx)
    bounded.tick_once()
    clock.now_s += 0.4
    child.result = Status.SUCCESS
    bounded.tick_once()
    assert bounded.status == Status.SUCCESS
    child.result = Status.RUNNING
    bounded.tick_once()  # a second run starts a fresh deadline, not the old one
    clock.now_s += 0.4
    bounded.tick_once()
    assert bounded.status == Status.RUNNING


def test_an_undeclared_key_is_refused(ctx: TaskContext) -> None:
    """A behaviour reaches only the keys it declares: the data flow is what the tree says."""
    child = Forever("Nosy")
    py_trees.trees.setup(child, ctx=ctx)
    with pytest.raises(AttributeError, match="access"):
        child.get("plan")
    with pytest.raises(AttributeError, match="access"):
        child.bb.set("plan", None)


class Scripted(TaskBehaviour):
    """Ends each run as its script says: "ok", "retry" (fails, re-planning may help), "final"
    (fails for good) or "silent" (fails writing nothing, as a condition does); counts its runs."""

    WRITES = ("failure", "retryable")

    def __init__(self, script: list[str]) -> None:
        super().__init__("Plan and guide")
        self.script = list(script)
        self.runs = 0

    def initialise(self) -> None:
        self.runs += 1

    def update(self) -> Status:
        step = self.script.pop(0)
        if step == "ok":
            return Status.SUCCESS
        if step == "silent":
            return Status.FAILURE
        return self.fail(f"run {self.runs} failed", retryable=step == "retry")


def _run(root: py_trees.behaviour.Behaviour, ctx: TaskContext, ticks: int = 20) -> Status:
    py_trees.trees.setup(root, ctx=ctx)
    for _ in range(ticks):
        root.tick_once()
        if root.status != Status.RUNNING:
            break
    return root.status


@pytest.mark.parametrize(
    ("script", "max_replans", "status", "runs", "reason"),
    [
        (["retry", "retry", "ok"], 2, Status.SUCCESS, 3, None),  # two re-plans, then it works
        (["retry", "retry", "retry"], 2, Status.FAILURE, 3, "run 3 failed; gave up after 2"),
        (["retry", "ok"], 0, Status.FAILURE, 1, "run 1 failed; gave up after 0"),
        (["final", "ok"], 2, Status.FAILURE, 1, "run 1 failed"),  # not curable: no re-plan
        (["retry", "final", "ok"], 2, Status.FAILURE, 2, "run 2 failed"),
        # a failure that says nothing is not the earlier curable one again
        (["retry", "silent", "ok"], 2, Status.FAILURE, 2, "run 1 failed"),
    ],
)
def test_replan_runs_the_child_again_only_for_a_curable_failure(
    ctx: TaskContext,
    script: list[str],
    max_replans: int,
    status: Status,
    runs: int,
    reason: str | None,
) -> None:
    from behaviours.decorators import Replan

    child = Scripted(script)
    assert _run(Replan("Re-plan", child=child, max_replans=max_replans), ctx) == status
    assert child.runs == runs
    failure = _failure(ctx)
    if reason is None:
        assert status == Status.SUCCESS
    else:
        assert isinstance(failure, str) and failure.startswith(reason), failure


def test_each_task_gets_its_own_re_plans(ctx: TaskContext) -> None:
    """The count starts again when the decorator is entered again (the next request)."""
    from behaviours.decorators import Replan

    child = Scripted(["retry", "ok", "retry", "ok"])
    replan = Replan("Re-plan", child=child, max_replans=1)
    assert _run(replan, ctx) == Status.SUCCESS
    assert _run(replan, ctx) == Status.SUCCESS  # one re-plan again, not "gave up"
    assert child.runs == 4
