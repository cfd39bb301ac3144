"""The kiosk's Zenoh side: it plays the dialogue's part for the agent and listens to the
robot for the operator.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any, TypeVar

import zenoh
from pydantic import BaseModel

from guide_agent.kiosk.desk import Desk
from guide_agent.kiosk.watch import Watch
from guide_agent.net.delivery import LIVE_ONLY, reliable_publisher, reliable_subscriber
from guide_agent.net.transport import decode, undeclare_all
from guide_msgs.keys import AGENT, DIALOGUE, KIOSK, Keys
from guide_msgs.messages import (
    GuidanceRequest,
    HumanState,
    Message,
    NavState,
    TaskPlan,
    TaskResult,
    TaskStatus,
    TaskTree,
    Utterance,
    VisitorAnswer,
)

log = logging.getLogger(__name__)

M = TypeVar("M", bound=BaseModel)


class Bridge:
    """Zenoh in and out for one desk and one watch.

    Publishes GuidanceRequest on ``dialogue/request`` and VisitorAnswer on ``dialogue/answer``;
    subscribes to ``dialogue/say``, ``task/status``, ``task/result`` (for the desk and the
    operator) and to ``dialogue/request``, ``dialogue/answer``, ``task/plan``, ``task/tree``,
    ``nav/state``, ``perception/human/*`` and the liveliness tokens ``alive/*`` (for the operator).
    Holds the tokens ``alive/dialogue`` (the agent watches its dialogue: while the kiosk runs,
    its visitors' tasks go on, whether their pages are open or not) and ``alive/kiosk``.

    Delivery (docs/interfaces.md): requests and answers go out through AdvancedPublishers and the
    robot's words, phases and results come in through AdvancedSubscribers
    (guide_agent/net/delivery.py; live only: no history from before the kiosk started), so a link
    that drops for a few seconds loses none of them; what only the operator sees comes through plain
    subscribers.

    Zenoh callbacks run on Zenoh's threads: each decodes its sample (a malformed one is logged
    and dropped) and hands the message to the event loop with ``call_soon_threadsafe``, where the
    desk and the watch live.
    """

    def __init__(
        self,
        *,
        session: zenoh.Session,
        keys: Keys,
        loop: asyncio.AbstractEventLoop,
    ) -> None:
        self.session = session
        self.keys = keys
        self.loop = loop
        self.desk: Desk | None = None
        self.watch: Watch | None = None
        self.agent_alive = False
        self._handles: list[Any] = []
        self._pubs: dict[str, Any] = {}  # AdvancedPublishers

    def start(self, *, desk: Desk, watch: Watch) -> None:
        """Declare everything; what is heard goes to ``desk`` and ``watch`` on the loop."""
        self.desk, self.watch = desk, watch
        k, s = self.keys, self.session
        for key in (k.dialogue_request, k.dialogue_answer):
            self._pubs[key] = reliable_publisher(s, key)
        d, w = desk, watch
        self._on(k.dialogue_say, Utterance, d.heard_say, w.heard_say, reliable=True)
        self._on(k.task_status, TaskStatus, d.heard_status, w.heard_status, reliable=True)
        self._on(k.task_result, TaskResult, d.heard_result, w.heard_result, reliable=True)
        # other dialogues' requests and answers; the kiosk's own reach the watch as they go
        # out (in order: a callback thread might otherwise run after the agent's reply's)
        remote = zenoh.Locality.REMOTE
        self._on(k.dialogue_request, GuidanceRequest, w.heard_request, origin=remote)
        self._on(k.dialogue_answer, VisitorAnswer, w.heard_answer, origin=remote)
        self._on(k.task_plan, TaskPlan, w.heard_plan)
        self._on(k.task_tree, TaskTree, w.heard_tree)
        self._on(k.nav_state, NavState, w.heard_nav)
        self._on(k.humans, HumanState, w.heard_human)
        self._handles.append(
            s.liveliness().declare_subscriber(k.alive_any, self._on_token, history=True)
        )
        # tokens last: a peer that sees them knows the subscribers above (Zenoh keeps order)
        for component in (DIALOGUE, KIOSK):
            self._handles.append(s.liveliness().declare_token(k.alive(component)))

    def stop(self) -> None:
        undeclare_all(self._handles)
        for pub in self._pubs.values():
            try:
                pub.undeclare()
            except Exception as exc:  # a closed session: nothing left to undeclare
                log.debug("undeclare failed: %s", exc)
        self._pubs.clear()

    # --- out ------------------------------------------------------------------------------------

    def ready(self) -> bool:
        """The agent holds its token (a request put a moment before its subscriber is known
        still reaches it, from the publisher's cache)."""
        return self.agent_alive

    def send_request(self, request: GuidanceRequest) -> None:
        if self.watch is not None:
            self.watch.heard_request(request)
        self._put(self.keys.dialogue_request, request)

    def send_answer(self, answer: VisitorAnswer) -> None:
        if self.watch is not None:
            self.watch.heard_answer(answer)
        self._put(self.keys.dialogue_answer, answer)

    def _put(self, key: str, message: Message) -> None:
        self._pubs[key].put(message.to_bytes())

    # --- in -------------------------------------------------------------------------------------

    def _on(
        self,
        key: str,
        model: type[M],
        *handlers: Callable[[M], None],
        origin: zenoh.Locality = zenoh.Locality.ANY,
        reliable: bool = False,
    ) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = decode(model, sample.payload.to_bytes(), key=str(sample.key_expr))
                log.debug("heard %s on %s", model.__name__, key)
                if msg is not None:
                    for handler in handlers:
                        self._call(handler, msg)
            except Exception:  # never raise into Zenoh
                log.exception("handling a sample on %s", key)

        sub: Any
        if reliable:
            sub = reliable_subscriber(self.session, key, on_sample, config=LIVE_ONLY)
        else:
            sub = self.session.declare_subscriber(key, on_sample, allowed_origin=origin)
        self._handles.append(sub)

    def _call(self, fn: Callable[..., None], *args: object) -> None:
        try:
            self.loop.call_soon_threadsafe(self._guarded, fn, *args)
        except RuntimeError:  # the loop is closed: the server is going down
            pass

    @staticmethod
    def _guarded(fn: Callable[..., None], *args: object) -> None:
        try:
            fn(*args)
        except Exception:
            log.exception("kiosk handler %s", getattr(fn, "__qualname__", fn))

    def _on_token(self, sample: zenoh.Sample) -> None:
        component = str(sample.key_expr).rsplit("/", 1)[-1]
        alive = sample.kind == zenoh.SampleKind.PUT
        self._call(self._peer, component, alive)

    def _peer(self, component: str, alive: bool) -> None:
        if self.watch is not None:
            self.watch.peer(component, alive)
        if component == AGENT:
            was, self.agent_alive = self.agent_alive, alive
            if was and not alive and self.desk is not None:
                self.desk.agent_down()
