"""The SVP behaviour: plan shared placements without blocking the tick, so the tree keeps
watching the visitor and the robot while the planner works.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import ParamSpec, TypeVar

from py_trees.common import Status

from behaviours.base import FAILS, TaskBehaviour
from behaviours.navigation import navigation_silent
from behaviours.perception import PERCEPTION_LOST_S, visitor_age_s
from behaviours.port import Outbound
from guide_msgs.messages import GuidanceRequest, HumanState, NavState, TaskPlan
from svp.errors import SvpError
from svp.models import PlanRequest, PlanResult, VisitorModel

log = logging.getLogger(__name__)

#: Longest a plan may take (wall seconds, not scaled: it is computation, not the world's time).
PLAN_TIMEOUT_S = 10.0
#: Abandoned planner calls still running beyond this many: the planner counts as stuck.
MAX_ABANDONED_PLANS = 4

P = ParamSpec("P")
T = TypeVar("T")


class PlanWorkers(Executor):
    """One planning thread at a time; :meth:`abandon` leaves an overrunning call to finish (or
    hang) on its own thread and gives the next submission a fresh worker. At most
    ``max_abandoned`` abandoned calls may still be running: beyond that :meth:`stuck` says so,
    and callers fail at once rather than pile up threads.

    A Python thread cannot be killed, so a call that overruns its timeout (or is pre-empted
    while computing) is abandoned to a thread of its own and the next plan gets a fresh worker
    instead of queueing behind it.
    """

    def __init__(self, *, name: str, max_abandoned: int = MAX_ABANDONED_PLANS) -> None:
        self.name = name
        self.max_abandoned = max_abandoned
        self._lock = threading.RLock()  # done callbacks may run inside submit
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._current: Future[object] | None = None
        self._abandoned: list[Future[object]] = []
        self.abandoned_total = 0

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        with self._lock:
            future = self._executor.submit(fn, *args, **kwargs)
            self._current = future  # type: ignore[assignment]
            future.add_done_callback(self._forget)
            return future

    def _forget(self, future: Future[T]) -> None:
        """A finished call is not kept (its result may hold on to what its caller holds)."""
        with self._lock:
            if future is self._current:
                self._current = None

    def abandon(self, future: Future[T]) -> None:
        """``future`` overran: let it run out on its own thread; new calls get a new thread."""
        with self._lock:
            if future is not self._current or future.done() or future.cancel():
                return
            self._current = None
            self._abandoned.append(future)  # type: ignore[arg-type]
            self.abandoned_total += 1
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=self.name)
        log.warning("abandoned a planner call that overran (%d still running)", self.running())

    def running(self) -> int:
        """Abandoned calls still computing."""
        with self._lock:
            self._abandoned = [f for f in self._abandoned if not f.done()]
            return len(self._abandoned)

    def stuck(self) -> bool:
        return self.running() >= self.max_abandoned

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        with self._lock:
            self._executor.shutdown(wait=wait, cancel_futures=cancel_futures)


def visitor_model_from(human: HumanState | None) -> VisitorModel:
    """The planner's visitor model from what perception says (defaults where it says nothing);
    values outside the model's bounds are clamped rather than failing the task."""
    fields: dict[str, float] = {}
    if human is not None and human.eye_height_m is not None:
        fields["eye_height_m"] = min(max(human.eye_height_m, 0.31), 2.49)
    if human is not None and human.speed_mps is not None and human.speed_mps > 0.05:
        fields["speed_mps"] = min(human.speed_mps, 5.0)
    return VisitorModel.model_validate(fields)


class PlanPlacement(TaskBehaviour):
    """Ask the planner for the robot's and the visitor's placements from where both are now.

    Writes ``plan`` (and ``landmark``/``route``) on success. Fails, not retryable, on a planner
    error or ``no_solution``, or when either position is stale (perception lost: planning from
    where someone was is pointless), with the reason on the blackboard. Bound it with a
    compute-time Timeout (``PLAN_TIMEOUT_S``): stopped while computing, it abandons the call.
    Landmarks listed in ``excluded`` are left out of the request (fallback after the visitor
    did not see them).

    The planner may take about a second, so the plan is submitted to a ``concurrent.futures``
    worker in ``initialise`` and the future polled in ``update``; the tree keeps ticking
    meanwhile. Pre-emption cancels the future (a plan already computing is left to finish and
    its result is discarded).
    """

    READS = ("request", "visitor", "visitor_seen_at", "nav_state", "nav_state_at", "excluded")
    WRITES = ("plan", "landmark", "route", *FAILS)

    def __init__(
        self,
        name: str,
        *,
        lost_s: float = PERCEPTION_LOST_S,
    ) -> None:
        super().__init__(name)
        self.lost_s = lost_s
        self._future: Future[PlanResult] | None = None
        self._plan_request: PlanRequest | None = None
        self._error: str | None = None

    def initialise(self) -> None:
        self._future, self._error = None, None
        try:
            plan_request = self._request()
        except (SvpError, ValueError) as exc:
            self._error = str(exc).splitlines()[0]
            return
        workers = self.ctx.executor
        if isinstance(workers, PlanWorkers) and workers.stuck():
            self._error = f"the planner is stuck ({workers.running()} earlier calls never returned)"
            return
        self._plan_request = plan_request
        self._future = workers.submit(self.ctx.planner.plan, plan_request)
        self.feedback_message = "planning"
        log.info(
            "planning: guide (%.2f, %.2f) visitor (%.2f, %.2f) %d landmark(s)",
            plan_request.guide.x,
            plan_request.guide.y,
            plan_request.visitor.x,
            plan_request.visitor.y,
            len(plan_request.landmarks),
        )

    def _request(self) -> PlanRequest:
        request: GuidanceRequest = self.bb.get("request")
        visitor: HumanState | None = self.get("visitor")
        nav: NavState | None = self.get("nav_state")
        if visitor is None or visitor_age_s(self) > self.ctx.scaled(self.lost_s):
            raise ValueError(f"lost sight of the visitor for {self.lost_s:g} s")
        if nav is None or navigation_silent(self, self.lost_s):
            raise ValueError(f"navigation has not reported for {self.lost_s:g} s")
        plan_request = self.ctx.planner.request_for(
            request.destination,
            guide_xy=(nav.x, nav.y),
            visitor_xy=(visitor.x, visitor.y),
            visitor_model=visitor_model_from(visitor),
            guide_model=self.ctx.guide_model,
            params=self.ctx.params,
            # range and return from the robot's base, not from wherever a re-plan finds it,
            # so the robot never ends up more than D_max from home
            base_xy=(self.ctx.scenario.base.x, self.ctx.scenario.base.y),
        )
        excluded: list[str] = self.get("excluded") or []
        if excluded:
            kept = [lm for lm in plan_request.landmarks if lm.name not in excluded]
            if not kept:
                raise ValueError(
                    f"no other landmark to point at (the visitor did not see {', '.join(excluded)})"
                )
            plan_request = plan_request.model_copy(update={"landmarks": kept})
        return plan_request

    def update(self) -> Status:
        if self._error is not None:
            return self.fail(self._error)
        assert self._future is not None
        if not self._future.done():
            return Status.RUNNING
        try:
            result = self._future.result()
        except Exception as exc:  # any planner bug ends the task, never the agent
            log.warning("planner failed: %s: %s", type(exc).__name__, exc)
            return self.fail(
                f"the planner failed: {str(exc).splitlines()[0] or type(exc).__name__}"
            )
        self._publish_plan(result)
        if result.status != "ok" or result.guide is None or result.visitor is None:
            return self.fail(f"no placement found: {result.reason or 'no solution'}")
        if not all(math.isfinite(v) for v in (result.guide.x, result.guide.y)):
            return self.fail("the planner returned a non-finite placement")
        self.bb.set("plan", result)
        self.bb.set("landmark", result.landmark)
        self.bb.set("route", result.route)
        self.feedback_message = (
            f"point at {result.landmark} from guide ({result.guide.x:.2f}, {result.guide.y:.2f}), "
            f"visitor ({result.visitor.x:.2f}, {result.visitor.y:.2f}), "
            f"guiding={result.guiding}, {result.planning_time_s:.3f} s"
        )
        log.info("plan: %s", self.feedback_message)
        return Status.SUCCESS

    def _publish_plan(self, result: PlanResult) -> None:
        """Every plan goes out on task/plan: what was asked, what was decided, at what cost."""
        request: GuidanceRequest = self.bb.get("request")
        if self._plan_request is None:
            return
        plan = TaskPlan(request_id=request.request_id, request=self._plan_request, result=result)
        self.ctx.port.publish(Outbound.TASK_PLAN, plan)

    def _abandon(self) -> None:
        """Drop the current call; a computing one is abandoned so it cannot delay the next."""
        if self._future is None or self._future.cancel() or self._future.done():
            return
        if isinstance(self.ctx.executor, PlanWorkers):
            self.ctx.executor.abandon(self._future)

    def terminate(self, new_status: Status) -> None:
        if self.was_running(new_status) and self._future is not None:
            self._abandon()
            log.info("planning pre-empted: result will be discarded")
        self._future = None
