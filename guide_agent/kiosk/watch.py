"""The operator's view of the robot: what it hears and says, turned into the operator page's
messages (guide_agent/kiosk/models.py) and handed to every open operator page.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

from guide_agent.kiosk.floorplan import FloorMap
from guide_agent.kiosk.models import (
    EventKind,
    EventOut,
    OperatorOut,
    PeersOut,
    PlanOut,
    PoseOut,
    RouteOut,
    Snapshot,
    TargetOut,
    TreeOut,
    VisitorOut,
    WorldOut,
)
from guide_agent.kiosk.suggest import Places
from guide_agent.timeline import format_utterance
from guide_msgs.messages import (
    GuidanceRequest,
    HumanState,
    NavState,
    TaskPlan,
    TaskResult,
    TaskStatus,
    TaskTree,
    Utterance,
    VisitorAnswer,
)

log = logging.getLogger(__name__)

#: Poses sent to operator pages at most this often.
WORLD_HZ = 10.0
#: Timeline events kept for pages that open later.
MAX_EVENTS = 300
#: A visitor not heard of for this long (wall seconds) is no longer drawn.
VISITOR_STALE_S = 5.0


class Viewer(Protocol):
    """An open operator page: messages to it are queued, never awaited."""

    def send(self, message: OperatorOut) -> None: ...


def _pose(x: float, y: float, yaw: float) -> PoseOut:
    return PoseOut(x=round(x, 3), y=round(y, 3), yaw=round(yaw, 3))


class Watch:
    """Everything the operator page shows.

    State kept: the latest robot and visitor poses (sent at most :data:`WORLD_HZ` times a second,
    only when they moved), the task in service's destination, its current plan (triangle and
    paths), the directions given, the tree snapshot, which peers hold their liveliness token, and
    the last :data:`MAX_EVENTS` timeline events (a page that opens late gets them). Runs on the
    server's event loop, like the desk.
    """

    def __init__(
        self,
        *,
        robot_id: str,
        floor: FloorMap | None,
        places: Places | None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.robot_id = robot_id
        self.floor = floor
        self.places = places
        self.clock = clock
        self.viewers: set[Viewer] = set()
        self.events: deque[EventOut] = deque(maxlen=MAX_EVENTS)
        self.robot: PoseOut | None = None
        self.visitors: dict[str, tuple[VisitorOut, float]] = {}
        self.target: TargetOut | None = None
        self.plan: PlanOut | None = None
        self.route: RouteOut | None = None
        self.tree: TreeOut | None = None
        self.alive: set[str] = set()
        self.seen: set[str] = set()
        self._world_dirty = False
        self._phase: tuple[str | None, str] | None = None

    # --- pages --------------------------------------------------------------------------------

    def join(self, viewer: Viewer) -> None:
        self.viewers.add(viewer)
        if self.floor is not None:
            viewer.send(self.floor.plan)
        viewer.send(
            Snapshot(
                robot_id=self.robot_id,
                world=self._world(),
                target=self.target,
                plan=self.plan,
                route=self.route,
                tree=self.tree,
                peers=self._peers(),
                events=list(self.events),
            )
        )

    def leave(self, viewer: Viewer) -> None:
        self.viewers.discard(viewer)

    def _send(self, message: OperatorOut) -> None:
        for viewer in list(self.viewers):
            viewer.send(message)

    def _event(self, kind: EventKind, request_id: str | None, text: str) -> None:
        event = EventOut(t=self.clock(), kind=kind, request_id=request_id, text=text)
        self.events.append(event)
        self._send(event)

    # --- poses ---------------------------------------------------------------------------------

    def heard_nav(self, s: NavState) -> None:
        pose = _pose(s.x, s.y, s.yaw)
        if pose != self.robot:
            self.robot, self._world_dirty = pose, True

    def heard_human(self, h: HumanState) -> None:
        now = time.monotonic()
        v = VisitorOut(visitor_id=h.visitor_id, **_pose(h.x, h.y, h.yaw).model_dump())
        previous = self.visitors.get(h.visitor_id)
        self.visitors[h.visitor_id] = (v, now)
        if previous is None or previous[0] != v:
            self._world_dirty = True

    def _world(self) -> WorldOut:
        now = time.monotonic()
        for vid, (_, at) in list(self.visitors.items()):
            if now - at > VISITOR_STALE_S:
                del self.visitors[vid]
                self._world_dirty = True
        return WorldOut(robot=self.robot, visitors=[v for v, _ in self.visitors.values()])

    def flush_world(self) -> None:
        """Called :data:`WORLD_HZ` times a second: send the poses if they changed."""
        world = self._world()
        if self._world_dirty and self.viewers:
            self._send(world)
        self._world_dirty = False

    # --- the task --------------------------------------------------------------------------------

    def heard_request(self, r: GuidanceRequest) -> None:
        who = "" if r.visitor_id == "visitor" else f" {r.visitor_id}"
        self._event("request", r.request_id, f"visitor{who} asks the way to {r.destination}")
        name, title, xy = r.destination, r.destination, None
        if self.places is not None:
            match = self.places.matcher.match(r.destination)
            if match.destination is not None:
                name = match.destination
                title, xy = self.places.title(name), self.places.position(name)
        self.target = TargetOut(
            request_id=r.request_id,
            name=name,
            title=title,
            x=None if xy is None else xy[0],
            y=None if xy is None else xy[1],
        )
        self.plan, self.route = None, None
        for message in (self.target, self._cleared_plan(r.request_id)):
            self._send(message)

    def _cleared_plan(self, request_id: str) -> PlanOut:
        return PlanOut(request_id=request_id, status="pending")

    def heard_status(self, s: TaskStatus) -> None:
        if s.tree:
            self.heard_tree(TaskTree(request_id=s.request_id, tree=s.tree))
        if (s.request_id, s.phase) == self._phase:
            return
        self._phase = (s.request_id, s.phase)
        self._event("status", s.request_id, f"phase {s.phase}{': ' + s.detail if s.detail else ''}")

    def heard_tree(self, t: TaskTree) -> None:
        self.tree = TreeOut(request_id=t.request_id, text=t.tree)
        self._send(self.tree)

    def heard_say(self, u: Utterance) -> None:
        self._event("say", u.request_id, format_utterance(u))
        if u.route is not None and u.route.path:
            self.route = RouteOut(
                request_id=u.request_id,
                path=[(round(x, 3), round(y, 3)) for x, y in u.route.path],
            )
            self._send(self.route)

    def heard_answer(self, a: VisitorAnswer) -> None:
        self._event("answer", a.request_id, f"visitor answers: {a.act}")

    def heard_plan(self, p: TaskPlan) -> None:
        res, req = p.result, p.request
        if res.status != "ok" or res.guide is None or res.visitor is None:
            self.plan = PlanOut(request_id=p.request_id, status=res.status, reason=res.reason)
            self._event("plan", p.request_id, f"plan: no solution: {res.reason}")
        else:
            floor = self.floor
            landmark_xy = None
            if floor is not None and res.landmark is not None:
                landmark_xy = floor.landmark_xy(res.landmark)
            g, v = (res.guide.x, res.guide.y), (res.visitor.x, res.visitor.y)
            g0, v0 = (req.guide.x, req.guide.y), (req.visitor.x, req.visitor.y)
            self.plan = PlanOut(
                request_id=p.request_id,
                status=res.status,
                guide=_pose(res.guide.x, res.guide.y, res.guide.yaw),
                visitor=_pose(res.visitor.x, res.visitor.y, res.visitor.yaw),
                landmark=res.landmark,
                landmark_xy=landmark_xy,
                guide_path=floor.path(g0, g) if floor is not None else [g0, g],
                visitor_path=floor.path(v0, v) if floor is not None else [v0, v],
                guiding=res.guiding,
                cost=res.cost,
            )
            self._event(
                "plan",
                p.request_id,
                f"plan: landmark {res.landmark}, guiding {'yes' if res.guiding else 'no'}, "
                f"robot -> ({g[0]:.2f}, {g[1]:.2f}), visitor -> ({v[0]:.2f}, {v[1]:.2f}), "
                f"cost {res.cost or 0.0:.1f}",
            )
        self._send(self.plan)

    def heard_result(self, r: TaskResult) -> None:
        text = r.outcome + (f", landmark {r.landmark}" if r.landmark else "")
        self._event("result", r.request_id, text + (f": {r.reason}" if r.reason else ""))

    # --- peers -----------------------------------------------------------------------------------

    def _peers(self) -> PeersOut:
        return PeersOut(alive=sorted(self.alive), seen=sorted(self.seen))

    def peer(self, component: str, alive: bool) -> None:
        if alive == (component in self.alive):
            return
        if alive:
            self.alive.add(component)
            self.seen.add(component)
        else:
            self.alive.discard(component)
        self._event("peer", None, f"{component} is {'up' if alive else 'down'}")
        self._send(self._peers())
