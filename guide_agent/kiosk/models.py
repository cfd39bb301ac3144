"""The kiosk's websocket messages, in and out: JSON objects with a ``type``, one model each, defined
once here; the pages' scripts (``static/*.js``) speak exactly these. What a page sends is checked
with :data:`KIOSK_IN` (a malformed one gets an ``error``, the connection stays).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter

from guide_msgs.messages import AnswerAct, Outcome, Phase, UtteranceAct

#: Longest text a visitor may type (GuidanceRequest.destination allows 200).
MAX_TEXT_CHARS = 200


class WsMessage(BaseModel):
    model_config = ConfigDict(frozen=True, allow_inf_nan=False, extra="forbid")

    def to_json(self) -> str:
        return self.model_dump_json()


# --- visitor page -> server ------------------------------------------------------------------


class SuggestIn(WsMessage):
    """The visitor typed: which destinations match so far? ``seq`` comes back unchanged, so the
    page drops answers to older keystrokes."""

    type: Literal["suggest"]
    text: str = Field(max_length=MAX_TEXT_CHARS)
    seq: int = Field(0, ge=0)


class AskIn(WsMessage):
    """The visitor pressed Ask: ``destination`` is the name of a picked suggestion, if any;
    else ``text`` is matched to a destination (or answered with suggestions)."""

    type: Literal["ask"]
    text: str = Field("", max_length=MAX_TEXT_CHARS)
    destination: str | None = Field(None, min_length=1, max_length=MAX_TEXT_CHARS)


class AnswerIn(WsMessage):
    """The visitor answered the robot's question (Yes/No, I see it/I don't see it)."""

    type: Literal["answer"]
    act: AnswerAct


KioskIn = Annotated[SuggestIn | AskIn | AnswerIn, Field(discriminator="type")]
KIOSK_IN: TypeAdapter[SuggestIn | AskIn | AnswerIn] = TypeAdapter(KioskIn)


# --- server -> visitor page ------------------------------------------------------------------

Question = Literal["follow", "seen"]


class Hello(WsMessage):
    """First message on a visitor's connection: may one ask now?"""

    type: Literal["hello"] = "hello"
    ready: bool  # the agent is up
    busy: bool  # another visitor's task runs
    reset_after_s: float
    places: bool  # suggestions are available (the kiosk knows the scenario)


class Suggestion(WsMessage):
    name: str  # the destination's name in the scenario (what a picked one asks for)
    title: str  # what people call it
    matched: str | None = None  # the alias that matched, when it is not the title


class Suggestions(WsMessage):
    """Destinations matching what was typed, best first; ``unmatched`` when the visitor asked
    for words that match none: then no request went out and ``message`` says so."""

    type: Literal["suggestions"] = "suggestions"
    seq: int = 0
    query: str
    items: list[Suggestion]
    unmatched: bool = False
    message: str = ""


class Asked(WsMessage):
    """The request went out to the robot."""

    type: Literal["asked"] = "asked"
    request_id: str
    destination: str
    title: str


class Said(WsMessage):
    """The robot's words; ``expects`` the answer buttons to show (none: hide them)."""

    type: Literal["say"] = "say"
    request_id: str
    act: UtteranceAct
    text: str
    expects: Question | None = None
    #: a route utterance with a path: where its map, its phone page and (with a public URL)
    #: the QR code of that page are
    route: RouteLinks | None = None


class RouteLinks(WsMessage):
    """Where the route just told is shown: the floor-plan picture, the phone page, its QR."""

    map_url: str
    page_url: str
    qr_url: str | None = None


class PhaseNow(WsMessage):
    """What the robot is doing now, in words."""

    type: Literal["phase"] = "phase"
    request_id: str
    phase: Phase
    text: str


class Finished(WsMessage):
    """The task's outcome; the page resets for the next visitor ``reset_after_s`` later."""

    type: Literal["result"] = "result"
    request_id: str
    outcome: Outcome
    reason: str | None = None
    text: str
    reset_after_s: float


class Busy(WsMessage):
    """Another visitor's task runs: this page may not ask now (``busy`` false: it may again)."""

    type: Literal["busy"] = "busy"
    busy: bool
    message: str


class Notice(WsMessage):
    """Something the visitor should know that is no outcome (the robot is not up yet...)."""

    type: Literal["notice"] = "notice"
    message: str


class ErrorOut(WsMessage):
    """A message the page sent could not be used (one line)."""

    type: Literal["error"] = "error"
    message: str


KioskOut = Hello | Suggestions | Asked | Said | PhaseNow | Finished | Busy | Notice | ErrorOut


# --- server -> operator page -----------------------------------------------------------------


class XY(WsMessage):
    x: float
    y: float


class PoseOut(WsMessage):
    x: float
    y: float
    yaw: float = 0.0


class Place(WsMessage):
    name: str
    title: str
    x: float
    y: float


class FloorPlan(WsMessage):
    """The map, sent once per connection: ``walls`` are segments (x0, y0, x1, y1) of the mesh
    cut at ``cut_height_m`` above the floor; ``blocked`` are runs of cells (x, y, width,
    height: lower-left corner) of the navigation grid where the robot cannot stand."""

    type: Literal["map"] = "map"
    scenario: str
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax
    cut_height_m: float
    walls: list[tuple[float, float, float, float]]
    blocked: list[tuple[float, float, float, float]]
    base: XY
    destinations: list[Place]
    landmarks: list[Place]


class VisitorOut(WsMessage):
    visitor_id: str
    x: float
    y: float
    yaw: float = 0.0


class WorldOut(WsMessage):
    """Where the robot and the visitors are now (at most 10 times a second)."""

    type: Literal["world"] = "world"
    robot: PoseOut | None
    visitors: list[VisitorOut]


class TargetOut(WsMessage):
    """The destination of the task in service."""

    type: Literal["target"] = "target"
    request_id: str
    name: str
    title: str
    x: float | None = None
    y: float | None = None


class PlanOut(WsMessage):
    """The current plan: both placements and the landmark (the triangle), and the paths from
    where each stood when it was planned (on the navigation grid)."""

    type: Literal["plan"] = "plan"
    request_id: str
    status: str
    reason: str | None = None
    guide: PoseOut | None = None
    visitor: PoseOut | None = None
    landmark: str | None = None
    landmark_xy: XY | None = None
    guide_path: list[tuple[float, float]] = Field(default_factory=list)
    visitor_path: list[tuple[float, float]] = Field(default_factory=list)
    guiding: bool = False
    cost: float | None = None


class RouteOut(WsMessage):
    """The directions the robot gave: the visitor's way to the destination."""

    type: Literal["route"] = "route"
    request_id: str
    path: list[tuple[float, float]]


class TreeOut(WsMessage):
    """The behaviour tree with each node's status (py_trees' unicode snapshot)."""

    type: Literal["tree"] = "tree"
    request_id: str | None = None
    text: str


EventKind = Literal["request", "status", "say", "answer", "plan", "result", "peer"]


class EventOut(WsMessage):
    """One line of the task timeline; ``t`` is the kiosk's clock (seconds since the epoch)."""

    type: Literal["event"] = "event"
    t: float
    kind: EventKind
    request_id: str | None = None
    text: str


class PeersOut(WsMessage):
    """The components holding their liveliness token ``guide/{r}/alive/*`` now."""

    type: Literal["peers"] = "peers"
    alive: list[str]
    seen: list[str]  # every component seen since the kiosk started (those gone are down)


class Snapshot(WsMessage):
    """What an operator page gets when it connects: the state as it is, the recent events."""

    type: Literal["snapshot"] = "snapshot"
    robot_id: str
    world: WorldOut
    target: TargetOut | None
    plan: PlanOut | None
    route: RouteOut | None
    tree: TreeOut | None
    peers: PeersOut
    events: list[EventOut]


OperatorOut = (
    FloorPlan | Snapshot | WorldOut | TargetOut | PlanOut | RouteOut | TreeOut | EventOut | PeersOut
)
