"""What the task tree knows of routes: the scenario's words or directions computed from the
building, the second landmark along the way, and the walk to the destination when pointing
gave up. Predicates and text functions of behaviours; split from :mod:`guide_agent.task.tree`.
"""

from __future__ import annotations

import logging
import math

from behaviours.base import TaskBehaviour
from behaviours.dialogue import landmark_words
from guide_msgs.messages import GuidanceRequest, HumanState, NavState
from svp.errors import ScenarioError, SvpError
from svp.models import PlanResult, Pose2
from svp.routes.directions import Directions, anchored, second_landmark_candidates
from svp.routes.models import Route
from svp.routes.words import default_wording
from svp.scenario import RouteSpec

log = logging.getLogger("guide_agent.task.tree")

# The blackboard keys each family of functions below reads (the behaviours they are handed to
# register them: see behaviours.base).
#: destination_words, destination_pose
DESTINATION_READS = ("request",)
#: current_route, needs_route, route_text, route_of, plain_directions, second_point_words
ROUTE_READS = ("request", "seen", "landmark", "route", "second_landmark", "visitor", "plan")
#: walk_distance_m, walk_allowed
WALK_READS = ("request", "nav_state")
#: pointing_gave_up
GAVE_UP_READS = ("failure", "last_answer")


def _plan(b: TaskBehaviour) -> PlanResult | None:
    plan: PlanResult | None = b.get("plan")
    return plan


def destination_words(b: TaskBehaviour) -> str:
    """What the robot calls the requested place in a sentence: its title with its article
    ("the Bookshop", "Office 1"), else its name."""
    request: GuidanceRequest | None = b.get("request")
    if request is None:
        return "there"
    try:
        return default_wording().named(b.ctx.scenario.destination(request.destination).spoken)
    except ScenarioError:
        return landmark_words(request.destination)


def landmark_title(b: TaskBehaviour) -> str | None:
    """What the robot calls the landmark it points at (None: no name people use)."""
    name: str | None = b.get("landmark")
    if name is None:
        return None
    return b.ctx.planner.spoken_names().get(name)


def current_route(b: TaskBehaviour) -> RouteSpec | None:
    """The route of the request's destination based on the landmark being pointed at."""
    request: GuidanceRequest | None = b.get("request")
    landmark: str | None = b.get("seen") or b.get("landmark")
    route_name: str | None = b.get("route")
    if request is None or landmark is None:
        return None
    try:
        routes = b.ctx.scenario.destination(request.destination).routes
    except ScenarioError:
        return None
    matching = [r for r in routes if r.landmark == landmark]
    named = [r for r in matching if route_name is not None and r.name == route_name]
    chosen = named or matching
    return chosen[0] if chosen else None


def needs_route(b: TaskBehaviour) -> bool:
    """Directions are needed unless the scenario says the pointed landmark is the destination
    itself (a route with a duration of 0, or a hand-written one with no text). With no text,
    the directions are computed from the building."""
    route = current_route(b)
    if route is None or route.route_duration_s == 0.0:
        return False
    return bool(route.text.strip()) or route.route_duration_s is None or route.route_duration_s > 0


def route_directions(b: TaskBehaviour) -> Directions | None:
    """Directions computed from the building, from where the visitor stands now, when the
    scenario has no hand-written text for this route (None otherwise, or on a planner error);
    the first turn anchored on the second landmark when the robot pointed at one."""
    directions = plain_directions(b)
    second: str | None = b.get("second_landmark")
    request: GuidanceRequest | None = b.get("request")
    if directions is None or second is None or request is None:
        return directions
    centres = {lm.name: lm.center for lm in b.ctx.scenario.landmarks}
    pointed = current_route(b)
    names = b.ctx.planner.spoken_names()
    turn, _ = second_landmark_candidates(
        directions, centres, pointed=pointed.landmark if pointed else None, names=names
    )
    if turn < 0:
        return directions
    return anchored(
        directions,
        step=turn,
        landmark=second,
        pointed=pointed.landmark if pointed else None,
        destination=b.ctx.scenario.destination(request.destination).spoken,
        centres=centres,
        names=names,
    )


def second_point_words(b: TaskBehaviour) -> str:
    second: str | None = b.get("second_landmark")
    directions = plain_directions(b)
    if second is None or directions is None:
        return ""
    turn = next((s for s in directions.route.steps if s.action in ("left", "right")), None)
    title = b.ctx.planner.spoken_names().get(second)
    if title is None:
        return ""
    return default_wording().second_point(title, turn.action if turn else "left")


def plain_directions(b: TaskBehaviour) -> Directions | None:
    """The computed directions for the current route, as they are (None for a route the
    scenario words itself)."""
    route = current_route(b)
    if route is None or route.text.strip():
        return None
    return _from_visitor(b, route)


def _from_visitor(b: TaskBehaviour, route: RouteSpec) -> Directions | None:
    """Directions computed from the building for ``route``, from where the visitor stands."""
    request: GuidanceRequest | None = b.get("request")
    if request is None:
        return None
    visitor: HumanState | None = b.get("visitor")
    plan = _plan(b)
    if visitor is not None:
        start = (visitor.x, visitor.y)
    elif plan is not None and plan.visitor is not None:
        start = (plan.visitor.x, plan.visitor.y)
    else:
        return None
    resolution = b.ctx.params.resolution_m if b.ctx.params is not None else None
    try:
        return b.ctx.planner.directions(
            request.destination, start_xy=start, pointed=route.landmark, resolution_m=resolution
        )
    except SvpError as exc:
        log.warning("no directions from (%.2f, %.2f): %s", start[0], start[1], exc)
        return None


def destination_pose(b: TaskBehaviour) -> Pose2 | None:
    """Where the request's destination is (the robot walks the visitor there)."""
    request: GuidanceRequest | None = b.get("request")
    if request is None:
        return None
    try:
        x, y = b.ctx.scenario.destination(request.destination).position
    except ScenarioError:
        return None
    return Pose2(x=x, y=y)


def walk_distance_m(b: TaskBehaviour) -> float | None:
    """Length of the walk from where the robot is to the destination (None: unknown)."""
    request: GuidanceRequest | None = b.get("request")
    nav: NavState | None = b.get("nav_state")
    if request is None or nav is None:
        return None
    resolution = b.ctx.params.resolution_m if b.ctx.params is not None else None
    try:
        d = b.ctx.planner.directions(
            request.destination, start_xy=(nav.x, nav.y), pointed=None, resolution_m=resolution
        )
    except SvpError:
        return None
    path = d.route.path
    return sum(math.dist(path[i], path[i + 1]) for i in range(len(path) - 1))


#: Failures after which walking the visitor to the destination helps: no placement to point
#: from, or the landmark still not seen after every fallback (PlanPlacement, WaitForAnswer,
#: ChooseVisibleFallback write these).
POINTING_GAVE_UP = ("no placement found", "no other landmark", "the visitor did not see")


def pointing_gave_up(b: TaskBehaviour) -> bool:
    """No placement was found, or the visitor said they did not see the last landmark (a
    visitor who stops answering may have left: walking them somewhere would be walking alone).
    """
    failure: str | None = b.get("failure")
    if failure is None or not failure.startswith(POINTING_GAVE_UP):
        return False
    if failure.startswith("no placement found"):
        return True
    return b.get("last_answer") in ("not_seen", "no")


def walk_allowed(b: TaskBehaviour, max_m: float) -> bool:
    if max_m <= 0.0:
        return False
    d = walk_distance_m(b)
    return d is not None and d <= max_m


def route_text(b: TaskBehaviour) -> str:
    route = current_route(b)
    if route is None:
        return ""
    if route.text.strip():
        return route.text
    directions = route_directions(b)
    return directions.text if directions is not None else ""


def route_of(b: TaskBehaviour) -> Route | None:
    """The route utterance's ``route``: the computed directions' path and steps; for a text the
    scenario gives, the walk it describes with no steps (the words are not the steps), so a
    display can still draw the way."""
    directions = route_directions(b)
    if directions is not None:
        return directions.route
    route = current_route(b)
    if route is None or not route.text.strip():
        return None
    walk = _from_visitor(b, route)
    return None if walk is None else Route(path=walk.route.path, steps=[])
