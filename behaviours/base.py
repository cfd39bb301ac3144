"""What every behaviour of the guide task shares: the context, the blackboard and the phases.

Task data lives on a py-trees blackboard, one namespace per agent (:class:`TaskNode`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import py_trees
from py_trees.common import Access, Status

from behaviours.port import WorldPort
from guide_msgs.messages import Phase, TaskResult
from svp.models import GuideModel, PlannerParams, PlanRequest, PlanResult, VisitorModel

if TYPE_CHECKING:
    from svp.routes.directions import Directions
    from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: The task's keys, cleared when a request is taken.
TASK_KEYS = (
    "request",  # GuidanceRequest
    "visitor",  # latest HumanState of the request's visitor
    "visitor_seen_at",  # monotonic s
    "plan",  # PlanResult
    # whether the visitor must walk to the plan's placement, decided once when the plan arrives
    "guiding",
    "landmark",  # landmark and route: what is pointed at now
    "route",
    "tried",  # landmarks pointed at without success
    "seen",  # the landmark the visitor saw
    "failure",  # reason of the latest failure
    "retryable",  # whether re-planning may help
    "phase",  # phase and phase_detail: what a person watching sees
    "phase_detail",
    "excluded",  # landmarks the next plan must not use
    "last_answer",
    "pointing_failure",
    "second_landmark",
)
#: The world's keys, written every tick by the first branch from the port: nav_state and
#: nav_state_at, gestures (id -> GestureState), answers (TimedAnswer tuple), next_answer_seq.
WORLD_KEYS = ("nav_state", "nav_state_at", "gestures", "answers", "next_answer_seq")
#: What :meth:`TaskBehaviour.fail` writes.
FAILS = ("failure", "retryable")
#: What :meth:`TaskBehaviour.set_phase` writes.
PHASES = ("phase", "phase_detail")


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

    def spoken_names(self) -> dict[str, str]: ...


class PeerStatus(Protocol):
    """What the tree knows of its peers' liveliness (:class:`guide_agent.net.health.PeerWatch`)."""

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

    port: WorldPort
    scenario: Scenario
    planner: PlannerApi
    executor: Executor
    namespace: str
    report: Callable[[TaskResult], object]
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
        return self.port.clock()

    def peer_down(self, component: str) -> bool:
        """True when ``component`` held a liveliness token and has withdrawn it."""
        return self.peers is not None and self.peers.down(component)


def context_of(node: py_trees.behaviour.Behaviour, kwargs: dict[str, Any]) -> TaskContext:
    """The TaskContext handed to ``tree.setup(ctx=...)`` (py_trees passes setup's keyword
    arguments to every node, as py_trees_ros passes its ROS node)."""
    ctx = kwargs.get("ctx")
    if not isinstance(ctx, TaskContext):
        raise TypeError(f"{node.name!r}: set the tree up with setup(ctx=TaskContext(...))")
    return ctx


if TYPE_CHECKING:
    _Node = py_trees.behaviour.Behaviour
else:
    _Node = object


class TaskNode(_Node):
    """What every node of the task tree shares, behaviour or decorator (a mixin before the
    py_trees class): the task context and the blackboard keys the node declares.

    Each node registers only the keys it reads (READ) or writes (WRITE): ``READS``/``WRITES``
    (class attributes) and the ``reads``/``writes`` given to :meth:`declare_keys` (called from
    ``__init__``: what the functions handed to the node read, a Check's predicate, a Say's
    words) are fixed when the node is built; they are registered in :meth:`setup`, where the
    agent's namespace arrives with the context (``tree.setup(ctx=...)``: tests run several
    agents in one process, and the blackboard storage is global). Reading or writing anything
    else raises, which the agent turns into a failed task: the data flow stays what the tree
    says it is."""

    READS: ClassVar[tuple[str, ...]] = ()
    WRITES: ClassVar[tuple[str, ...]] = ()

    def declare_keys(self, *, reads: Iterable[str] = (), writes: Iterable[str] = ()) -> None:
        """Fix the keys this node reads and writes (its class's, and these)."""
        self.writes = frozenset({*self.WRITES, *writes})
        self.reads = frozenset({*self.READS, *reads}) - self.writes
        self._ctx: TaskContext | None = None

    def setup(self, **kwargs: Any) -> None:
        """Take the task context and register the declared keys (py-trees' setup step)."""
        self._ctx = context_of(self, kwargs)
        self.bb = self.attach_blackboard_client(name=self.name, namespace=self._ctx.namespace)
        for key in sorted(self.writes):
            self.bb.register_key(key=key, access=Access.WRITE)
        for key in sorted(self.reads):
            self.bb.register_key(key=key, access=Access.READ)

    @property
    def ctx(self) -> TaskContext:
        if self._ctx is None:
            raise RuntimeError(f"{self.name!r} ticked before tree.setup(ctx=...)")
        return self._ctx

    def get(self, key: str, default: Any = None) -> Any:
        """A blackboard value, or ``default`` when it was never set."""
        try:
            return self.bb.get(key)
        except KeyError:
            return default


class TaskBehaviour(TaskNode, py_trees.behaviour.Behaviour):
    """A leaf of the task tree: built without any context (so a tree can be built and printed
    with no middleware), set up with it (:class:`TaskNode`)."""

    def __init__(self, name: str, *, reads: Iterable[str] = ()) -> None:
        super().__init__(name)
        self.declare_keys(reads=reads)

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
        """True when ``terminate`` is a pre-emption of a running behaviour (docs/sources.md: parents
        also call ``terminate(INVALID)`` on children that already finished)."""
        return new_status == Status.INVALID and self.status == Status.RUNNING


class SetPhase(TaskBehaviour):
    """Marks a phase change; the agent publishes a TaskStatus with a tree snapshot for it."""

    WRITES = PHASES

    def __init__(self, phase: Phase, *, detail: str = "") -> None:
        super().__init__(f"Phase: {phase}")
        self.phase = phase
        self.detail = detail

    def update(self) -> Status:
        self.set_phase(self.phase, self.detail)
        self.feedback_message = self.detail
        return Status.SUCCESS
