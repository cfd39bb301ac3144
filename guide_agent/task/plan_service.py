"""The planner served as the ``guide/{r}/svp/plan`` queryable: PlanRequest in the query payload,
PlanResult in the reply, a one-line reply error on bad input (docs/interfaces.md).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FuturesTimeout
from typing import Any

import zenoh
from pydantic import ValidationError

from behaviours.base import PlannerApi
from behaviours.planning import PlanWorkers
from guide_agent.net.transport import one_line
from guide_msgs.keys import Keys
from svp.errors import SvpError, condense
from svp.models import PlannerParams, PlanRequest
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Queries waiting for the planner beyond this many are answered "busy" at once.
MAX_PENDING_QUERIES = 32


def served_resolutions_m(scenario: Scenario, params: PlannerParams | None) -> tuple[float, ...]:
    """Grid resolutions the queryable plans at: the scenario's and the agent's own (building
    grids at any other takes minutes, never done for a stranger's query)."""
    served = [float(scenario.spec.grid.resolution_m)]
    own = params.resolution_m if params is not None else None
    if own is not None:
        served.append(float(own))
    return tuple(served)


class PlanService:
    """Answers ``keys.svp_plan`` queries with ``planner``: one query planned at a time, each at
    most ``plan_timeout_s`` of compute; at most ``max_pending`` wait, any more are "busy".

    Its own worker thread and planner workers, apart from the task's, so a slow or hanging query
    never delays the task in service; a query is validated on the Zenoh thread, so bad input is
    answered at once and never waits behind a plan.
    """

    def __init__(
        self,
        *,
        declare: Callable[[str, Callable[[zenoh.Query], None]], Any],
        keys: Keys,
        planner: PlannerApi,
        resolutions_m: Sequence[float],
        plan_timeout_s: float,
        max_pending: int = MAX_PENDING_QUERIES,
    ) -> None:
        self.declare = declare
        self.keys = keys
        self.planner = planner
        self.resolutions_m = tuple(resolutions_m)
        self.plan_timeout_s = plan_timeout_s
        self.max_pending = max_pending
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="svp-query")
        self._planner_workers = PlanWorkers(name="svp-query-plan")
        self._pending = 0
        self._pending_lock = threading.Lock()
        self._queryable: Any = None

    def start(self) -> None:
        """Declare the queryable."""
        if self._queryable is None:
            self._queryable = self.declare(self.keys.svp_plan, self._on_query)

    def close(self, *, drain_s: float = 1.0) -> None:
        """Undeclare the queryable and drop the queries still waiting; wait up to ``drain_s``
        for the query being answered, so no query outlives the session it came on (a planner
        call under way is left to its thread: its query gets no reply)."""
        if self._queryable is not None:
            self._queryable.undeclare()
            self._queryable = None
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._planner_workers.shutdown(wait=False, cancel_futures=True)
        give_up = time.monotonic() + drain_s
        while self.pending() > 0 and time.monotonic() < give_up:
            time.sleep(0.01)

    def pending(self) -> int:
        """Queries accepted and not answered yet."""
        with self._pending_lock:
            return self._pending

    def _on_query(self, query: zenoh.Query) -> None:
        """Runs on a Zenoh thread: validate at once, plan on the query worker."""
        payload = query.payload
        if payload is None:
            query.reply_err("empty query: the payload must be a PlanRequest (JSON)")
            log.warning("svp/plan: rejected an invalid PlanRequest: no payload")
            return
        try:
            request = PlanRequest.model_validate_json(payload.to_bytes())
        except ValidationError as exc:
            why = one_line(condense(exc, where="payload"))
            query.reply_err(f"invalid PlanRequest: {why}")
            log.warning("svp/plan: rejected an invalid PlanRequest: %s", why)
            return
        except (ValueError, UnicodeDecodeError, RecursionError) as exc:
            why = one_line(str(exc) or type(exc).__name__)
            query.reply_err(f"invalid PlanRequest: {why}")
            log.warning("svp/plan: rejected an invalid PlanRequest: %s", why)
            return
        served = self.resolutions_m
        asked = request.params.resolution_m
        if asked is not None and all(abs(asked - r) > 1e-9 for r in served):
            # building grids at another resolution takes minutes: never on a stranger's query
            why = f"params.resolution_m {asked:g} m not served (only {', '.join(map(str, served))})"
            query.reply_err(f"bad request: {why}")
            log.warning("svp/plan: refused a request: %s", why)
            return
        with self._pending_lock:
            if self._pending >= self.max_pending:
                query.reply_err(f"busy: {self._pending} plans already waiting")
                return
            self._pending += 1
        try:
            self._executor.submit(self._serve, query, request)
        except RuntimeError:  # executor shut down: the agent is stopping
            with self._pending_lock:
                self._pending -= 1
            query.reply_err("the agent is stopping")

    def _serve(self, query: zenoh.Query, request: PlanRequest) -> None:
        """Query worker: queries are planned in turn, each at most ``plan_timeout_s``; an
        overrunning call is abandoned so the queries behind it are not held up."""
        timeout_s = self.plan_timeout_s
        workers = self._planner_workers
        try:
            if workers.stuck():
                why = f"the planner is stuck ({workers.running()} calls never returned)"
                query.reply_err(why)
                log.warning("svp/plan: %s", why)
                return
            future = workers.submit(self.planner.plan, request)
            try:
                # not future.result(): re-raising here would tie this frame (and the query,
                # which Zenoh only finalises once dropped) to the future's exception
                exc = future.exception(timeout=timeout_s)
            except FuturesTimeout:
                workers.abandon(future)
                why = f"the planner took longer than {timeout_s:g} s"
                query.reply_err(why)
                log.warning("svp/plan: %s", why)
                return
            if isinstance(exc, SvpError | ValueError):
                why = one_line(str(exc))
                query.reply_err(f"bad request: {why}")
                log.warning("svp/plan: refused a request: %s", why)
            elif exc is not None:  # a planner bug answers this query, never kills the agent
                why = one_line(f"{type(exc).__name__}: {exc}")
                log.error("svp/plan: planner failed: %s", why)
                query.reply_err(f"planner failed: {why}")
            else:
                query.reply(
                    self.keys.svp_plan,
                    future.result().model_dump_json().encode(),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                )
            del exc, future
        finally:
            with self._pending_lock:
                self._pending -= 1
