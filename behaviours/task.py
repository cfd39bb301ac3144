"""The task's own bookkeeping: requests in, results out, conditions, waits and re-planning."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from typing import Protocol

from py_trees.common import Status

from behaviours.base import FAILS, PHASES, TASK_KEYS, TaskBehaviour
from behaviours.planning import visitor_model_from
from guide_msgs.messages import GuidanceRequest, HumanState, NavState, Outcome, TaskResult
from svp.models import PlanResult
from svp.routes.directions import Directions, second_landmark_candidates

log = logging.getLogger(__name__)


class RequestSource(Protocol):
    """Where TakeRequest finds the next request to serve (the agent's intake)."""

    def pop(self) -> GuidanceRequest | None:
        """The next request, now in service (None: none waits)."""
        ...

    def idle(self) -> None:
        """The task before has ended: no request is in service until the next pop."""
        ...


class TakeRequest(TaskBehaviour):
    """Wait (RUNNING, phase ``idle``) for the next queued request; then clear the previous task's
    data, put the request on the blackboard and succeed (phase ``received``)."""

    WRITES = TASK_KEYS

    def __init__(self, name: str, *, queue: RequestSource) -> None:
        super().__init__(name)
        self.queue = queue

    def initialise(self) -> None:
        self.queue.idle()
        for key in TASK_KEYS:
            self.bb.set(key, None)
        self.set_phase("idle", "waiting for a request")

    def update(self) -> Status:
        request = self.queue.pop()
        if request is None:
            self.feedback_message = "waiting for a request"
            return Status.RUNNING
        self.bb.set("request", request)
        self.bb.set("tried", [])
        self.bb.set("excluded", [])
        self.bb.set("retryable", False)
        self.set_phase("received", f"{request.visitor_id} asks for {request.destination}")
        self.feedback_message = f"serving {request.request_id}: {request.destination}"
        log.info(
            "task %s: %s asks for %s", request.request_id, request.visitor_id, request.destination
        )
        return Status.SUCCESS


class Check(TaskBehaviour):
    """A condition on the blackboard: SUCCESS when ``predicate(self)`` holds, else FAILURE.
    ``because`` explains the result in the tree's feedback (why a step is skipped); ``reads``
    names the keys the predicate reads (a condition writes nothing)."""

    def __init__(
        self,
        name: str,
        *,
        predicate: Callable[[TaskBehaviour], bool],
        reads: Iterable[str] = (),
        because: str = "",
    ) -> None:
        super().__init__(name, reads=reads)
        self.predicate = predicate
        self.because = because

    def update(self) -> Status:
        held = self.predicate(self)
        answer = "yes" if held else "no"
        self.feedback_message = f"{self.because}: {answer}" if self.because else answer
        return Status.SUCCESS if held else Status.FAILURE


class Wait(TaskBehaviour):
    """Let ``duration_s`` world seconds pass (scaled), e.g. for the visitor to look."""

    def __init__(self, name: str, *, duration_s: float) -> None:
        super().__init__(name)
        self.duration_s = duration_s
        self._until = 0.0

    def initialise(self) -> None:
        self._until = self.ctx.now() + self.ctx.scaled(self.duration_s)

    def update(self) -> Status:
        return Status.SUCCESS if self.ctx.now() >= self._until else Status.RUNNING


class DecideGuiding(TaskBehaviour):
    """Lock, the moment a plan arrives, whether the visitor must walk to it: the plan guides
    (``plan.guiding``) and the visitor stands at least ``ask_to_move_m`` from their placement
    (docs/sources.md: 0.5 m). Written once as ``guiding``, so what follows (guide, or only
    reposition the robot) never changes its mind because the visitor moved meanwhile: a guiding move
    that aborts after the visitor arrived fails, it is not silently retried as a reposition."""

    READS = ("plan", "visitor")
    WRITES = ("guiding",)

    def __init__(self, name: str, *, ask_to_move_m: float) -> None:
        super().__init__(name)
        self.ask_to_move_m = ask_to_move_m

    def update(self) -> Status:
        plan: PlanResult | None = self.get("plan")
        visitor: HumanState | None = self.get("visitor")
        if plan is None or plan.visitor is None or not plan.guiding:
            guiding = False
            why = "the plan does not move the visitor"
        elif visitor is None:
            guiding, why = True, "the visitor's position is unknown"
        else:
            away_m = math.hypot(visitor.x - plan.visitor.x, visitor.y - plan.visitor.y)
            guiding = away_m >= self.ask_to_move_m
            why = f"the visitor is {away_m:.2f} m from their placement"
        self.bb.set("guiding", guiding)
        self.feedback_message = f"{'guide' if guiding else 'reposition only'}: {why}"
        return Status.SUCCESS


class MarkTried(TaskBehaviour):
    """The visitor did not see the current landmark: remember it so fallbacks avoid it."""

    READS = ("landmark",)
    WRITES = ("tried", "excluded")

    def update(self) -> Status:
        landmark: str | None = self.get("landmark")
        tried: list[str] = list(self.get("tried") or [])
        if landmark is not None and landmark not in tried:
            tried.append(landmark)
        self.bb.set("tried", tried)
        self.bb.set("excluded", list(tried))
        self.feedback_message = f"not seen: {', '.join(tried)}"
        return Status.SUCCESS


class RecordSeen(TaskBehaviour):
    """The visitor confirmed seeing the current landmark: it is the one the directions use."""

    READS = ("landmark",)
    WRITES = ("seen",)

    def update(self) -> Status:
        self.bb.set("seen", self.get("landmark"))
        self.feedback_message = f"seen: {self.get('landmark')}"
        return Status.SUCCESS


class ChooseVisibleFallback(TaskBehaviour):
    """Pick another landmark visible from both placements (the plan's ``visible_landmarks``) that
    one of the destination's routes is based on and that was not tried yet."""

    READS = ("plan", "request", "tried")
    WRITES = ("landmark", "route", *FAILS)

    def update(self) -> Status:
        plan: PlanResult | None = self.get("plan")
        request: GuidanceRequest = self.bb.get("request")
        tried: list[str] = self.get("tried") or []
        if plan is None:
            return self.fail("no plan to fall back on")
        routes = self.ctx.scenario.destination(request.destination).routes
        by_landmark = {r.landmark: r for r in reversed(routes)}  # first route of each landmark
        for name in plan.visible_landmarks:
            if name in by_landmark and name not in tried:
                self.bb.set("landmark", name)
                self.bb.set("route", by_landmark[name].name)
                self.feedback_message = f"falling back to {name}"
                log.info("fallback landmark: %s", name)
                return Status.SUCCESS
        return self.fail("no other landmark of the destination is visible from here")


class FinishTask(TaskBehaviour):
    """Publish the one TaskResult of the current request (through the context's ``report``: the
    result ledger, which enforces exactly-once) and mark the phase ``done``."""

    READS = ("request", "plan", "seen")
    WRITES = (*PHASES, *FAILS)

    def __init__(self, name: str, *, outcome: Outcome) -> None:
        super().__init__(name)
        self.outcome = outcome

    def update(self) -> Status:
        request: GuidanceRequest | None = self.get("request")
        if request is None:
            return self.fail("no request to finish")
        plan: PlanResult | None = self.get("plan")
        if self.outcome == "succeeded":
            reason = None
            landmark = self.get("seen")
        else:
            reason = self.get("failure") or "the task could not be completed"
            landmark = None
        result = TaskResult(
            request_id=request.request_id,
            outcome=self.outcome,
            reason=reason,
            landmark=landmark,
            guide=plan.guide if plan is not None else None,
            visitor=plan.visitor if plan is not None else None,
        )
        # the phase first: whoever waits for the result has then seen the whole task
        self.set_phase("done", f"{self.outcome}{': ' + reason if reason else ''}")
        self.ctx.report(result)
        self.feedback_message = self.outcome if reason is None else f"{self.outcome}: {reason}"
        return Status.SUCCESS


class NoteFailure(TaskBehaviour):
    """Keep the current failure reason as ``pointing_failure`` (what made the robot change
    course), so a later failure can be reported with it. Always succeeds."""

    READS = ("failure",)
    WRITES = ("pointing_failure",)

    def update(self) -> Status:
        self.bb.set("pointing_failure", self.get("failure"))
        return Status.SUCCESS


class CombineFailure(TaskBehaviour):
    """Report both reasons when a fallback failed after ``pointing_failure``: "why pointing
    failed; walking there failed: why that failed". Always succeeds."""

    READS = ("pointing_failure",)
    WRITES = ("failure",)

    def update(self) -> Status:
        first: str | None = self.get("pointing_failure")
        last: str | None = self.get("failure")
        if first and last and last != first:
            self.bb.set("failure", f"{first}; walking there failed: {last}")
        return Status.SUCCESS


class ChooseSecondLandmark(TaskBehaviour):
    """Pick a second landmark to point at along the way (the paper's Fig. 2d): one near the
    directions' first turn that the robot and the visitor both see from where they stand now,
    bodies included. Writes ``second_landmark``; fails (nothing to add) when the directions
    have no turn or no such landmark is in view. ``reads``: what ``directions_of`` reads."""

    READS = ("nav_state", "visitor", "seen", "landmark")
    WRITES = ("second_landmark",)

    def __init__(
        self,
        name: str,
        *,
        directions_of: Callable[[TaskBehaviour], Directions | None],
        reads: Iterable[str] = (),
    ) -> None:
        super().__init__(name, reads=reads)
        self.directions_of = directions_of

    def update(self) -> Status:
        self.bb.set("second_landmark", None)
        directions = self.directions_of(self)
        nav: NavState | None = self.get("nav_state")
        visitor = self.get("visitor")
        if directions is None or nav is None or visitor is None:
            self.feedback_message = "no computed directions, or positions unknown"
            return Status.FAILURE
        centres = {lm.name: lm.center for lm in self.ctx.scenario.landmarks}
        turn, candidates = second_landmark_candidates(
            directions,
            centres,
            pointed=self.get("seen") or self.get("landmark"),
            names=self.ctx.planner.spoken_names(),
        )
        if turn < 0 or not candidates:
            self.feedback_message = "no landmark near the first turn"
            return Status.FAILURE
        seen = self.ctx.planner.visible_together(
            guide_xy=(nav.x, nav.y),
            visitor_xy=(visitor.x, visitor.y),
            landmarks=candidates,
            guide_model=self.ctx.guide_model,
            visitor_model=visitor_model_from(visitor),
            params=self.ctx.params,
        )
        if not seen:
            self.feedback_message = f"none of {', '.join(candidates)} is seen by both"
            return Status.FAILURE
        chosen = next(name for name in candidates if name in seen)  # the nearest the turn
        self.bb.set("second_landmark", chosen)
        self.feedback_message = f"also pointing at {chosen}"
        return Status.SUCCESS
