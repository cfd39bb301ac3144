"""The behaviour tree of the whole guiding task (paper §IV: guide, point, give the route, each
step optional), built from the behaviours in ``behaviours/``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import ParallelPolicy, Status
from py_trees.composites import Parallel, Selector, Sequence
from py_trees.decorators import FailureIsSuccess

from behaviours.base import SetPhase, TaskBehaviour
from behaviours.decorators import Reason, Replan, WorldTimeout
from behaviours.dialogue import Say, WaitForAnswer
from behaviours.gestures import PointAt
from behaviours.navigation import MoveTo, navigation_down, navigation_silent, robot_distance_m
from behaviours.peers import PeersAlive
from behaviours.perception import VisitorFollows, WaitForVisitor, WorldToBlackboard
from behaviours.planning import PlanPlacement
from behaviours.task import (
    Check,
    ChooseSecondLandmark,
    ChooseVisibleFallback,
    CombineFailure,
    DecideGuiding,
    FinishTask,
    MarkTried,
    NoteFailure,
    RecordSeen,
    RequestSource,
    TakeRequest,
    Wait,
)
from guide_agent.task.routes import (
    DESTINATION_READS,
    GAVE_UP_READS,
    ROUTE_READS,
    WALK_READS,
    destination_pose,
    destination_words,
    landmark_title,
    needs_route,
    plain_directions,
    pointing_gave_up,
    route_of,
    route_text,
    second_point_words,
    walk_allowed,
)
from svp.models import PlanResult, Pose2
from svp.routes.models import Route
from svp.routes.words import default_wording

if TYPE_CHECKING:
    from guide_agent.task.config import AgentConfig

log = logging.getLogger(__name__)


def _plan(b: TaskBehaviour) -> PlanResult | None:
    plan: PlanResult | None = b.get("plan")
    return plan


def _base_pose(b: TaskBehaviour) -> Pose2:
    base = b.ctx.scenario.base
    return Pose2(x=base.x, y=base.y)


def _guide_pose(b: TaskBehaviour) -> Pose2 | None:
    plan = _plan(b)
    return plan.guide if plan is not None else None


def _visitor_pose(b: TaskBehaviour) -> Pose2 | None:
    plan = _plan(b)
    return plan.visitor if plan is not None else None


class TreeBuilder:
    """Builds the task tree for one agent from its configuration alone: the context (port,
    planner, clock) comes later, through ``tree.setup(ctx=...)``, so a tree can be built and
    printed with no middleware at all.

    Shape (py_trees_ros style: a parallel root whose first branch copies perception onto the
    blackboard every tick, whose second branch is the task)::

        Guide agent (parallel)
        ├── Perception to blackboard
        └── Guidance task (sequence)
            ├── Take a request
            └── Serve, else recover (selector)
                ├── Serve: acknowledge, locate both, then show the way (selector):
                │   ├── point and explain: plan and guide (re-planned a bounded number of
                │   │   times), point until seen (again, then fallbacks), route if any (a
                │   │   second landmark pointed at along the way when the computed directions
                │   │   turn near one)
                │   └── walk the visitor there, when no placement worked or they did not see
                │       (at most accompany_max_m), then "here we are"
                │   then farewell, return to base, result succeeded
                │   (beside it, "Peers alive" fails the moment a watched peer's liveliness token
                │   goes: the running step is pre-empted, its motion cancelled)
                └── Recover: apologize, return to base (unless navigation died), result failed
                    with the reason

    Optional steps are ``Selector(memory=True)[Check("not needed"), step]``: the Check's feedback
    says why a step was skipped.
    """

    def __init__(self, *, config: AgentConfig, queue: RequestSource) -> None:
        self.config = config
        self.queue = queue

    # --- small pieces ---------------------------------------------------------------------

    def say(
        self,
        name: str,
        act: str,
        text: object,
        *,
        reads: tuple[str, ...] = (),
        route_of: Callable[[TaskBehaviour], Route | None] | None = None,
        target_of: Callable[[TaskBehaviour], Pose2 | None] = _visitor_pose,
        target_reads: tuple[str, ...] = ("plan",),
    ) -> Say:
        """``text`` is a string or a function of the behaviour (reading ``reads``); the
        landmark and the visitor's target (``target_of``: the plan's placement by default,
        reading ``target_reads``) ride along where the act needs them."""
        keys = set(reads)
        if act in ("point", "check_seen", "route"):
            keys.add("landmark")
        if act == "ask_to_follow":
            keys.update(target_reads)

        def compose(b: TaskBehaviour) -> tuple[str, str | None, Pose2 | None]:
            words = text(b) if callable(text) else str(text)
            landmark = b.get("landmark") if act in ("point", "check_seen", "route") else None
            target = target_of(b) if act == "ask_to_follow" else None
            return words, landmark, target

        return Say(
            name,
            act=act,  # type: ignore[arg-type]
            compose=compose,
            route_of=route_of,
            reads=sorted(keys),
        )

    def optional(self, name: str, *, skip_when: Check, step: Behaviour) -> Selector:
        return Selector(name, memory=True, children=[skip_when, step])

    def within(
        self,
        child: Behaviour,
        duration_s: float,
        reason: Reason,
        *,
        on_timeout: Status = Status.FAILURE,
        retryable: bool = False,
        world_time: bool = True,
    ) -> WorldTimeout:
        """``child``, stopped after ``duration_s`` (world seconds unless ``world_time`` is
        False) with ``reason``: the one way every wait of the task is bounded."""
        return WorldTimeout(
            f"Within {duration_s:g} s" + ("" if world_time else " of compute"),
            child=child,
            duration_s=duration_s,
            reason=reason,
            on_timeout=on_timeout,
            retryable=retryable,
            world_time=world_time,
        )

    def move_to(self, name: str, target: object, *, reads: tuple[str, ...]) -> WorldTimeout:
        """Drive to ``target(b)`` (a function reading ``reads``), within ``nav_timeout_s``."""
        c = self.config
        move = MoveTo(
            name,
            target=target,  # type: ignore[arg-type]
            silence_s=c.perception_lost_s,
            reads=reads,
        )
        return self.within(
            move, c.nav_timeout_s, f"the robot did not arrive within {c.nav_timeout_s:g} s"
        )

    def point_at(self, name: str, *, key: str = "landmark") -> WorldTimeout:
        """Point at the landmark named by ``key``; the gesture must end within its hold and
        the configured margin."""
        c = self.config
        limit_s = c.point_hold_s + c.gesture_margin_s
        point = PointAt(name, hold_s=c.point_hold_s, key=key)
        return self.within(
            point, limit_s, f"the pointing gesture did not finish within {limit_s:g} s"
        )

    def answer(
        self,
        name: str,
        *,
        outcomes: dict[str, Status],
        timeout_s: float,
        failure_reason: str,
        silence_goes_on: bool = False,
    ) -> WorldTimeout:
        """Wait for the visitor's answer, at most ``timeout_s``: silence fails the step, or
        with ``silence_goes_on`` lets the task go on."""
        wait = WaitForAnswer(
            name,
            outcomes=outcomes,  # type: ignore[arg-type]
            failure_reason=failure_reason,
        )
        if silence_goes_on:
            return self.within(
                wait,
                timeout_s,
                f"no answer within {timeout_s:g} s: going on",
                on_timeout=Status.SUCCESS,
            )
        return self.within(wait, timeout_s, f"no answer within {timeout_s:g} s")

    def visitor_follows(
        self,
        name: str,
        *,
        until_arrived: bool,
        timeout_s: float,
        target: Callable[[TaskBehaviour], Pose2 | None] | None = None,
        reads: tuple[str, ...] = (),
    ) -> Behaviour:
        """Watch the visitor walk to their placement (or ``target``, reading ``reads``) with the
        config's bounds; with ``until_arrived``, at most ``timeout_s`` (retryable)."""
        c = self.config
        follows = VisitorFollows(
            name,
            until_arrived=until_arrived,
            tolerance_m=c.arrival_tolerance_m,
            progress_m=c.follow_progress_m,
            stall_s=c.follow_stall_s,
            wander_m=c.wander_m,
            lost_s=c.perception_lost_s,
            target=target,
            reads=reads,
        )
        if not until_arrived:
            return follows
        return self.within(
            follows,
            timeout_s,
            f"the visitor did not reach their placement within {timeout_s:g} s",
            retryable=True,
        )

    # --- steps ----------------------------------------------------------------------------

    def plan_and_guide(self, name: str) -> Replan:
        """Plan from where both are; guide if the plan needs it, else only reposition the robot.
        Re-planned when the visitor does not come along, at most ``max_replans`` times."""
        c = self.config
        guide = Sequence(
            "Guide the visitor",
            memory=True,
            children=[
                Check(
                    "Guiding needed?",
                    predicate=lambda b: bool(b.get("guiding")),
                    reads=("guiding",),
                    because="decided when the plan came",
                ),
                SetPhase("guiding"),
                self.say(
                    "Ask to follow",
                    "ask_to_follow",
                    "Please come with me, I will show you the way from over there.",
                ),
                self.answer(
                    "Will you follow?",
                    outcomes={"yes": Status.SUCCESS, "no": Status.FAILURE},
                    timeout_s=c.follow_answer_timeout_s,
                    failure_reason="the visitor declined to follow",
                    silence_goes_on=True,
                ),
                self._move_with_visitor(),
                self.visitor_follows(
                    "Visitor arrives", until_arrived=True, timeout_s=c.follow_timeout_s
                ),
            ],
        )
        reposition = Sequence(
            "Reposition the robot",
            memory=True,
            children=[
                Check(
                    "No guiding needed?",
                    predicate=lambda b: _plan(b) is not None and b.get("guiding") is False,
                    reads=("plan", "guiding"),
                    because="the visitor can stay where they are",
                ),
                self.optional(
                    "Move if needed",
                    skip_when=Check(
                        "Robot already placed?",
                        predicate=lambda b: robot_distance_m(b, _guide_pose(b)) <= c.reposition_m,
                        reads=("nav_state", "plan"),
                        because=f"within {c.reposition_m:g} m of its placement",
                    ),
                    step=self.move_to("Move to placement", _guide_pose, reads=("plan",)),
                ),
            ],
        )
        body = Sequence(
            name,
            memory=True,
            children=[
                SetPhase("planning"),
                self.within(
                    PlanPlacement("Plan placement (SVP)", lost_s=c.perception_lost_s),
                    c.plan_timeout_s,
                    f"the planner took longer than {c.plan_timeout_s:g} s",
                    world_time=False,  # computation, not the world's time
                ),
                DecideGuiding("Guide or reposition?", ask_to_move_m=c.ask_to_move_m),
                Selector("Go to the placements", memory=True, children=[guide, reposition]),
            ],
        )
        return Replan(f"Re-plan: {name}", child=body, max_replans=c.max_replans)

    def _move_with_visitor(self) -> Parallel:
        c = self.config
        move = self.move_to("Robot to placement", _guide_pose, reads=("plan",))
        watch = self.visitor_follows(
            "Visitor comes along", until_arrived=False, timeout_s=c.follow_timeout_s
        )
        return Parallel(
            "Move with the visitor",
            policy=ParallelPolicy.SuccessOnSelected(children=[move], synchronise=False),
            children=[move, watch],
        )

    def point_and_check(self, name: str) -> Sequence:
        c = self.config
        return Sequence(
            name,
            memory=True,
            children=[
                SetPhase("pointing"),
                self.say(
                    "Say: look there",
                    "point",
                    lambda b: default_wording().look(landmark_title(b)),
                ),
                Parallel(
                    "Point and let the visitor look",
                    policy=ParallelPolicy.SuccessOnAll(synchronise=True),
                    children=[
                        self.point_at("Point and hold"),
                        Wait("Visitor looks", duration_s=c.observe_s),
                    ],
                ),
                SetPhase("checking"),
                self.say(
                    "Ask: seen?",
                    "check_seen",
                    lambda b: default_wording().check_seen(landmark_title(b)),
                ),
                self.answer(
                    "Seen?",
                    outcomes={
                        "seen": Status.SUCCESS,
                        "yes": Status.SUCCESS,
                        "not_seen": Status.FAILURE,
                        "no": Status.FAILURE,
                    },
                    timeout_s=c.answer_timeout_s,
                    failure_reason="the visitor did not see the landmark ({answer})",
                ),
                RecordSeen("Landmark seen"),
            ],
        )

    def point_until_seen(self) -> Selector:
        return Selector(
            "Point until seen",
            memory=True,
            children=[
                self.point_and_check("Point and check"),
                self.point_and_check("Point again"),
                Sequence(
                    "Fall back: visible landmark",
                    memory=True,
                    children=[
                        MarkTried("Not seen"),
                        ChooseVisibleFallback("Another visible landmark"),
                        self.point_and_check("Point at the fallback"),
                    ],
                ),
                Sequence(
                    "Fall back: re-plan without it",
                    memory=True,
                    children=[
                        MarkTried("Not seen either"),
                        self.plan_and_guide("Plan and guide for another landmark"),
                        self.point_and_check("Point at the new landmark"),
                    ],
                ),
            ],
        )

    def point_and_explain(self) -> Sequence:
        """The paper's task: plan, guide if needed, point until seen, give the route."""
        return Sequence(
            "Point and explain",
            memory=True,
            children=[
                self.plan_and_guide("Plan and guide"),
                self.point_until_seen(),
                self.optional(
                    "Route if needed",
                    skip_when=Check(
                        "Landmark is the destination?",
                        predicate=lambda b: not needs_route(b),
                        reads=ROUTE_READS,
                        because="no directions beyond the pointed landmark",
                    ),
                    step=Sequence(
                        "Give the route",
                        memory=True,
                        children=[
                            SetPhase("route"),
                            self.point_along_the_way(),
                            self.say(
                                "Say the route",
                                "route",
                                lambda b: route_text(b),
                                reads=ROUTE_READS,
                                route_of=route_of,
                            ),
                        ],
                    ),
                ),
            ],
        )

    def point_along_the_way(self) -> Behaviour:
        """Best effort: when the computed directions turn near a landmark both see, point at
        it too, from the same placement, and anchor that turn on it in the words."""
        return FailureIsSuccess(
            "Second landmark (if it helps)",
            Sequence(
                "Point along the way",
                memory=True,
                children=[
                    ChooseSecondLandmark(
                        "Landmark near the first turn?",
                        directions_of=plain_directions,
                        reads=ROUTE_READS,
                    ),
                    Say(
                        "Say: and that one",
                        act="point",
                        compose=lambda b: (second_point_words(b), b.get("second_landmark"), None),
                        reads=ROUTE_READS,
                    ),
                    self.point_at("Point at the second landmark", key="second_landmark"),
                ],
            ),
        )

    def accompany(self) -> Sequence:
        """Guiding all the way (§IV: the continuity between pointing and accompanying): when no
        placement works or the visitor still has not seen the landmark, walk them to the
        destination, at most ``accompany_max_m`` of walk from where the robot is."""
        c = self.config
        return Sequence(
            "Walk the visitor there",
            memory=True,
            children=[
                Check(
                    "Pointing gave up?",
                    predicate=pointing_gave_up,
                    reads=GAVE_UP_READS,
                    because="no placement, or the landmark not seen after the fallbacks",
                ),
                NoteFailure("Why pointing failed"),
                Check(
                    "Near enough to walk there?",
                    predicate=lambda b: walk_allowed(b, c.accompany_max_m),
                    reads=WALK_READS,
                    because=f"a walk of at most {c.accompany_max_m:g} m to the destination",
                ),
                SetPhase("guiding"),
                self.say(
                    "Offer to walk there",
                    "ask_to_follow",
                    lambda b: f"Let me walk you to {destination_words(b)}: please come with me.",
                    reads=DESTINATION_READS,
                    target_of=destination_pose,
                    target_reads=DESTINATION_READS,
                ),
                self.answer(
                    "Will you come?",
                    outcomes={"yes": Status.SUCCESS, "no": Status.FAILURE},
                    timeout_s=c.follow_answer_timeout_s,
                    failure_reason="the visitor declined to be walked there",
                    silence_goes_on=True,
                ),
                Parallel(
                    "Walk together",
                    policy=ParallelPolicy.SuccessOnAll(synchronise=True),
                    children=[
                        self.move_to(
                            "Robot to the destination", destination_pose, reads=DESTINATION_READS
                        ),
                        self.visitor_follows(
                            "Visitor reaches the destination",
                            until_arrived=True,
                            timeout_s=c.accompany_timeout_s,
                            target=destination_pose,
                            reads=DESTINATION_READS,
                        ),
                    ],
                ),
                self.say(
                    "Here it is",
                    "arrive",
                    lambda b: f"Here we are: {destination_words(b)}.",
                    reads=DESTINATION_READS,
                ),
            ],
        )

    def return_to_base(self) -> Behaviour:
        c = self.config
        return FailureIsSuccess(
            "Return (best effort)",
            Sequence(
                "Return to base",
                memory=True,
                children=[
                    SetPhase("returning"),
                    self.optional(
                        "Drive back if needed",
                        skip_when=Check(
                            "At base, or navigation silent?",
                            predicate=lambda b: (
                                robot_distance_m(b, _base_pose(b)) <= c.base_tolerance_m
                                or navigation_silent(b, c.perception_lost_s)
                                or navigation_down(b)
                            ),
                            reads=("nav_state", "nav_state_at"),
                            because=f"within {c.base_tolerance_m:g} m of the base, no "
                            f"NavState for {c.perception_lost_s:g} s, or navigation died",
                        ),
                        step=self.move_to("Drive to base", _base_pose, reads=()),
                    ),
                ],
            ),
        )

    def locate_both(self) -> WorldTimeout:
        """Wait until the visitor and the robot are both located, at most ``perception_lost_s``;
        the reason names who is missing."""
        lost_s = self.config.perception_lost_s
        locate = WaitForVisitor("Locate visitor and robot", fresh_s=lost_s)

        def reason(child: Behaviour) -> str:
            missing = child.missing() if isinstance(child, WaitForVisitor) else ""
            return f"{missing or 'the visitor or the robot'} not perceived for {lost_s:g} s"

        return self.within(locate, lost_s, reason)

    def serve(self) -> Sequence:
        return Sequence(
            "Serve",
            memory=True,
            children=[
                self.say(
                    "Acknowledge",
                    "acknowledge",
                    lambda b: f"Sure, let me show you the way to {destination_words(b)}.",
                    reads=DESTINATION_READS,
                ),
                self.locate_both(),
                Selector(
                    "Show the way",
                    memory=True,
                    children=[self.point_and_explain(), self.accompany()],
                ),
                SetPhase("farewell"),
                self.say("Farewell", "farewell", "You're welcome, have a nice day!"),
                self.return_to_base(),
                FinishTask("Succeeded", outcome="succeeded"),
            ],
        )

    def serve_while_peers_live(self) -> Sequence:
        """Serve only with every watched peer up, pre-empted (motion cancelled, then Recover)
        the moment one dies."""
        serve = self.serve()
        peers = self.config.watched_peers
        guard = PeersAlive("Peers alive", components=peers)
        return Sequence(
            "Serve with the peers up",
            memory=True,
            children=[
                PeersAlive("Peers up?", components=peers, watch=False),
                # the guard ticks after the task, so its reason wins when both fail in a tick
                Parallel(
                    "Serve while the peers live",
                    policy=ParallelPolicy.SuccessOnSelected(children=[serve], synchronise=False),
                    children=[serve, guard],
                ),
            ],
        )

    def recover(self) -> Sequence:
        return Sequence(
            "Recover",
            memory=True,
            children=[
                CombineFailure("Both reasons"),
                self.say(
                    "Apologize",
                    "apologize",
                    lambda b: (
                        "I am sorry, I cannot show you the way: "
                        f"{b.get('failure') or 'something went wrong'}."
                    ),
                    reads=("failure",),
                ),
                self.return_to_base(),
                FinishTask("Failed", outcome="failed"),
            ],
        )

    def build(self) -> Parallel:
        task = Sequence(
            "Guidance task",
            memory=True,
            children=[
                TakeRequest("Take a request", queue=self.queue),
                Selector(
                    "Serve, else recover",
                    memory=True,
                    children=[self.serve_while_peers_live(), self.recover()],
                ),
            ],
        )
        return Parallel(
            "Guide agent",
            policy=ParallelPolicy.SuccessOnAll(synchronise=False),
            children=[WorldToBlackboard("World to blackboard"), task],
        )


def build_tree(*, config: AgentConfig, queue: RequestSource) -> Parallel:
    """The root of the task tree; tick it with :class:`py_trees.trees.BehaviourTree` after
    ``setup(ctx=TaskContext(...))``."""
    return TreeBuilder(config=config, queue=queue).build()


def render(root: Behaviour) -> str:
    """Unicode snapshot of the tree with statuses (what TaskStatus.tree carries)."""
    return str(py_trees.display.unicode_tree(root, show_status=True))
