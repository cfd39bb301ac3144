"""The readable timeline of a guide task: one line per thing that happened, from what was
published under the robot's keys. The demo prints it live; the replay prints it from a
recording."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from guide_msgs.keys import Keys
from guide_msgs.messages import (
    GestureState,
    GuidanceRequest,
    HumanState,
    NavGoal,
    NavState,
    PlanResult,
    PointGesture,
    TaskPlan,
    TaskResult,
    TaskStatus,
    Utterance,
    VisitorAnswer,
)


def format_utterance(utterance: Utterance) -> str:
    """One readable line for what the robot said."""
    extra = f" ({utterance.landmark})" if utterance.landmark else ""
    if utterance.target is not None:
        extra += f" -> ({utterance.target.x:.2f}, {utterance.target.y:.2f})"
    text = " ".join(utterance.text.split())
    return f"robot [{utterance.act}]{extra}: {text}"


def format_result(result: TaskResult) -> str:
    """One readable line for a task's outcome."""
    parts = [f"result {result.request_id}: {result.outcome}"]
    if result.landmark:
        parts.append(f"landmark {result.landmark}")
    if result.reason:
        parts.append(f"reason: {' '.join(result.reason.split())}")
    return ", ".join(parts)


def xy_text(x: float, y: float) -> str:
    """A position as the timeline writes it, in metres to the centimetre."""
    return f"({x:.2f}, {y:.2f})"


@dataclass
class Timeline:
    """Turns the samples seen on ``guide/{r}/**`` into readable lines, one per event.

    Perception and navigation state arrive at 10 Hz: only their changes make lines (the visitor
    starts or stops walking, a goal changes status)."""

    keys: Keys
    time_scale: float = 1.0
    started_at: float = field(default_factory=time.monotonic)
    results: list[TaskResult] = field(default_factory=list)
    requests: dict[str, GuidanceRequest] = field(default_factory=dict)
    plans: list[TaskPlan] = field(default_factory=list)
    #: what the robot said of the route, by request id, and the landmarks it pointed at
    routes_said: dict[str, Utterance] = field(default_factory=dict)
    pointed: dict[str, list[str]] = field(default_factory=dict)
    robot_xy: tuple[float, float] | None = None
    visitor: HumanState | None = None
    _nav: tuple[str | None, str | None] = (None, None)
    _walking: dict[str, bool] = field(default_factory=dict)
    _phase: tuple[str | None, str] | None = None

    def stamp(self, now: float | None = None) -> str:
        elapsed = (time.monotonic() if now is None else now) - self.started_at
        return f"{elapsed:7.2f} s"

    def feed(self, key: str, payload: bytes, *, now: float | None = None) -> list[str]:
        """Lines for one sample (often none); never raises on a bad payload."""
        suffix = key[len(self.keys.prefix) + 1 :] if key.startswith(self.keys.prefix) else key
        try:
            events = self.describe(suffix, payload)
        except ValueError as exc:  # pydantic's ValidationError included
            events = [f"malformed payload on {suffix}: {str(exc).splitlines()[0]}"]
        return [f"{self.stamp(now)}  {e}" for e in events]

    def describe(self, key: str, payload: bytes) -> list[str]:
        """Lines for one payload on a key suffix (``dialogue/say``), no stamp; a bad payload
        raises ValueError (``guide-agent replay`` reads recordings with this too)."""
        if key == "dialogue/request":
            r = GuidanceRequest.model_validate_json(payload)
            self.requests[r.request_id] = r
            who = "" if r.visitor_id == "visitor" else f" {r.visitor_id}"
            return [f"visitor{who} asks the way to {r.destination} [{r.request_id}]"]
        if key == "dialogue/say":
            u = Utterance.model_validate_json(payload)
            if u.act == "route":
                self.routes_said[u.request_id] = u
            if u.act == "point" and u.landmark:
                seen = self.pointed.setdefault(u.request_id, [])
                if u.landmark not in seen:
                    seen.append(u.landmark)
            return [format_utterance(u)]
        if key == "dialogue/answer":
            return [f"visitor answers: {VisitorAnswer.model_validate_json(payload).act}"]
        if key == "task/status":
            s = TaskStatus.model_validate_json(payload)
            if (s.request_id, s.phase) == self._phase:
                return []
            self._phase = (s.request_id, s.phase)
            return [f"phase {s.phase}" + (f": {s.detail}" if s.detail else "")]
        if key == "task/result":
            res = TaskResult.model_validate_json(payload)
            self.results.append(res)
            parts = [f"RESULT {res.outcome} [{res.request_id}]"]
            if res.landmark:
                parts.append(f"landmark {res.landmark}")
            if res.guide is not None:
                parts.append(f"robot placement {xy_text(res.guide.x, res.guide.y)}")
            if res.visitor is not None:
                parts.append(f"visitor placement {xy_text(res.visitor.x, res.visitor.y)}")
            if res.reason:
                parts.append(f"reason: {res.reason}")
            return [", ".join(parts)]
        if key == "task/plan":
            plan = TaskPlan.model_validate_json(payload)
            self.plans.append(plan)
            return [describe_plan(plan.result)]
        if key == "nav/goal":
            g = NavGoal.model_validate_json(payload)
            return [f"robot drives to {xy_text(g.x, g.y)} [goal {g.goal_id}]"]
        if key == "nav/cancel":
            return ["robot told to stop"]
        if key == "nav/state":
            n = NavState.model_validate_json(payload)
            self.robot_xy = (n.x, n.y)
            if (n.goal_id, n.status) == self._nav or n.goal_id is None:
                return []
            self._nav = (n.goal_id, n.status)
            if n.status == "active":
                return []
            detail = f": {n.detail}" if n.detail else ""
            return [f"robot goal {n.status} at {xy_text(n.x, n.y)}{detail} [goal {n.goal_id}]"]
        if key == "gesture/point":
            p = PointGesture.model_validate_json(payload)
            return [f"robot points at {p.landmark} for {p.hold_s:g} s"]
        if key == "gesture/state":
            gs = GestureState.model_validate_json(payload)
            if gs.status == "active":
                return []
            return [f"pointing {gs.status}" + (f": {gs.detail}" if gs.detail else "")]
        if key.startswith("perception/human/"):
            h = HumanState.model_validate_json(payload)
            previous = self.visitor
            self.visitor = h
            if previous is None:
                who = "" if h.visitor_id == "visitor" else f" {h.visitor_id}"
                eye = h.eye_height_m or 0.0
                return [f"visitor{who} seen at {xy_text(h.x, h.y)} (eye {eye:.2f} m)"]
            walking = math.hypot(h.x - previous.x, h.y - previous.y) > 1e-3
            if walking == self._walking.get(h.visitor_id, False):
                return []
            self._walking[h.visitor_id] = walking
            verb = "walks from" if walking else "stops at"
            at = (previous.x, previous.y) if walking else (h.x, h.y)
            return [f"visitor {verb} {xy_text(*at)}"]
        return []


def describe_plan(result: PlanResult) -> str:
    if result.status != "ok":
        return f"plan: no solution: {result.reason}"
    assert result.guide is not None and result.visitor is not None
    route = f" (route {result.route})" if result.route else ""
    return (
        f"plan: landmark {result.landmark}{route}, cost {result.cost:.1f}, guiding "
        f"{'yes' if result.guiding else 'no'}, robot -> {xy_text(result.guide.x, result.guide.y)}, "
        f"visitor -> {xy_text(result.visitor.x, result.visitor.y)}, "
        f"{result.states_explored} states in {result.planning_time_s * 1000:.0f} ms"
    )
