"""The task's decorators: py_trees' Timeout on the world's clock, and re-planning on Retry."""

from __future__ import annotations

import logging
from collections.abc import Callable

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from behaviours.base import FAILS, TaskNode

log = logging.getLogger(__name__)

#: The reason a timeout gives: a fixed sentence, or one made from the child (what it missed).
Reason = str | Callable[[Behaviour], str]


class WorldTimeout(TaskNode, py_trees.decorators.Timeout):
    """Stop ``child`` and return ``on_timeout`` when it still runs ``duration_s`` after it started.

    Unlike py_trees' Timeout, which reads ``time.monotonic``: the context's clock, in the
    world's seconds (divided by the context's ``time_scale``; ``world_time=False`` for compute
    time, as planning is). With ``on_timeout`` FAILURE, ``reason`` becomes the blackboard's
    ``failure`` (``retryable`` as given); with SUCCESS ("no answer: go on") it is only the
    feedback. The child is stopped with INVALID, so a behaviour that started something (a
    NavGoal, a gesture, a plan) cancels it in ``terminate``."""

    def __init__(
        self,
        name: str,
        *,
        child: Behaviour,
        duration_s: float,
        reason: Reason,
        on_timeout: Status = Status.FAILURE,
        retryable: bool = False,
        world_time: bool = True,
    ) -> None:
        super().__init__(name=name, child=child, duration=duration_s)
        if on_timeout not in (Status.SUCCESS, Status.FAILURE):
            raise ValueError(f"on_timeout must be SUCCESS or FAILURE, not {on_timeout}")
        self.duration_s = duration_s
        self.reason = reason
        self.on_timeout = on_timeout
        self.retryable = retryable
        self.world_time = world_time
        self.timed_out = False
        self.declare_keys(writes=FAILS if on_timeout == Status.FAILURE else ())

    def initialise(self) -> None:
        limit_s = self.ctx.scaled(self.duration_s) if self.world_time else self.duration_s
        self.finish_time = self.ctx.now() + limit_s
        self.timed_out = False
        self.feedback_message = ""

    def update(self) -> Status:
        if self.decorated.status != Status.RUNNING:
            self.feedback_message = ""
            return self.decorated.status
        if self.ctx.now() < self.finish_time:
            return Status.RUNNING
        reason = self.reason(self.decorated) if callable(self.reason) else self.reason
        self.timed_out = True
        self.decorated.stop(Status.INVALID)  # the child cancels what it started
        self.feedback_message = reason
        log.info("%s: %s", self.name, reason)
        if self.on_timeout == Status.FAILURE:
            self.bb.set("failure", reason)
            self.bb.set("retryable", self.retryable)
        return self.on_timeout


class Replan(TaskNode, py_trees.decorators.Retry):
    """py_trees' Retry for the one failure re-planning may cure: the child runs again (it
    re-plans from where both are) when it failed with ``retryable`` on the blackboard (the
    visitor stopped following, walked away, was lost), at most ``max_replans`` times. Any other
    failure, or one too many, is final, its reason saying so."""

    WRITES = FAILS

    def __init__(self, name: str, *, child: Behaviour, max_replans: int) -> None:
        super().__init__(name=name, child=child, num_failures=max_replans + 1)
        self.max_replans = max_replans
        self.declare_keys()

    def update(self) -> Status:
        if self.decorated.status != Status.FAILURE:
            return super().update()
        failure = self.get("failure")
        if not self.get("retryable", False):
            self.feedback_message = f"failed: {failure}"
            return Status.FAILURE
        status = super().update()  # counts this failure
        self.bb.set("retryable", False)
        if status == Status.FAILURE:
            self.bb.set("failure", f"{failure}; gave up after {self.max_replans} re-plan(s)")
            self.feedback_message = f"gave up: {failure}"
        else:
            self.feedback_message = f"re-planning ({self.failures}/{self.max_replans}): {failure}"
            log.info("%s", self.feedback_message)
        return status
