"""The one deadline of the guide task: py-trees' Timeout decorator on the task's own clock.

py_trees' :class:`~py_trees.decorators.Timeout` reads ``time.monotonic`` and knows nothing of a
simulated world running K times faster, nor of why a step timed out. This one reads the
context's clock, counts world seconds (divided by the time scale) unless told the limit is
compute time, writes the reason on the blackboard like any failing task step, and may end
with SUCCESS instead ("no answer: go on"). On timeout the child is stopped with INVALID, so a
behaviour that started something (a NavGoal, a gesture, a plan) cancels it in ``terminate``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Access, Status

from behaviours.base import FAILS, TaskContext, context_of

log = logging.getLogger(__name__)

#: The reason a timeout gives: a fixed sentence, or one made from the child (what it missed).
Reason = str | Callable[[Behaviour], str]


class Timeout(py_trees.decorators.Timeout):
    """Stop ``child`` and return ``on_timeout`` when it still runs ``duration_s`` after it started.

    ``world_time``: ``duration_s`` is in the world's seconds (scaled by the context's
    ``time_scale``); False for compute time (planning). With ``on_timeout`` FAILURE, ``reason``
    becomes the blackboard's ``failure`` (``retryable`` as given); with SUCCESS the task goes on
    and the reason is only the feedback."""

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
        self._ctx: TaskContext | None = None

    def setup(self, **kwargs: Any) -> None:
        """Take the task's clock and time scale (``tree.setup(ctx=...)``)."""
        self._ctx = context_of(self, kwargs)
        self.bb = self.attach_blackboard_client(name=self.name, namespace=self._ctx.namespace)
        if self.on_timeout == Status.FAILURE:
            for key in FAILS:
                self.bb.register_key(key=key, access=Access.WRITE)

    @property
    def ctx(self) -> TaskContext:
        if self._ctx is None:
            raise RuntimeError(f"{self.name!r} ticked before tree.setup(ctx=...)")
        return self._ctx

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
