"""The simulated world on Zenoh: subscriptions in, the step thread, publications out."""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Any

import zenoh

from guide_agent.net.delivery import LIVE_ONLY, reliable_subscriber
from guide_agent.net.transport import decode, undeclare_all
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.world import INCOMING_TYPES, Incoming, Outgoing, SimWorld, Topic
from guide_msgs.keys import SIM, Keys
from guide_msgs.messages import (
    GestureCancel,
    GuidanceRequest,
    HumanState,
    Message,
    NavCancel,
    NavGoal,
    NavState,
    PointGesture,
    TaskResult,
    Utterance,
)
from svp.navgrid import NavGrid
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Loop period used to react to commands between publications (wall seconds).
_MAX_STEP_WALL_S = 0.05


class World:
    """Serves one ``SimWorld`` over a Zenoh session until ``stop()``.

    Bad configuration (unknown preset, a start off the grid) is a one-line ValueError here,
    before anything is declared on the session.

    Every Zenoh callback only queues the raw sample, so a path search never runs on a Zenoh
    thread; one step thread decodes it, steps the pure world (``world.SimWorld``) by the wall time
    since the last step times ``time_scale``, feeds it the message and publishes what it says. A
    lock serialises the world between that thread and readers of ``snapshot()``.

    Keys (``guide_msgs.keys``): subscribes to nav/goal, nav/cancel, gesture/point,
    gesture/cancel, dialogue/say, dialogue/request and task/result; publishes
    perception/human/{visitor}, nav/state and gesture/state; holds alive/sim.
    """

    def __init__(
        self,
        *,
        scenario: Scenario,
        session: zenoh.Session,
        keys: Keys,
        config: WorldConfig,
        navgrid: NavGrid | None = None,
    ) -> None:
        self.sim = SimWorld(scenario=scenario, config=config, navgrid=navgrid)
        self.scenario = scenario
        self.session = session
        self.keys = keys
        self.config = config
        self.navgrid = self.sim.navgrid
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._handles: list[Any] = []
        self._models: dict[str, type[Message]] = {}
        self._pubs: dict[Topic, zenoh.Publisher] = {}
        self._lock = threading.Lock()  # serialises the world: step thread vs snapshot readers

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Declare publishers, subscribers and the liveliness token; start the step thread."""
        if self._thread is not None:
            return
        k = self.keys
        self._pubs = {
            "human": self.session.declare_publisher(k.human(self.config.visitor_id)),
            "nav_state": self.session.declare_publisher(k.nav_state),
            "gesture_state": self.session.declare_publisher(k.gesture_state),
        }
        self._models = self._subscriptions()
        reliable = (k.dialogue_say, k.dialogue_request, k.task_result)
        for key in self._models:
            if key in reliable:  # published reliably: recover what a link drop lost, but
                # never replay history (the world reacts only to what happens from now on)
                handle: Any = reliable_subscriber(
                    self.session, key, self._on_sample, config=LIVE_ONLY
                )
            else:
                handle = self.session.declare_subscriber(key, self._on_sample)
            self._handles.append(handle)
        self._handles.append(self.session.liveliness().declare_token(k.alive(SIM)))
        self._thread = threading.Thread(target=self._loop, name="sim-world", daemon=True)
        self._thread.start()
        robot, visitor = self.sim.robot, self.sim.visitor
        log.info(
            "sim up: robot at (%.2f, %.2f), visitor %s at (%.2f, %.2f), eye %.2f m, %.2f m/s, "
            "follow %s, time x%g",
            *robot.xy,
            self.config.visitor_id,
            *visitor.xy,
            self.sim.eye_height_m,
            visitor.speed_mps,
            self.config.follow,
            self.config.time_scale,
        )

    def stop(self) -> None:
        """Stop the step thread and undeclare everything (the session stays open)."""
        self._stop.set()
        self._inbox.put(("", b""))  # wake the loop
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        undeclare_all(self._handles)
        for pub in self._pubs.values():
            try:
                pub.undeclare()
            except Exception as exc:
                log.debug("undeclare failed: %s", exc)
        self._pubs = {}

    def __enter__(self) -> World:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    def snapshot(self) -> dict[str, Any]:
        """Positions and modes right now (a copy, safe from any thread)."""
        with self._lock:
            return self.sim.snapshot()

    # -- Zenoh side -------------------------------------------------------------------------

    def _subscriptions(self) -> dict[str, type[Message]]:
        """What the world listens to: key -> message model."""
        k = self.keys
        return {
            k.nav_goal: NavGoal,
            k.nav_cancel: NavCancel,
            k.gesture_point: PointGesture,
            k.gesture_cancel: GestureCancel,
            k.dialogue_say: Utterance,
            k.dialogue_request: GuidanceRequest,
            k.task_result: TaskResult,
        }

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self._inbox.put((str(sample.key_expr), sample.payload.to_bytes()))
        except Exception as exc:  # never let a callback raise into Zenoh
            log.warning("dropped a sample: %s", exc)

    def _loop(self) -> None:
        scale = self.config.time_scale
        last_wall = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                until_wall_s = self.sim.until_states_s / scale
            timeout = max(0.0, min(until_wall_s, _MAX_STEP_WALL_S))
            try:
                key, payload = self._inbox.get(timeout=timeout)
            except queue.Empty:
                key, payload = "", b""
            if self._stop.is_set():
                break
            now = time.monotonic()
            stamp = time.time()  # the instant these states hold, however late they go out
            try:
                message = self._decode(key, payload) if key else None
                with self._lock:
                    out = self.sim.step((now - last_wall) * scale)
                    last_wall = now
                    if message is not None:
                        out += self.sim.handle(message)
                self._publish(out, stamp=stamp)
            except Exception:  # the world must keep running whatever happens
                log.exception("sim step failed")

    def _decode(self, key: str, payload: bytes) -> Incoming | None:
        log.debug("got %d bytes on %s", len(payload), key)
        model = self._models.get(key)
        if model is None:
            return None
        message = decode(model, payload, key=key)
        return message if isinstance(message, INCOMING_TYPES) else None

    def _publish(self, out: list[Outgoing], *, stamp: float) -> None:
        """Publish what a step produced; states carry ``stamp``, the wall time of that step,
        not of their sending (a thread held up between the two would skew their motion)."""
        for item in out:
            pub = self._pubs.get(item.topic)
            if pub is None:
                continue
            message: Message = item.message
            if isinstance(message, HumanState | NavState):
                message = message.model_copy(update={"stamp": stamp})
            try:
                pub.put(message.to_bytes())
            except Exception as exc:  # a closing session
                log.debug("publish failed: %s", exc)
