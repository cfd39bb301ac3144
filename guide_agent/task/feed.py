"""The task as it goes, for people watching: the phase (TaskStatus), the tree (TaskTree) and
the log of what each node did, each fed from the tree's own hooks."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Access, Status

from behaviours.task import Check
from guide_agent.task.tree import render
from guide_msgs.messages import TaskStatus, TaskTree

log = logging.getLogger("guide_agent.task.agent")

#: Shortest wall time between two snapshots (5 Hz).
MIN_PERIOD_S = 0.2


class TreeFeed:
    """Call :meth:`update` after every tick; it calls ``publish`` when the tree is news.

    TaskStatus carries a snapshot only at phase changes; an operator wants to see each node's
    status change. Rendering and publishing every tick (20 Hz, ~170 lines) would be wasteful,
    so the feed publishes only when some node's status changed, at most once per
    ``min_period_s`` (default 0.2 s: 5 Hz); a change that comes sooner is published as soon as
    the period is over, so the last state always gets out."""

    def __init__(
        self,
        *,
        root: Behaviour,
        publish: Callable[[TaskTree], None],
        min_period_s: float = MIN_PERIOD_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.root = root
        self.publish = publish
        self.min_period_s = min_period_s
        self.clock = clock
        self._statuses: tuple[Status, ...] = ()
        self._pending = False
        self._last_at: float | None = None

    def update(self, request_id: str | None) -> bool:
        """Publish the snapshot if a status changed and the period allows; True if it did."""
        statuses = tuple(node.status for node in self.root.iterate())
        if statuses != self._statuses:
            self._statuses, self._pending = statuses, True
        now = self.clock()
        if not self._pending or (
            self._last_at is not None and now - self._last_at < self.min_period_s
        ):
            return False
        self._pending, self._last_at = False, now
        self.publish(TaskTree(request_id=request_id, tree=render(self.root), stamp=time.time()))
        return True


class PhaseFeed:
    """Publishes a TaskStatus (with a snapshot of the tree) whenever the task's phase or its
    request changes: called by the behaviours the moment they change the phase (the context's
    ``phase_changed``, so a phase shorter than a tick is announced too) and after each tick."""

    def __init__(
        self,
        *,
        root: Behaviour,
        namespace: str,
        in_service: Callable[[], str | None],
        publish: Callable[[TaskStatus], None],
    ) -> None:
        self.root = root
        self.in_service = in_service
        self.publish = publish
        self._bb = py_trees.blackboard.Client(name="phase feed", namespace=namespace)
        for key in ("phase", "phase_detail"):
            self._bb.register_key(key=key, access=Access.READ)
        self._last: tuple[str | None, str] | None = None

    def update(self) -> None:
        try:
            phase = self._bb.get("phase") or "idle"
            detail = self._bb.get("phase_detail") or ""
        except KeyError:
            return
        request_id = self.in_service() if phase != "idle" else None
        if (request_id, phase) == self._last:
            return
        self._last = (request_id, phase)
        self.publish(
            TaskStatus(request_id=request_id, phase=phase, detail=detail, tree=render(self.root))
        )
        log.info(
            "phase %s%s%s",
            phase,
            f" [{request_id}]" if request_id else "",
            f": {detail}" if detail else "",
        )


class StatusLog(py_trees.visitors.VisitorBase):
    """A visitor of the whole tree after each tick: logs each node that ended, a failure at INFO
    (with its feedback: why), a success or a Check's answer at DEBUG (a failed Check only means
    a step is skipped or taken: not news)."""

    def __init__(self) -> None:
        super().__init__(full=True)
        self._statuses: dict[object, Status] = {}

    def run(self, behaviour: Behaviour) -> None:
        previous = self._statuses.get(behaviour.id)
        if previous == behaviour.status:
            return
        self._statuses[behaviour.id] = behaviour.status
        if behaviour.status in (Status.SUCCESS, Status.FAILURE) and previous is not None:
            news = behaviour.status == Status.FAILURE and not isinstance(behaviour, Check)
            log.log(
                logging.INFO if news else logging.DEBUG,
                "%s: %s -> %s%s",
                behaviour.name,
                previous.name,
                behaviour.status.name,
                f" ({behaviour.feedback_message})" if behaviour.feedback_message else "",
            )
