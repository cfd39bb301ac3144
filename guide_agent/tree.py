"""The behaviour tree of the whole guiding task (paper §IV: guide, point, give the route, each
step optional), built from the behaviours in ``behaviours/``.

Shape (py_trees_ros style: a parallel root whose first branch copies perception onto the
blackboard every tick, whose second branch is the task)::

    Guide agent (parallel)
    ├── Perception to blackboard
    └── Guidance task (sequence)
        ├── Take a request
        └── Serve, else recover (selector)
            ├── Serve: acknowledge, locate both, then show the way (selector):
            │   ├── point and explain: plan and guide (re-planned a bounded number of times),
            │   │   point until seen (again, then fallbacks), route if any (a second landmark
            │   │   pointed at along the way when the computed directions turn near one)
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

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import ParallelPolicy, Status
from py_trees.composites import Parallel, Selector, Sequence
from py_trees.decorators import FailureIsSuccess

from behaviours.base import SetPhase, TaskBehaviour, TaskContext
from behaviours.dialogue import Say, WaitForAnswer, landmark_words
from behaviours.gestures import PointAt
from behaviours.navigation import MoveTo, navigation_down, navigation_silent, robot_distance_m
from behaviours.peers import PeersAlive
from behaviours.perception import VisitorFollows, VisitorToBlackboard, WaitForVisitor
from behaviours.planning import PlanPlacement
from behaviours.task import (
    Check,
    ChooseSecondLandmark,
    ChooseVisibleFallback,
    CombineFailure,
    FinishTask,
    MarkTried,
    NoteFailure,
    RecordSeen,
    Replan,
    RequestQueue,
    TakeRequest,
    Wait,
)
from guide_agent.tree_routes import (
    destination_pose,
    destination_words,
    needs_route,
    plain_directions,
    pointing_gave_up,
    route_of,
    route_text,
    second_point_words,
    walk_allowed,
)
from guide_msgs.messages import HumanState
from svp.models import PlanResult, Pose2
from svp.routes.models import Route

if TYPE_CHECKING:
    from guide_agent.config import AgentConfig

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
    """Builds the task tree for one agent (each behaviour gets the shared context)."""

    def __init__(self, *, ctx: TaskContext, config: AgentConfig, queue: RequestQueue) -> None:
        self.ctx = ctx
        self.config = config
        self.queue = queue

    # --- small pieces ---------------------------------------------------------------------

    def say(
        self,
        name: str,
        act: str,
        text: object,
        *,
        route_of: Callable[[TaskBehaviour], Route | None] | None = None,
        target_of: Callable[[TaskBehaviour], Pose2 | None] = _visitor_pose,
    ) -> Say:
        """``text`` is a string or a function of the behaviour; the landmark and the visitor's
        target (``target_of``: the plan's placement by default) ride along where the act needs
        them."""

        def compose(b: TaskBehaviour) -> tuple[str, str | None, Pose2 | None]:
            words = text(b) if callable(text) else str(text)
            landmark = b.get("landmark") if act in ("point", "check_seen", "route") else None
            target = target_of(b) if act == "ask_to_follow" else None
            return words, landmark, target

        return Say(name, ctx=self.ctx, act=act, compose=compose, route_of=route_of)  # type: ignore[arg-type]

    def optional(self, name: str, *, skip_when: Check, step: Behaviour) -> Selector:
        return Selector(name, memory=True, children=[skip_when, step])

    def move_to(self, name: str, target: object) -> MoveTo:
        return MoveTo(
            name,
            ctx=self.ctx,
            target=target,  # type: ignore[arg-type]
            timeout_s=self.config.nav_timeout_s,
            silence_s=self.config.perception_lost_s,
        )

    def visitor_follows(
        self,
        name: str,
        *,
        until_arrived: bool,
        timeout_s: float,
        target: Callable[[TaskBehaviour], Pose2 | None] | None = None,
    ) -> VisitorFollows:
        """Watch the visitor walk to their placement (or ``target``) with the config's bounds."""
        c = self.config
        return VisitorFollows(
            name,
            ctx=self.ctx,
            until_arrived=until_arrived,
            tolerance_m=c.arrival_tolerance_m,
            progress_m=c.follow_progress_m,
            stall_s=c.follow_stall_s,
            wander_m=c.wander_m,
            timeout_s=timeout_s,
            lost_s=c.perception_lost_s,
            target=target,
        )

    # --- steps ----------------------------------------------------------------------------

    def guiding_needed(self, b: TaskBehaviour) -> bool:
        """The plan guides (``plan.guiding``) and the visitor really has to walk: at least
        ``ask_to_move_m`` from where perception sees them (FACTS.md: 0.5 m). When only the
        robot moves, it repositions without asking the visitor to follow."""
        plan = _plan(b)
        visitor: HumanState | None = b.get("visitor")
        if plan is None or plan.visitor is None or not plan.guiding:
            return False
        if visitor is None:
            return True
        away_m = math.hypot(visitor.x - plan.visitor.x, visitor.y - plan.visitor.y)
        return away_m >= self.config.ask_to_move_m

    def plan_and_guide(self, name: str) -> Replan:
        """Plan from where both are; guide if the plan needs it, else only reposition the robot.
        Re-planned when the visitor does not come along, at most ``max_replans`` times."""
        c, ctx = self.config, self.ctx
        guide = Sequence(
            "Guide the visitor",
            memory=True,
            children=[
                Check(
                    "Guiding needed?",
                    ctx=ctx,
                    predicate=lambda b: self.guiding_needed(b),
                    because=f"the plan moves the visitor {c.ask_to_move_m:g} m or more",
                ),
                SetPhase("guiding", ctx=ctx),
                self.say(
                    "Ask to follow",
                    "ask_to_follow",
                    "Please come with me, I will show you the way from over there.",
                ),
                WaitForAnswer(
                    "Will you follow?",
                    ctx=ctx,
                    outcomes={"yes": Status.SUCCESS, "no": Status.FAILURE},
                    timeout_s=c.follow_answer_timeout_s,
                    on_timeout=Status.SUCCESS,
                    failure_reason="the visitor declined to follow",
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
                    ctx=ctx,
                    predicate=lambda b: _plan(b) is not None and not self.guiding_needed(b),
                    because="the visitor can stay where they are",
                ),
                self.optional(
                    "Move if needed",
                    skip_when=Check(
                        "Robot already placed?",
                        ctx=ctx,
                        predicate=lambda b: robot_distance_m(b, _guide_pose(b)) <= c.reposition_m,
                        because=f"within {c.reposition_m:g} m of its placement",
                    ),
                    step=self.move_to("Move to placement", _guide_pose),
                ),
            ],
        )
        body = Sequence(
            name,
            memory=True,
            children=[
                SetPhase("planning", ctx=ctx),
                PlanPlacement(
                    "Plan placement (SVP)",
                    ctx=ctx,
                    timeout_s=c.plan_timeout_s,
                    lost_s=c.perception_lost_s,
                ),
                Selector("Go to the placements", memory=True, children=[guide, reposition]),
            ],
        )
        return Replan(f"Re-plan: {name}", child=body, ctx=ctx, max_replans=c.max_replans)

    def _move_with_visitor(self) -> Parallel:
        c = self.config
        move = self.move_to("Robot to placement", _guide_pose)
        watch = self.visitor_follows(
            "Visitor comes along", until_arrived=False, timeout_s=c.follow_timeout_s
        )
        return Parallel(
            "Move with the visitor",
            policy=ParallelPolicy.SuccessOnSelected(children=[move], synchronise=False),
            children=[move, watch],
        )

    def point_and_check(self, name: str) -> Sequence:
        c, ctx = self.config, self.ctx
        return Sequence(
            name,
            memory=True,
            children=[
                SetPhase("pointing", ctx=ctx),
                self.say(
                    "Say: look there",
                    "point",
                    lambda b: f"Look over there: the {landmark_words(b.get('landmark') or '')}.",
                ),
                Parallel(
                    "Point and let the visitor look",
                    policy=ParallelPolicy.SuccessOnAll(synchronise=True),
                    children=[
                        PointAt(
                            "Point and hold",
                            ctx=ctx,
                            hold_s=c.point_hold_s,
                            margin_s=c.gesture_margin_s,
                        ),
                        Wait("Visitor looks", ctx=ctx, duration_s=c.observe_s),
                    ],
                ),
                SetPhase("checking", ctx=ctx),
                self.say(
                    "Ask: seen?",
                    "check_seen",
                    lambda b: f"Do you see the {landmark_words(b.get('landmark') or '')}?",
                ),
                WaitForAnswer(
                    "Seen?",
                    ctx=ctx,
                    outcomes={
                        "seen": Status.SUCCESS,
                        "yes": Status.SUCCESS,
                        "not_seen": Status.FAILURE,
                        "no": Status.FAILURE,
                    },
                    timeout_s=c.answer_timeout_s,
                    failure_reason="the visitor did not see the landmark ({answer})",
                ),
                RecordSeen("Landmark seen", ctx=ctx),
            ],
        )

    def point_until_seen(self) -> Selector:
        ctx = self.ctx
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
                        MarkTried("Not seen", ctx=ctx),
                        ChooseVisibleFallback("Another visible landmark", ctx=ctx),
                        self.point_and_check("Point at the fallback"),
                    ],
                ),
                Sequence(
                    "Fall back: re-plan without it",
                    memory=True,
                    children=[
                        MarkTried("Not seen either", ctx=ctx),
                        self.plan_and_guide("Plan and guide for another landmark"),
                        self.point_and_check("Point at the new landmark"),
                    ],
                ),
            ],
        )

    def point_and_explain(self) -> Sequence:
        """The paper's task: plan, guide if needed, point until seen, give the route."""
        ctx = self.ctx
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
                        ctx=ctx,
                        predicate=lambda b: not needs_route(b),
                        because="no directions beyond the pointed landmark",
                    ),
                    step=Sequence(
                        "Give the route",
                        memory=True,
                        children=[
                            SetPhase("route", ctx=ctx),
                            self.point_along_the_way(),
                            self.say(
                                "Say the route",
                                "route",
                                lambda b: route_text(b),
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
        c, ctx = self.config, self.ctx
        return FailureIsSuccess(
            "Second landmark (if it helps)",
            Sequence(
                "Point along the way",
                memory=True,
                children=[
                    ChooseSecondLandmark(
                        "Landmark near the first turn?", ctx=ctx, directions_of=plain_directions
                    ),
                    Say(
                        "Say: and that one",
                        ctx=ctx,
                        act="point",
                        compose=lambda b: (second_point_words(b), b.get("second_landmark"), None),
                    ),
                    PointAt(
                        "Point at the second landmark",
                        ctx=ctx,
                        hold_s=c.point_hold_s,
                        margin_s=c.gesture_margin_s,
                        key="second_landmark",
                    ),
                ],
            ),
        )

    def accompany(self) -> Sequence:
        """Guiding all the way (§IV: the continuity between pointing and accompanying): when no
        placement works or the visitor still has not seen the landmark, walk them to the
        destination, at most ``accompany_max_m`` of walk from where the robot is."""
        c, ctx = self.config, self.ctx
        return Sequence(
            "Walk the visitor there",
            memory=True,
            children=[
                Check(
                    "Pointing gave up?",
                    ctx=ctx,
                    predicate=pointing_gave_up,
                    because="no placement, or the landmark not seen after the fallbacks",
                ),
                NoteFailure("Why pointing failed", ctx=ctx),
                Check(
                    "Near enough to walk there?",
                    ctx=ctx,
                    predicate=lambda b: walk_allowed(b, c.accompany_max_m),
                    because=f"a walk of at most {c.accompany_max_m:g} m to the destination",
                ),
                SetPhase("guiding", ctx=ctx),
                self.say(
                    "Offer to walk there",
                    "ask_to_follow",
                    lambda b: f"Let me walk you to {destination_words(b)}: please come with me.",
                    target_of=destination_pose,
                ),
                WaitForAnswer(
                    "Will you come?",
                    ctx=ctx,
                    outcomes={"yes": Status.SUCCESS, "no": Status.FAILURE},
                    timeout_s=c.follow_answer_timeout_s,
                    on_timeout=Status.SUCCESS,
                    failure_reason="the visitor declined to be walked there",
                ),
                Parallel(
                    "Walk together",
                    policy=ParallelPolicy.SuccessOnAll(synchronise=True),
                    children=[
                        self.move_to("Robot to the destination", destination_pose),
                        self.visitor_follows(
                            "Visitor reaches the destination",
                            until_arrived=True,
                            timeout_s=c.accompany_timeout_s,
                            target=destination_pose,
                        ),
                    ],
                ),
                self.say(
                    "Here it is",
                    "arrive",
                    lambda b: f"Here we are: {destination_words(b)}.",
                ),
            ],
        )

    def return_to_base(self) -> Behaviour:
        c, ctx = self.config, self.ctx
        return FailureIsSuccess(
            "Return (best effort)",
            Sequence(
                "Return to base",
                memory=True,
                children=[
                    SetPhase("returning", ctx=ctx),
                    self.optional(
                        "Drive back if needed",
                        skip_when=Check(
                            "At base, or navigation silent?",
                            ctx=ctx,
                            predicate=lambda b: (
                                robot_distance_m(b, _base_pose(b)) <= c.base_tolerance_m
                                or navigation_silent(b, c.perception_lost_s)
                                or navigation_down(b)
                            ),
                            because=f"within {c.base_tolerance_m:g} m of the base, no "
                            f"NavState for {c.perception_lost_s:g} s, or navigation died",
                        ),
                        step=self.move_to("Drive to base", _base_pose),
                    ),
                ],
            ),
        )

    def serve(self) -> Sequence:
        ctx = self.ctx
        return Sequence(
            "Serve",
            memory=True,
            children=[
                self.say(
                    "Acknowledge",
                    "acknowledge",
                    lambda b: f"Sure, let me show you the way to {destination_words(b)}.",
                ),
                WaitForVisitor(
                    "Locate visitor and robot", ctx=ctx, timeout_s=self.config.perception_lost_s
                ),
                Selector(
                    "Show the way",
                    memory=True,
                    children=[self.point_and_explain(), self.accompany()],
                ),
                SetPhase("farewell", ctx=ctx),
                self.say("Farewell", "farewell", "You're welcome, have a nice day!"),
                self.return_to_base(),
                FinishTask("Succeeded", ctx=ctx, outcome="succeeded"),
            ],
        )

    def serve_while_peers_live(self) -> Sequence:
        """Serve only with every watched peer up, pre-empted (motion cancelled, then Recover)
        the moment one dies."""
        serve = self.serve()
        peers = self.config.watched_peers
        guard = PeersAlive("Peers alive", ctx=self.ctx, components=peers)
        return Sequence(
            "Serve with the peers up",
            memory=True,
            children=[
                PeersAlive("Peers up?", ctx=self.ctx, components=peers, watch=False),
                # the guard ticks after the task, so its reason wins when both fail in a tick
                Parallel(
                    "Serve while the peers live",
                    policy=ParallelPolicy.SuccessOnSelected(children=[serve], synchronise=False),
                    children=[serve, guard],
                ),
            ],
        )

    def recover(self) -> Sequence:
        ctx = self.ctx
        return Sequence(
            "Recover",
            memory=True,
            children=[
                CombineFailure("Both reasons", ctx=ctx),
                self.say(
                    "Apologize",
                    "apologize",
                    lambda b: (
                        "I am sorry, I cannot show you the way: "
                        f"{b.get('failure') or 'something went wrong'}."
                    ),
                ),
                self.return_to_base(),
                FinishTask("Failed", ctx=ctx, outcome="failed"),
            ],
        )

    def build(self) -> Parallel:
        ctx = self.ctx
        task = Sequence(
            "Guidance task",
            memory=True,
            children=[
                TakeRequest("Take a request", ctx=ctx, queue=self.queue),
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
            children=[VisitorToBlackboard("Perception to blackboard", ctx=ctx), task],
        )


def build_tree(*, ctx: TaskContext, config: AgentConfig, queue: RequestQueue) -> Parallel:
    """The root of the task tree (tick it with :func:`py_trees.trees.BehaviourTree`)."""
    return TreeBuilder(ctx=ctx, config=config, queue=queue).build()


def render(root: Behaviour) -> str:
    """Unicode snapshot of the tree with statuses (what TaskStatus.tree carries)."""
    return str(py_trees.display.unicode_tree(root, show_status=True))
