"""The behaviour tree as it ticks, for people watching (``guide/{r}/task/tree``, TaskTree).

TaskStatus carries a snapshot only at phase changes; an operator wants to see each node's
status change. Rendering and publishing every tick (20 Hz, ~170 lines) would be wasteful, so
the feed publishes only when some node's status changed, at most once per ``min_period_s``
(default 0.2 s: 5 Hz); a change that comes sooner is published as soon as the period is over,
so the last state always gets out.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from py_trees.behaviour import Behaviour
from py_trees.common import Status

from guide_agent.task.tree import render
from guide_msgs.messages import TaskTree

#: Shortest wall time between two snapshots (5 Hz).
MIN_PERIOD_S = 0.2


class TreeFeed:
    """Call :meth:`update` after every tick; it calls ``publish`` when the tree is news."""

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
