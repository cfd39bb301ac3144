"""The agent's intake: each request from the wire accepted once, resolved to a destination, and
queued in arrival order until the tree takes it, the ledger then told it is in service."""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Iterable

from guide_agent.places import PlaceMatcher
from guide_agent.task.ledger import ResultLedger
from guide_msgs.messages import GuidanceRequest

log = logging.getLogger(__name__)


class RequestQueue:
    """Requests waiting to be served, in arrival order (the tree's ``RequestSource`` in tests
    that build a tree with no agent)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._items: deque[GuidanceRequest] = deque()

    def __len__(self) -> int:
        return len(self._items)

    def push(self, request: GuidanceRequest) -> None:
        self._items.append(request)

    def pop(self) -> GuidanceRequest | None:
        return self._items.popleft() if self._items else None

    def idle(self) -> None:
        """The task before has ended (nothing to do for a bare queue)."""

    def drain(self) -> list[GuidanceRequest]:
        items = list(self._items)
        self._items.clear()
        return items


class Intake(RequestQueue):
    """Requests from the wire to the tree (policy: docs/interfaces.md).

    :meth:`admit` has the ledger accept each one (a request_id seen twice is one request),
    resolves its destination words (a name as it is; a title, an alias or a typo as that
    destination; none or several: ``rejected``, naming the closest), and queues it: at most
    ``capacity`` wait beside the one in service, and one more is ``rejected`` as busy. The
    tree takes the next with :meth:`pop`, and :meth:`idle` says its task has ended; the ledger
    hears both, so it knows which request is owed the task's result."""

    def __init__(self, *, capacity: int, ledger: ResultLedger, places: PlaceMatcher) -> None:
        super().__init__(capacity)
        self.ledger = ledger
        self.places = places

    def admit(self, requests: Iterable[GuidanceRequest]) -> None:
        for request in requests:
            if not self.ledger.accept(request):
                continue  # one the ledger already knows: it has (or will have) its result
            resolved = self._resolve_destination(request)
            if resolved is None:
                continue
            # an idle robot takes the first request out of the queue at this very tick
            idle_slot = 1 if self.ledger.in_service is None else 0
            if len(self) >= self.capacity + idle_slot:
                self.ledger.reject(resolved, f"busy: {len(self)} request(s) already waiting")
                continue
            self.push(resolved)
            log.info("queued %s (%d waiting)", resolved.request_id, len(self))

    def pop(self) -> GuidanceRequest | None:
        request = super().pop()
        if request is not None:
            self.ledger.serve(request.request_id)
        return request

    def idle(self) -> None:
        self.ledger.serve(None)

    def reject_all(self, reason: str) -> None:
        """Answer every waiting request ``rejected`` with ``reason`` (the agent stops)."""
        for request in self.drain():
            self.ledger.reject(request, reason)

    def _resolve_destination(self, request: GuidanceRequest) -> GuidanceRequest | None:
        """The request with its destination as a scenario destination name; None (rejected,
        with the closest) when its words match no destination well enough, or several."""
        match = self.places.match(request.destination)
        if match.destination is None:
            self.ledger.reject(request, match.reason())
            return None
        if match.destination == request.destination:
            return request
        best = match.best
        log.info(
            "request %s: %r taken as destination %s (%s, matched %r, score %.0f)",
            request.request_id,
            request.destination,
            match.destination,
            best.spoken if best else "",
            best.word if best else "",
            best.score if best else 0.0,
        )
        return request.model_copy(update={"destination": match.destination})
