"""The bridge on both sides: a Zenoh session under ``guide/{r}/`` and an rclpy node in the
robot's namespace, standing in for the simulator (it holds ``alive/sim``).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

import rclpy
import zenoh
from action_msgs.msg import GoalStatusArray
from action_msgs.srv import CancelGoal
from geometry_msgs.msg import PointStamped, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path
from pydantic import BaseModel, ConfigDict, Field
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_action_status_default,
)
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from guide_agent.net.delivery import LIVE_ONLY, reliable_subscriber
from guide_agent.net.transport import decode, undeclare_all
from guide_agent.ros2 import convert
from guide_agent.ros2.markers import plan_markers, route_markers
from guide_agent.ros2.tracking import (
    GOAL_TAKEN_TIMEOUT_S,
    VISITOR_STALE_S,
    Dropped,
    GoalReport,
    GoalTracker,
    VisitorFix,
    VisitorTrack,
)
from guide_msgs.keys import SIM, Keys
from guide_msgs.messages import (
    GestureCancel,
    GestureState,
    GuidanceRequest,
    HumanState,
    Message,
    NavCancel,
    NavGoal,
    NavState,
    PointGesture,
    TaskPlan,
    TaskStatus,
    Utterance,
)
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Phases in which the visitor must be tracked: a stale track is reported then.
TRACKED_PHASES = frozenset({"guiding", "pointing", "checking", "route"})
#: Reliable and volatile, as Nav2's own publishers and subscribers use them.
RELIABLE = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
)
#: AMCL publishes its pose transient-local (a late subscriber gets the last one at once).
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


class BridgeConfig(BaseModel):
    """How the bridge meets the robot (``guide-agent ros2`` options)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    ros_namespace: str = Field("", description="ROS 2 namespace of the robot's topics.")
    map_frame: str = Field("map", min_length=1, description="Frame of every pose in and out.")
    node_name: str = Field("svp_guide_bridge", min_length=1)
    visitor_id: str = Field(
        "visitor", min_length=1, description="Id of the tracked visitor until a request names one."
    )
    rate_hz: float = Field(10.0, gt=0.0, le=100.0, description="NavState rate.")
    goal_timeout_s: float = Field(
        GOAL_TAKEN_TIMEOUT_S, gt=0.0, description="Nav2 takes a goal within this or fails it."
    )
    visitor_stale_s: float = Field(
        VISITOR_STALE_S, gt=0.0, description="No visitor pose this long while guiding: stale."
    )


@dataclass
class _Gesture:
    gesture_id: str
    ends_at_s: float


class Ros2Bridge:
    """Serves one robot's Zenoh keys from a ROS 2 graph until ``stop()``.

    Threads: Zenoh callbacks and the rclpy executor's thread only queue what they get; one bridge
    thread owns all state (the Nav2 goal, the gesture, the visitor's track), decodes, publishes
    both ways and keeps the clocks: NavState at ``rate_hz``, a gesture's end after its hold, the
    goal Nav2 never took, the visitor's track gone stale. Bad input on either side is one log
    line and a dropped message, never a stopped bridge.

    Zenoh in: nav/goal, nav/cancel, gesture/point, gesture/cancel, dialogue/say, dialogue/request,
    task/status, task/plan. Zenoh out: nav/state, gesture/state, perception/human/{visitor}.
    ROS 2 (docs/interfaces.md, "ROS 2"): out goal_pose, point_at, speech, svp/markers, svp/route and
    the cancel_goal service; in amcl_pose, visitor_pose, navigate_to_pose/_action/status.
    """

    def __init__(
        self, *, scenario: Scenario, session: zenoh.Session, keys: Keys, config: BridgeConfig
    ) -> None:
        self.scenario = scenario
        self.session = session
        self.keys = keys
        self.config = config
        self.goals = GoalTracker(taken_timeout_s=config.goal_timeout_s)
        self.visitor = VisitorTrack(frame_id=config.map_frame, stale_s=config.visitor_stale_s)
        self.visitor_id = config.visitor_id
        self._inbox: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._handles: list[Any] = []
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._models: dict[str, type[Message]] = {}
        self._robot: tuple[float, float, float] | None = None  # x, y, yaw
        self._gesture: _Gesture | None = None
        self._phase = "idle"
        self._requesters: dict[str, str] = {}  # request id -> visitor id, until it is served
        self._tracked_since_s = 0.0  # when the phase became one that tracks the visitor
        self._stale_said = False
        self._warned: set[str] = set()
        self._context: Any = None
        self._node: Any = None
        self._executor: Any = None
        self._ros: dict[str, Any] = {}

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """ROS 2 node first (a bad namespace fails before anything is on Zenoh), then the
        Zenoh side and, last, the liveliness token the agent waits for."""
        if self._threads:
            return
        self._start_ros()
        k = self.keys
        self._pubs = {
            "nav_state": self.session.declare_publisher(k.nav_state),
            "gesture_state": self.session.declare_publisher(k.gesture_state),
        }
        self._models = {
            k.nav_goal: NavGoal,
            k.nav_cancel: NavCancel,
            k.gesture_point: PointGesture,
            k.gesture_cancel: GestureCancel,
            k.dialogue_say: Utterance,
            k.dialogue_request: GuidanceRequest,
            k.task_status: TaskStatus,
            k.task_plan: TaskPlan,
        }
        reliable = (k.dialogue_say, k.dialogue_request, k.task_status)
        for key in self._models:
            if key in reliable:  # recover what a link drop lost, never replay history
                handle: Any = reliable_subscriber(
                    self.session, key, self._on_zenoh, config=LIVE_ONLY
                )
            else:
                handle = self.session.declare_subscriber(key, self._on_zenoh)
            self._handles.append(handle)
        loop = threading.Thread(target=self._loop, name="ros2-bridge", daemon=True)
        spin = threading.Thread(target=self._spin, name="ros2-executor", daemon=True)
        self._threads = [loop, spin]
        for t in self._threads:
            t.start()
        self._handles.append(self.session.liveliness().declare_token(k.alive(SIM)))
        log.info(
            "ros2 bridge up: namespace %r, frame %r, robot %s on Zenoh",
            self._node.get_namespace(),
            self.config.map_frame,
            k.robot,
        )

    def stop(self) -> None:
        """Stop both threads, undeclare on Zenoh, destroy the node (the session stays open)."""
        self._stop.set()
        self._inbox.put(("", None))
        if self._executor is not None:
            self._executor.shutdown(timeout_sec=2.0)
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads = []
        undeclare_all(self._handles)
        undeclare_all(list(self._pubs.values()))
        self._pubs = {}
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        if self._context is not None:
            self._context.try_shutdown()
            self._context = None

    def __enter__(self) -> Ros2Bridge:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    # -- ROS 2 side -------------------------------------------------------------------------

    def _start_ros(self) -> None:
        self._context = rclpy.Context()
        # our own SIGINT/SIGTERM handling (guide_agent.signals), not rclpy's
        rclpy.init(args=[], context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self._node = rclpy.create_node(
                self.config.node_name,
                namespace=self.config.ros_namespace or None,
                context=self._context,
            )
        except Exception as exc:  # an invalid namespace or node name
            self._context.try_shutdown()
            raise ValueError(f"cannot create the ROS 2 node: {exc}") from None
        node = self._node
        self._ros = {
            "goal_pose": node.create_publisher(PoseStamped, "goal_pose", RELIABLE),
            "point_at": node.create_publisher(PointStamped, "point_at", RELIABLE),
            "speech": node.create_publisher(String, "speech", RELIABLE),
            "markers": node.create_publisher(MarkerArray, "svp/markers", LATCHED),
            "route": node.create_publisher(Path, "svp/route", LATCHED),
            "cancel": node.create_client(CancelGoal, "navigate_to_pose/_action/cancel_goal"),
        }
        node.create_subscription(
            PoseWithCovarianceStamped, "amcl_pose", self._queue("amcl"), LATCHED
        )
        node.create_subscription(PoseStamped, "visitor_pose", self._queue("visitor"), RELIABLE)
        node.create_subscription(
            GoalStatusArray,
            "navigate_to_pose/_action/status",
            self._queue("status"),
            qos_profile_action_status_default,
        )
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(node)

    def _queue(self, kind: str) -> Any:
        def enqueue(message: Any) -> None:
            self._inbox.put((kind, (message, time.time())))

        return enqueue

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception as exc:  # the context shut down under it
            if not self._stop.is_set():
                log.exception("ROS 2 executor stopped: %s", exc)

    def topic(self, name: str) -> str:
        """The full name of one of the bridge's topics (for logs and docs)."""
        entity = self._ros[name]
        return str(getattr(entity, "topic_name", None) or getattr(entity, "srv_name", name))

    # -- Zenoh side -------------------------------------------------------------------------

    def _on_zenoh(self, sample: zenoh.Sample) -> None:
        try:
            self._inbox.put(("zenoh", (str(sample.key_expr), sample.payload.to_bytes())))
        except Exception as exc:  # never raise into Zenoh
            log.warning("dropped a sample: %s", exc)

    def _put(self, name: str, message: Message) -> None:
        try:
            self._pubs[name].put(message.to_bytes())
        except Exception as exc:  # a closing session
            log.debug("publish on %s failed: %s", name, exc)

    # -- the bridge thread ------------------------------------------------------------------

    def _loop(self) -> None:
        period_s = 1.0 / self.config.rate_hz
        next_state_s = time.monotonic()
        while not self._stop.is_set():
            timeout = max(0.0, min(next_state_s - time.monotonic(), period_s))
            try:
                kind, item = self._inbox.get(timeout=timeout)
            except queue.Empty:
                kind, item = "", None
            if self._stop.is_set():
                break
            try:
                if kind:
                    self._handle(kind, item)
                self._tick(time.time())
                if time.monotonic() >= next_state_s:
                    next_state_s = time.monotonic() + period_s
                    self._publish_nav_state()
            except Exception:  # the bridge must keep running whatever happens
                log.exception("bridge step failed on %s", kind or "a tick")

    def _handle(self, kind: str, item: Any) -> None:
        if kind == "zenoh":
            key, payload = item
            model = self._models.get(key)
            message = decode(model, payload, key=key) if model is not None else None
            if message is not None:
                self._from_zenoh(message)
        elif kind == "amcl":
            self._on_amcl(*item)
        elif kind == "visitor":
            self._on_visitor(*item)
        elif kind == "status":
            self._report(self.goals.status(convert.goal_statuses(item[0])))
            due = self.goals.cancel_due()
            if due is not None:
                self._cancel_nav2(due)
        elif kind == "cancel_response":
            nav2_id, response = item
            code = int(response.return_code)
            if code != 0:
                log.warning(
                    "Nav2 did not cancel goal %s: %s",
                    nav2_id.hex(),
                    convert.CANCEL_CODES.get(code, f"code {code}"),
                )

    def _from_zenoh(self, message: Message) -> None:
        now_s = time.time()
        if isinstance(message, NavGoal):
            self._ros["goal_pose"].publish(
                convert.pose_stamped(
                    frame_id=self.config.map_frame,
                    now_s=now_s,
                    x=message.x,
                    y=message.y,
                    yaw=message.yaw,
                )
            )
            log.info("goal %s -> goal_pose (%.2f, %.2f)", message.goal_id, message.x, message.y)
            self._report(self.goals.sent(message.goal_id, now_s=now_s))
        elif isinstance(message, NavCancel):
            nav2_id = self.goals.cancel(message.goal_id)
            if nav2_id is not None:
                self._cancel_nav2(nav2_id)
        elif isinstance(message, PointGesture):
            self._point(message, now_s)
        elif isinstance(message, GestureCancel):
            if self._gesture is not None and self._gesture.gesture_id == message.gesture_id:
                self._gesture = None
                self._gesture_state(message.gesture_id, "aborted", "canceled")
        elif isinstance(message, Utterance):
            self._speak(message, now_s)
        elif isinstance(message, GuidanceRequest):  # whose id the tracked person gets once
            self._requesters[message.request_id] = message.visitor_id  # the agent serves it
            while len(self._requesters) > 64:
                del self._requesters[next(iter(self._requesters))]
        elif isinstance(message, TaskStatus):
            visitor_id = self._requesters.pop(message.request_id or "", None)
            if visitor_id is not None and visitor_id != self.visitor_id:
                log.info("tracking visitor_pose as visitor %s", visitor_id)
                self.visitor_id = visitor_id
            if message.phase in TRACKED_PHASES and self._phase not in TRACKED_PHASES:
                self._tracked_since_s = now_s
            self._phase = message.phase
            if message.phase not in TRACKED_PHASES:
                self._stale_said = False
        elif isinstance(message, TaskPlan):
            markers = plan_markers(
                message, scenario=self.scenario, frame_id=self.config.map_frame, now_s=now_s
            )
            if markers is not None:
                self._ros["markers"].publish(markers)

    def _cancel_nav2(self, nav2_id: bytes) -> None:
        client = self._ros["cancel"]
        if not client.service_is_ready():
            log.warning(
                "cannot cancel Nav2 goal %s: %s has no server", nav2_id.hex(), self.topic("cancel")
            )
            return
        future = client.call_async(convert.cancel_request(nav2_id))

        def answered(done: Any) -> None:  # the executor's thread: hand it to the bridge's
            if not done.cancelled() and done.exception() is None and done.result() is not None:
                self._inbox.put(("cancel_response", (nav2_id, done.result())))

        future.add_done_callback(answered)
        log.info("cancel_goal sent for Nav2 goal %s", nav2_id.hex())

    def _point(self, gesture: PointGesture, now_s: float) -> None:
        if self._gesture is not None:
            replaced = f"replaced by gesture {gesture.gesture_id}"
            self._gesture_state(self._gesture.gesture_id, "aborted", replaced)
            self._gesture = None
        self._ros["point_at"].publish(
            convert.point_stamped(
                frame_id=self.config.map_frame, now_s=now_s, x=gesture.x, y=gesture.y, z=gesture.z
            )
        )
        self._gesture = _Gesture(gesture.gesture_id, now_s + gesture.hold_s)
        log.info("point_at %s for %.1f s", gesture.landmark, gesture.hold_s)
        self._gesture_state(gesture.gesture_id, "active")

    def _speak(self, utterance: Utterance, now_s: float) -> None:
        if utterance.text:
            self._ros["speech"].publish(String(data=utterance.text))
        if utterance.act == "route" and utterance.route is not None and utterance.route.path:
            frame, floor_z = self.config.map_frame, self.scenario.floor_z
            points = utterance.route.path
            self._ros["route"].publish(
                convert.path(frame_id=frame, now_s=now_s, points=points, z=floor_z)
            )
            self._ros["markers"].publish(
                route_markers(points, floor_z=floor_z, frame_id=frame, now_s=now_s)
            )

    def _on_amcl(self, message: Any, _: float) -> None:
        frame = message.header.frame_id.lstrip("/")
        p, q = message.pose.pose.position, message.pose.pose.orientation
        if frame != self.config.map_frame:
            self._warn_once(
                f"amcl:{frame}",
                f"amcl_pose in frame {frame!r}, not {self.config.map_frame!r}: dropped",
            )
            return
        yaw = convert.yaw_of(q)
        if not all(math.isfinite(v) for v in (p.x, p.y, yaw)):
            self._warn_once("amcl:nan", "amcl_pose with a non-finite pose: dropped")
            return
        first = self._robot is None
        self._robot = (float(p.x), float(p.y), yaw)
        if first:
            log.info("robot located at (%.2f, %.2f) by amcl_pose", p.x, p.y)
            self._publish_nav_state()

    def _on_visitor(self, message: Any, received_s: float) -> None:
        p = message.pose.position
        stamp_s = convert.seconds_of(message.header.stamp) or received_s
        fix = self.visitor.update(
            frame_id=message.header.frame_id,
            x=p.x,
            y=p.y,
            z=p.z,
            yaw=convert.yaw_of(message.pose.orientation),
            stamp_s=stamp_s,
            now_s=received_s,
        )
        if isinstance(fix, Dropped):
            self._warn_once(f"visitor:{fix.kind}", fix.line)
            return
        if self._stale_said:
            log.info("visitor_pose is back: tracking the visitor again")
            self._stale_said = False
        self._publish_human(fix, stamp_s)

    def _publish_human(self, fix: VisitorFix, stamp_s: float) -> None:
        if fix.eye_height_m is None:
            self._warn_once(
                "eye", "visitor_pose z is no eye height (0.3 to 2.5 m): the agent's default is used"
            )
        state = HumanState(
            visitor_id=self.visitor_id,
            x=fix.x,
            y=fix.y,
            yaw=fix.yaw,
            eye_height_m=fix.eye_height_m,
            speed_mps=fix.speed_mps,
            stamp=stamp_s,
        )
        try:
            self.session.put(self.keys.human(self.visitor_id), state.to_bytes())
        except Exception as exc:  # a closing session
            log.debug("publish of the visitor failed: %s", exc)

    def _tick(self, now_s: float) -> None:
        self._report(self.goals.tick(now_s=now_s))
        if self._gesture is not None and now_s >= self._gesture.ends_at_s:
            self._gesture_state(self._gesture.gesture_id, "succeeded")
            self._gesture = None
        if self._phase in TRACKED_PHASES and not self._stale_said:
            since = max(self.visitor.last_seen_s or 0.0, self._tracked_since_s)
            stale_s = self.config.visitor_stale_s
            if now_s - since >= stale_s:
                log.warning(
                    "visitor_pose: none for %.0f s while %s: the visitor is not tracked; the "
                    "agent re-plans or fails the task once it counts them lost",
                    stale_s,
                    self._phase,
                )
                self._stale_said = True

    def _report(self, report: GoalReport | None) -> None:
        if report is not None:
            self._publish_nav_state()

    def _publish_nav_state(self) -> None:
        if self._robot is None:
            return  # not located yet: the agent waits for the robot's first pose
        x, y, yaw = self._robot
        report = self.goals.report
        state = NavState(
            x=x,
            y=y,
            yaw=yaw,
            goal_id=None if report is None else report.goal_id,
            status=None if report is None else report.status,
            detail="" if report is None else report.detail,
            stamp=time.time(),
        )
        self._put("nav_state", state)

    def _gesture_state(self, gesture_id: str, status: Any, detail: str = "") -> None:
        self._put(
            "gesture_state", GestureState(gesture_id=gesture_id, status=status, detail=detail)
        )

    def _warn_once(self, what: str, line: str) -> None:
        """Bad input from a topic is said once per kind, not at the topic's rate."""
        if what not in self._warned:
            self._warned.add(what)
            log.warning("%s", line)
