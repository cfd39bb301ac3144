"""What every behaviour of the guide task shares: the context, the blackboard and the phases.

Task data lives on a py-trees blackboard under a namespace of its own per agent (tests run
several agents in one process, and the blackboard storage is global). The keys are:

``request`` (GuidanceRequest), ``visitor`` (latest HumanState of the request's visitor),
``visitor_seen_at`` (monotonic s), ``plan`` (PlanResult), ``landmark``/``route`` (what is pointed
at now), ``tried`` (landmarks pointed at without success), ``seen`` (the landmark the visitor
saw), ``failure`` (reason of the latest failure), ``retryable`` (whether re-planning may help),
``replans`` (how many times the task re-planned), ``phase``/``phase_detail`` (what a person
watching sees), ``excluded`` (landmarks the next plan must not use), ``last_answer``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import py_trees
from py_trees.common import Access, Status

from behaviours.zenoh_io import Bus
from guide_msgs.messages import Phase, TaskResult
from svp.models import GuideModel, PlannerParams, PlanRequest, PlanResult, VisitorModel

if TYPE_CHECKING:
    from svp.routes.directions import Directions
    from svp.scenario import Scenario

log = logging.getLogger(__name__)

TASK_KEYS = (
    "request",
    "visitor",
    "visitor_seen_at",
    "plan",
    "landmark",
    "route",
    "tried",
    "seen",
    "failure",
    "retryable",
    "replans",
    "phase",
    "phase_detail",
    "excluded",
    "last_answer",
    "pointing_failure",
    "second_landmark",
)


class PlannerApi(Protocol):
    """The public API of :class:`svp.planner.Planner` that behaviours use (and nothing else)."""

    def plan(self, request: PlanRequest) -> PlanResult: ...

    def request_for(
        self,
        destination: str,
        *,
        guide_xy: tuple[float, float],
        visitor_xy: tuple[float, float],
        visitor_model: VisitorModel | None = None,
        guide_model: GuideModel | None = None,
        params: PlannerParams | None = None,
        base_xy: tuple[float, float] | None = None,
    ) -> PlanRequest: ...

    def visible_together(
        self,
        *,
        guide_xy: tuple[float, float],
        visitor_xy: tuple[float, float],
        landmarks: list[str],
        guide_model: GuideModel | None = None,
        visitor_model: VisitorModel | None = None,
        params: PlannerParams | None = None,
    ) -> list[str]: ...

    def directions(
        self,
        destination: str,
        *,
        start_xy: tuple[float, float],
        pointed: str | None,
        resolution_m: float | None = None,
    ) -> Directions: ...


class PeerStatus(Protocol):
    """What the tree knows of its peers' liveliness (:class:`guide_agent.health.PeerWatch`)."""

    def down(self, component: str) -> bool: ...

    def deaths(self, component: str) -> int: ...


@dataclass(frozen=True)
class TaskContext:
    """Everything a behaviour needs besides its own parameters.

    ``report`` publishes a task's one TaskResult; ``phase_changed`` is called the moment a
    behaviour changes the phase (so even a phase that lasts less than a tick is announced).
    ``time_scale`` divides every wait of the agent's own (not the planner's compute time), so
    a simulated world running K times faster is followed at the same pace. ``peers`` tells
    which peers died (None: nobody watches liveliness); ``navigation_peer`` is the component
    whose token stands for navigation (the sim's, in simulation).
    """

    bus: Bus
    scenario: Scenario
    planner: PlannerApi
    executor: Executor
    namespace: str
    report: Callable[[TaskResult], None]
    phase_changed: Callable[[], None] = lambda: None
    time_scale: float = 1.0
    guide_model: GuideModel | None = None
    params: PlannerParams | None = None
    peers: PeerStatus | None = None
    navigation_peer: str = "sim"

    def scaled(self, seconds: float) -> float:
        """A wait of ``seconds`` in the world's time, in wall-clock seconds."""
        return seconds / self.time_scale

    def now(self) -> float:
        return self.bus.clock()

    def peer_down(self, component: str) -> bool:
        """True when ``component`` held a liveliness token and has withdrawn it."""
        return self.peers is not None and self.peers.down(component)


class TaskBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour with the task context and read/write access to the task's blackboard keys."""

    def __init__(self, name: str, *, ctx: TaskContext) -> None:
        super().__init__(name)
        self.ctx = ctx
        self.bb = self.attach_blackboard_client(name=name, namespace=ctx.namespace)
        for key in TASK_KEYS:
            self.bb.register_key(key=key, access=Access.WRITE)

    def get(self, key: str, default: Any = None) -> Any:
        """A blackboard value, or ``default`` when it was never set."""
        try:
            return self.bb.get(key)
        except KeyError:
            return default

    def fail(self, reason: str, *, retryable: bool = False) -> Status:
        """Record why the task cannot go on this way and return FAILURE."""
        self.bb.set("failure", reason)
        self.bb.set("retryable", retryable)
        self.feedback_message = reason
        return Status.FAILURE

    def set_phase(self, phase: Phase, detail: str = "") -> None:
        """Change the task's phase and announce it at once."""
        self.bb.set("phase", phase)
        self.bb.set("phase_detail", detail)
        self.ctx.phase_changed()

    def was_running(self, new_status: Status) -> bool:
        """True when ``terminate`` is a pre-emption of a running behaviour (FACTS.md: parents
        also call ``terminate(INVALID)`` on children that already finished)."""
        return new_status == Status.INVALID and self.status == Status.RUNNING


class SetPhase(TaskBehaviour):
    """Marks a phase change; the agent publishes a TaskStatus with a tree snapshot for it."""

    def __init__(self, phase: Phase, *, ctx: TaskContext, detail: str = "") -> None:
        super().__init__(f"Phase: {phase}", ctx=ctx)
        self.phase = phase
        self.detail = detail

    def update(self) -> Status:
        self.set_phase(self.phase, self.detail)
        self.feedback_message = self.detail
        return Status.SUCCESS
