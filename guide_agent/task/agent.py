"""The guide agent: the behaviour tree of the guiding task, ticked over Zenoh, and the planner
served as the ``guide/{r}/svp/plan`` queryable (``guide-agent run SCENARIO``).

Threads: one tick thread owns the tree and every subscription (polled, never blocking); it
ticks every ``tick_period_s``, and at once when a request or an answer arrives. One worker
plans for the tree, another for the queryable (guide_agent/task/plan_service.py), so a slow query
never delays the task.

Request policy: a GuidanceRequest's destination is a scenario destination name, or words that
match one (its title, an alias, a typo: guide_agent/places.py), served as that destination; one
that matches none (or several) is ``rejected`` at once, the reason naming the closest
destinations ("unknown destination 'xyz'; did you mean: ...?"); otherwise it waits in a FIFO
queue of ``queue_size`` requests beside the one in service, and one more is ``rejected`` as
busy. Every request gets exactly one TaskResult (guide_agent/task/ledger.py): served ones from the
tree, rejected ones at intake, and whatever is left when the agent stops gets
``failed``/``rejected`` with the reason "the agent stopped".

Peers: the agent watches the liveliness tokens ``guide/{r}/alive/*``. When a watched peer
(``watched_peers``: the sim and the dialogue) that held its token withdraws it, the task in
service ends ``failed`` with the reason ("the sim died ...") at the next tick: its motion is
cancelled, and the robot returns to base unless navigation itself died. Requests taken while a
watched peer is down fail the same way; once it is back they are served again.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections import deque
from pathlib import Path

import py_trees
import zenoh
from py_trees.common import Status

from behaviours.base import PlannerApi, TaskContext
from behaviours.planning import PlanWorkers
from behaviours.task import Check
from guide_agent.net.bus import Bus
from guide_agent.net.health import PeerWatch
from guide_agent.places import PlaceMatcher
from guide_agent.task.config import AgentConfig
from guide_agent.task.feed import TreeFeed
from guide_agent.task.intake import RequestQueue
from guide_agent.task.ledger import ResultLedger
from guide_agent.task.plan_service import PlanService, served_resolutions_m
from guide_agent.task.tree import build_tree, render
from guide_msgs.keys import AGENT, Keys
from guide_msgs.messages import GuidanceRequest, TaskResult, TaskStatus, Utterance
from svp.scenario import Scenario

log = logging.getLogger(__name__)


class GuideAgent:
    """The supervisor: tree, tick thread, request intake; it owns the svp/plan queryable and
    the ledger that gives each request its one TaskResult."""

    def __init__(
        self,
        *,
        scenario: Scenario,
        session: zenoh.Session,
        keys: Keys,
        planner: PlannerApi,
        config: AgentConfig | None = None,
        ledger_path: Path | None = None,
    ) -> None:
        """``ledger_path``: the sqlite file of the result ledger, so results survive a restart
        (None: in memory; ``guide-agent run`` always gives one)."""
        self.scenario = scenario
        self.session = session
        self.keys = keys
        self.planner = planner
        self.config = config or AgentConfig()
        self.bus = Bus(session=session, keys=keys)
        self.queue = RequestQueue(self.config.queue_size)
        self.places = PlaceMatcher.from_scenario(scenario)  # what visitors call destinations
        self._plan_executor = PlanWorkers(name="agent-plan")
        self._wake = threading.Event()  # a request, an answer or a peer change: tick now
        self.peers = PeerWatch(
            session=session,
            keys=keys,
            on_change=self._wake.set,
            grace_s={c: g / self.config.time_scale for c, g in self.config.peer_grace_s.items()},
        )
        self.plan_service = PlanService(
            session=session,
            keys=keys,
            planner=planner,
            resolutions_m=served_resolutions_m(scenario, self.config.params),
            plan_timeout_s=self.config.plan_timeout_s,
        )
        self.ledger = ResultLedger(
            send=self._send_result, apologize=self._apologize, path=ledger_path
        )
        self._namespace = f"/guide_agent_{uuid.uuid4().hex[:8]}"
        self.ctx = TaskContext(
            port=self.bus,
            scenario=scenario,
            planner=planner,
            executor=self._plan_executor,
            namespace=self._namespace,
            report=self._report,
            phase_changed=self._publish_phase,
            time_scale=self.config.time_scale,
            guide_model=self.config.guide_model,
            params=self.config.params,
            peers=self.peers,
            navigation_peer=self.config.navigation_peer,
        )
        self.root = build_tree(config=self.config, queue=self.queue)
        self.tree = py_trees.trees.BehaviourTree(self.root)
        # the context reaches every behaviour here (py_trees_ros hands its node the same way);
        # no timeout: it only attaches blackboard clients, and a timeout needs the main thread
        self.tree.setup(ctx=self.ctx)
        # the tree as it ticks, for operators (task/tree, rate-limited)
        self.tree_feed = TreeFeed(
            root=self.root, publish=lambda t: self.bus.put(self.keys.task_tree, t)
        )
        self._bb = py_trees.blackboard.Client(name="agent", namespace=self._namespace)
        for key in ("request", "phase", "phase_detail"):
            self._bb.register_key(key=key, access=py_trees.common.Access.READ)
        self._in_service: GuidanceRequest | None = None
        self._reported = False
        self._last_phase: tuple[str | None, str] | None = None
        self._statuses: dict[str, Status] = {}
        self._stop = threading.Event()
        self._wake_subs: list[zenoh.Subscriber[None]] = []
        self._thread: threading.Thread | None = None
        self._token: zenoh.LivelinessToken | None = None
        #: wall seconds between consecutive tick starts and tick durations (for benchmarks)
        self.tick_periods_s: deque[float] = deque(maxlen=100_000)
        self.tick_durations_s: deque[float] = deque(maxlen=100_000)

    @property
    def results(self) -> deque[TaskResult]:
        """The latest results published (bounded: the agent runs for days)."""
        return self.ledger.results

    # --- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Declare subscriptions, the queryable and the liveliness token; start ticking."""
        if self._thread is not None:
            return
        self.bus.open()
        recovered = self.ledger.recover()  # requests a previous run died serving
        if recovered:
            log.warning("answered %d request(s) left by a previous run: failed", recovered)
        for key in (self.keys.dialogue_request, self.keys.dialogue_answer):
            self._wake_subs.append(self.session.declare_subscriber(key, self._on_wake))
        self.plan_service.start()
        self.peers.start()
        self._token = self.session.liveliness().declare_token(self.keys.alive(AGENT))
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="agent-tick", daemon=True)
        self._thread.start()
        log.info("guide agent for %s serving %s", self.scenario.name, self.keys.prefix)

    def stop(self) -> None:
        """Stop ticking (cancelling any motion), answer what is left, release Zenoh resources."""
        if self._thread is None:
            return
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=5.0)
        self._thread = None
        for sub in self._wake_subs:
            sub.undeclare()
        self._wake_subs.clear()
        try:
            self.root.stop(Status.INVALID)  # pre-empts running behaviours: NavCancel etc.
        except Exception:
            log.exception("stopping the tree")
        if self._in_service is not None and not self._reported:
            self.ledger.finish(
                TaskResult(
                    request_id=self._in_service.request_id,
                    outcome="failed",
                    reason="the agent stopped",
                ),
                apologize=True,
            )
        assert self.bus.requests is not None
        arrived = [r for r in self.bus.requests.drain() if self.ledger.accept(r)]
        for request in [*self.queue.drain(), *arrived]:
            self.ledger.reject(request, "the agent stopped")
        self.plan_service.close()
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self.peers.stop()
        self._plan_executor.shutdown(wait=False, cancel_futures=True)
        self.bus.close()
        self.ledger.close()

    def __enter__(self) -> GuideAgent:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    def tree_text(self) -> str:
        return render(self.root)

    # --- the tick ---------------------------------------------------------------------------

    def _on_wake(self, _sample: zenoh.Sample) -> None:
        """Zenoh thread: a request or an answer should not wait for the next tick."""
        self._wake.set()

    def _loop(self) -> None:
        period = self.config.tick_period_s
        last_start: float | None = None
        next_at = time.monotonic()
        while not self._stop.is_set():
            start = time.monotonic()
            if last_start is not None:
                self.tick_periods_s.append(start - last_start)
            last_start = start
            self.tick_once()
            self.tick_durations_s.append(time.monotonic() - start)
            next_at = max(next_at + period, time.monotonic())
            if self._wake.wait(max(0.0, next_at - time.monotonic())):
                self._wake.clear()
                next_at = time.monotonic()  # the early tick restarts the period

    def tick_once(self) -> None:
        """One tick: pull Zenoh, take new requests, tick the tree, publish phase changes.
        An exception anywhere ends the task in service ``failed``, never the agent."""
        try:
            self.bus.poll()
            self._intake()
            self.tree.tick()
            self._log_status_changes()
            self._follow_service()
            self._publish_phase()
            self.tree_feed.update(self._in_service.request_id if self._in_service else None)
        except Exception as exc:
            log.exception("tick failed")
            try:
                # a request the tree took in this very tick is in service too: it must not
                # vanish with the tick (the safety net below runs only after a tick succeeds)
                current = self._current_request()
                if current is not None and current is not self._in_service:
                    self._switch_service(current)
            except Exception:
                log.exception("finding the request in service after a failed tick")
            try:
                self.root.stop(Status.INVALID)
            except Exception:
                log.exception("stopping the tree after a failed tick")
            if self._in_service is not None and not self._reported:
                reason = f"internal error: {type(exc).__name__}: {exc}".splitlines()[0][:500]
                self.ledger.finish(
                    TaskResult(
                        request_id=self._in_service.request_id, outcome="failed", reason=reason
                    ),
                    apologize=True,
                )
            self._in_service = None

    def _intake(self) -> None:
        assert self.bus.requests is not None
        for request in self.bus.requests.drain():
            if not self.ledger.accept(request):
                continue  # one the ledger already knows: it has (or will have) its result
            resolved = self._resolve_destination(request)
            if resolved is None:
                continue
            request = resolved
            # an idle robot takes the first request out of the queue at this very tick
            idle_slot = 1 if self._current_request() is None else 0
            if len(self.queue) >= self.queue.capacity + idle_slot:
                self.ledger.reject(request, f"busy: {len(self.queue)} request(s) already waiting")
                continue
            self.queue.push(request)
            log.info("queued %s (%d waiting)", request.request_id, len(self.queue))

    def _resolve_destination(self, request: GuidanceRequest) -> GuidanceRequest | None:
        """The request with its destination as a scenario destination name: a name as it is,
        other words matched to the title and aliases (guide_agent/places.py). None when they
        match no destination well enough, or several: then it is rejected, with the closest."""
        match = self.places.match(request.destination)
        if match.destination is None:
            self.ledger.reject(request, match.reason())
            return None
        if match.destination == request.destination:
            return request
        best = match.best
        log.info(
            "request %s: %r taken as destination %s (%s, matched %r, score %.0f)",
            request.request_id,
            request.destination,
            match.destination,
            best.spoken if best else "",
            best.word if best else "",
            best.score if best else 0.0,
        )
        return request.model_copy(update={"destination": match.destination})

    def _apologize(self, result: TaskResult) -> None:
        """The visitor hears why their request ends (the ledger calls this before ``result``)."""
        reason = result.reason or ""
        self.bus.put(
            self.keys.dialogue_say,
            Utterance(
                request_id=result.request_id,
                act="apologize",
                text=f"Sorry: {reason}{'' if reason.endswith(('.', '?', '!')) else '.'}"[:2000],
            ),
        )

    def _send_result(self, result: TaskResult) -> None:
        self.bus.put(self.keys.task_result, result)

    def _report(self, result: TaskResult) -> None:
        """The tree's one result for the request in service; a second one is a bug, dropped."""
        current = self._current_request()
        if current is None or current.request_id != result.request_id:
            log.error("result for %s does not match the request in service", result.request_id)
            return
        if self._in_service is not current:
            self._switch_service(current)
        if self._reported:
            log.error("second result for %s dropped", result.request_id)
            return
        self._reported = True
        self.ledger.finish(result)

    def _current_request(self) -> GuidanceRequest | None:
        try:
            request: GuidanceRequest | None = self._bb.get("request")
        except KeyError:
            return None
        return request

    def _switch_service(self, request: GuidanceRequest | None) -> None:
        if self._in_service is not None and not self._reported:
            self.ledger.finish(
                TaskResult(
                    request_id=self._in_service.request_id,
                    outcome="failed",
                    reason="internal error: the task ended without a result",
                )
            )
        self._in_service, self._reported = request, False

    def _follow_service(self) -> None:
        """Safety net for exactly-once: a task that ends without a result gets ``failed``."""
        current = self._current_request()
        if current is not None and current is not self._in_service:
            self._switch_service(current)
        if self.root.status != Status.RUNNING and self._in_service is not None:
            self._switch_service(None)

    def _publish_phase(self) -> None:
        try:
            phase = self._bb.get("phase") or "idle"
            detail = self._bb.get("phase_detail") or ""
        except KeyError:
            return
        request = self._current_request()
        request_id = request.request_id if request is not None and phase != "idle" else None
        if (request_id, phase) == self._last_phase:
            return
        self._last_phase = (request_id, phase)
        status = TaskStatus(
            request_id=request_id, phase=phase, detail=detail, tree=self.tree_text()
        )
        self.bus.put(self.keys.task_status, status)
        log.info(
            "phase %s%s%s",
            phase,
            f" [{request_id}]" if request_id else "",
            f": {detail}" if detail else "",
        )

    def _log_status_changes(self) -> None:
        for node in self.root.iterate():
            previous = self._statuses.get(node.name + str(node.id))
            if previous == node.status:
                continue
            self._statuses[node.name + str(node.id)] = node.status
            if node.status in (Status.SUCCESS, Status.FAILURE) and previous is not None:
                # a failed Check only means a step is skipped or taken: not news
                news = node.status == Status.FAILURE and not isinstance(node, Check)
                level = logging.INFO if news else logging.DEBUG
                log.log(
                    level,
                    "%s: %s -> %s%s",
                    node.name,
                    previous.name,
                    node.status.name,
                    f" ({node.feedback_message})" if node.feedback_message else "",
                )
