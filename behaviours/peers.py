"""Guarding a task with its peers' liveliness (``guide/{r}/alive/{component}`` tokens), so a
peer that dies mid-task ends the task at once instead of after the silence timeouts.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from py_trees.common import Status

from behaviours.base import FAILS, TaskBehaviour

log = logging.getLogger(__name__)


class PeersAlive(TaskBehaviour):
    """RUNNING while every watched component lives (SUCCESS at once with ``watch=False``, a
    check before starting); FAILURE (not retryable) when one that held its token withdrew it
    before or during this task. A component that never held a token is not judged (its
    silence timeouts still apply).

    It runs beside the task and fails with the reason the moment a watched token goes away (the
    sim's perception and navigation, the dialogue), which pre-empts the task's running
    behaviours (a motion is cancelled) and hands over to the recovery branch.
    """

    WRITES = FAILS

    def __init__(self, name: str, *, components: Sequence[str], watch: bool = True) -> None:
        super().__init__(name)
        self.components = tuple(components)
        self.watch = watch
        self._deaths_at_start: dict[str, int] = {}

    def initialise(self) -> None:
        peers = self.ctx.peers
        self._deaths_at_start = (
            {c: peers.deaths(c) for c in self.components} if peers is not None else {}
        )
        self.feedback_message = f"watching {', '.join(self.components) or 'nobody'}"

    def update(self) -> Status:
        peers = self.ctx.peers
        if peers is None:
            return Status.RUNNING if self.watch else Status.SUCCESS
        for component in self.components:
            died = peers.deaths(component) > self._deaths_at_start.get(component, 0)
            if died:
                state = "" if peers.down(component) else " and came back: the task is lost"
                log.warning("%s died during the task", component)
                return self.fail(f"the {component} died (liveliness token withdrawn){state}")
            if peers.down(component):
                return self.fail(f"the {component} is down (no liveliness token)")
        return Status.RUNNING if self.watch else Status.SUCCESS
