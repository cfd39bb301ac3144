"""Exactly-once task results: every GuidanceRequest the agent accepts gets one TaskResult, and
no result goes out for a request that was never accepted or already has its result
(INTERFACES.md: "every GuidanceRequest gets exactly one TaskResult").

The ledger decides whether a result may go out and sends it; the agent decides which result
(the tree's, a rejection, a failure when the task breaks or the agent stops). Kept in memory
today; the API is the one a durable ledger needs (``accept`` may then refuse a request_id it
already knows, and callers already drop a request it refuses)."""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict, deque
from collections.abc import Callable

from guide_msgs.messages import GuidanceRequest, TaskResult

log = logging.getLogger(__name__)


class ResultLedger:
    """The requests owed a TaskResult, in the order accepted, and the results sent.

    ``send`` publishes a result; ``apologize`` tells the visitor why their request ends
    (``result.reason``) and is called just before ``send`` when asked for. Today every accepted
    arrival is owed its own result, also one repeating a request_id still owed (then the
    oldest is answered first)."""

    def __init__(
        self,
        *,
        send: Callable[[TaskResult], None],
        apologize: Callable[[TaskResult], None],
        results_kept: int = 1000,
    ) -> None:
        self._send = send
        self._apologize = apologize
        self._lock = threading.Lock()
        self._owed: list[GuidanceRequest] = []  # accepted, no result yet, oldest first
        #: request_ids answered lately (bounded: the agent runs for days), to tell a second
        #: result from one for a request never accepted
        self._answered: OrderedDict[str, None] = OrderedDict()
        self._answered_kept = 10 * results_kept
        #: the latest results sent (bounded: the agent runs for days)
        self.results: deque[TaskResult] = deque(maxlen=results_kept)

    def accept(self, request: GuidanceRequest) -> bool:
        """Owe ``request`` one TaskResult. True when it is owed one now; a caller drops a
        request refused here (today none is)."""
        with self._lock:
            self._owed.append(request)
        return True

    def owes(self, request_id: str) -> bool:
        """Whether a request with this id is still owed its result."""
        with self._lock:
            return any(r.request_id == request_id for r in self._owed)

    def pending(self) -> list[GuidanceRequest]:
        """The requests still owed a result, oldest first."""
        with self._lock:
            return list(self._owed)

    def finish(self, result: TaskResult, *, apologize: bool = False) -> bool:
        """Send ``result`` (after an apology with its reason, when ``apologize``) if its request
        is owed one. False, logged and nothing sent, when it is not: a second result, or one for
        a request never accepted."""
        request_id = result.request_id
        with self._lock:
            index = next((i for i, r in enumerate(self._owed) if r.request_id == request_id), None)
            if index is not None:
                del self._owed[index]
                self._answered[request_id] = None
                self._answered.move_to_end(request_id)
                while len(self._answered) > self._answered_kept:
                    self._answered.popitem(last=False)
            answered_before = index is None and request_id in self._answered
        if index is None:
            if answered_before:
                log.error("second result for %s dropped", request_id)
            else:
                log.error("result for %s dropped: no such request was accepted", request_id)
            return False
        if apologize:
            self._apologize(result)
        self.results.append(result)
        self._send(result)
        log.info(
            "result %s: %s%s",
            request_id,
            result.outcome,
            f" ({result.reason})" if result.reason else "",
        )
        return True

    def reject(self, request: GuidanceRequest, reason: str) -> bool:
        """Answer an accepted request ``rejected`` with ``reason``, apologizing: its one result."""
        result = TaskResult(request_id=request.request_id, outcome="rejected", reason=reason)
        if not self.owes(request.request_id):
            return self.finish(result)  # refused and logged
        log.info("rejected %s: %s", request.request_id, reason)
        return self.finish(result, apologize=True)
