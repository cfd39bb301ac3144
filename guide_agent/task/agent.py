"""The guide agent: the behaviour tree of the guiding task, ticked over Zenoh, and the planner
served as the ``guide/{r}/svp/plan`` queryable (``guide-agent run SCENARIO``).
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
from guide_agent.net.bus import Bus
from guide_agent.net.health import PeerWatch
from guide_agent.places import PlaceMatcher
from guide_agent.task.config import AgentConfig
from guide_agent.task.feed import PhaseFeed, StatusLog, TreeFeed
from guide_agent.task.intake import Intake
from guide_agent.task.ledger import ResultLedger
from guide_agent.task.plan_service import PlanService, served_resolutions_m
from guide_agent.task.timings import TimingRing
from guide_agent.task.tree import build_tree, render
from guide_msgs.keys import AGENT, Keys
from guide_msgs.messages import TaskResult, Utterance
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Ticks whose period and duration are kept for benchmarks (over an hour at 20 Hz).
TICKS_TIMED = 100_000
#: Why the requests still owed a result end when the agent stops.
STOPPED = "the agent stopped"


def apology(result: TaskResult) -> Utterance:
    """What the visitor hears when their request ends without the task: the result's reason."""
    reason = result.reason or ""
    text = f"Sorry: {reason}{'' if reason.endswith(('.', '?', '!')) else '.'}"
    return Utterance(request_id=result.request_id, act="apologize", text=text[:2000])


class GuideAgent:
    """The supervisor: tree, tick thread, request intake; it owns the svp/plan queryable and
    the ledger that gives each request its one TaskResult.

    Threads: one tick thread owns the tree and every subscription (polled, never blocking); it
    ticks every ``tick_period_s``, and at once when a request or an answer arrives. One worker
    plans for the tree, another for the queryable (guide_agent/task/plan_service.py), so a slow
    query never delays the task.

    Request policy: a GuidanceRequest's destination is a scenario destination name, or words that
    match one (its title, an alias, a typo: guide_agent/places.py), served as that destination; one
    that matches none (or several) is ``rejected`` at once, the reason naming the closest
    destinations ("unknown destination 'xyz'; did you mean: ...?"); otherwise it waits in a FIFO
    queue of ``queue_size`` requests beside the one in service, and one more is ``rejected`` as
    busy. Every request gets exactly one TaskResult (guide_agent/task/ledger.py): served ones from
    the tree, rejected ones at intake, and whatever is left when the agent stops gets
    ``failed``/``rejected`` with the reason "the agent stopped".

    Peers: the agent watches the liveliness tokens ``guide/{r}/alive/*``. When a watched peer
    (``watched_peers``: the sim and the dialogue) that held its token withdraws it, the task in
    service ends ``failed`` with the reason ("the sim died ...") at the next tick: its motion is
    cancelled, and the robot returns to base unless navigation itself died. Requests taken while a
    watched peer is down fail the same way; once it is back they are served again.
    """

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
        self._plan_executor = PlanWorkers(name="agent-plan")
        self._wake = threading.Event()  # a request, an answer or a peer change: tick now
        self.peers = PeerWatch(
            watch=self.bus.liveliness_watch,
            keys=keys,
            on_change=self._wake.set,
            grace_s={c: g / self.config.time_scale for c, g in self.config.peer_grace_s.items()},
        )
        self.plan_service = PlanService(
            declare=self.bus.queryable,
            keys=keys,
            planner=planner,
            resolutions_m=served_resolutions_m(scenario, self.config.params),
            plan_timeout_s=self.config.plan_timeout_s,
        )
        self.ledger = ResultLedger(
            send=lambda r: self.bus.put(keys.task_result, r),
            apologize=lambda r: self.bus.put(keys.dialogue_say, apology(r)),
            path=ledger_path,
        )
        self.intake = Intake(
            capacity=self.config.queue_size,
            ledger=self.ledger,
            places=PlaceMatcher.from_scenario(scenario),  # what visitors call destinations
        )
        self._namespace = f"/guide_agent_{uuid.uuid4().hex[:8]}"
        self.ctx = TaskContext(
            port=self.bus,
            scenario=scenario,
            planner=planner,
            executor=self._plan_executor,
            namespace=self._namespace,
            report=self.ledger.report,
            phase_changed=lambda: self.phase_feed.update(),
            time_scale=self.config.time_scale,
            guide_model=self.config.guide_model,
            params=self.config.params,
            peers=self.peers,
            navigation_peer=self.config.navigation_peer,
        )
        self.root = build_tree(config=self.config, queue=self.intake)
        self.tree = py_trees.trees.BehaviourTree(self.root)
        # the per-tick chores, as py_trees_ros does them: before, pull Zenoh and take in new
        # requests; after, log what changed, publish the phase and the tree
        self.tree.add_pre_tick_handler(lambda _tree: self._before_tick())
        self.tree.add_post_tick_handler(lambda _tree: self._after_tick())
        self.tree.visitors.append(StatusLog())
        # the context reaches every behaviour here (py_trees_ros hands its node the same way);
        # no timeout: it only attaches blackboard clients, and a timeout needs the main thread
        self.tree.setup(ctx=self.ctx)
        # the tree as it ticks, for operators (task/tree, rate-limited)
        self.tree_feed = TreeFeed(
            root=self.root, publish=lambda t: self.bus.put(self.keys.task_tree, t)
        )
        self.phase_feed = PhaseFeed(
            root=self.root,
            namespace=self._namespace,
            in_service=lambda: self.ledger.in_service,
            publish=lambda status: self.bus.put(self.keys.task_status, status),
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: wall seconds between consecutive tick starts and tick durations (for benchmarks)
        self.tick_periods_s = TimingRing(TICKS_TIMED)
        self.tick_durations_s = TimingRing(TICKS_TIMED)

    @property
    def results(self) -> deque[TaskResult]:
        """The latest results published (bounded: the agent runs for days)."""
        return self.ledger.results

    # --- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Declare subscriptions, the queryable and the liveliness token; start ticking."""
        if self._thread is not None:
            return
        self.bus.open(on_arrival=self._wake.set)  # a request or an answer: tick now
        recovered = self.ledger.recover()  # requests a previous run died serving
        if recovered:
            log.warning("answered %d request(s) left by a previous run: failed", recovered)
        self.plan_service.start()
        self.peers.start()
        self.bus.announce(AGENT)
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
        try:
            self.root.stop(Status.INVALID)  # pre-empts running behaviours: NavCancel etc.
        except Exception:
            log.exception("stopping the tree")
        answered = self._answer_what_is_owed()
        self.plan_service.close()
        self.peers.stop()
        self._plan_executor.shutdown(wait=False, cancel_futures=True)
        if answered and self.config.stop_linger_s > 0:
            # the results just said live only in this process's publisher caches: a screen
            # whose link is down right now recovers them when it is back, if we are still here.
            # Meanwhile the agent is gone for its peers and hears no request: one sent now
            # stays in its sender's cache for the next agent, which serves it
            self.bus.withdraw()
            answered += self._answer_what_is_owed()  # heard before the withdrawal
            assert self.bus.requests is not None
            self.bus.requests.close()
            log.info(
                "keeping the session %.1f s for the %d result(s) the stop said",
                self.config.stop_linger_s,
                answered,
            )
            time.sleep(self.config.stop_linger_s)
        self.bus.close()
        self.ledger.close()

    def _answer_what_is_owed(self) -> int:
        """End the task in service and reject every request waiting or just heard, each with
        "the agent stopped"; how many results that said."""
        said = int(self.ledger.end_service(STOPPED))
        assert self.bus.requests is not None
        arrived = [r for r in self.bus.requests.drain() if self.ledger.accept(r)]
        said += len(self.intake) + len(arrived)
        self.intake.reject_all(STOPPED)
        for request in arrived:
            self.ledger.reject(request, STOPPED)
        return said

    def __enter__(self) -> GuideAgent:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    def tree_text(self) -> str:
        return render(self.root)

    # --- the tick ---------------------------------------------------------------------------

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
        """One tick of the tree, with its chores before and after (its tick handlers). An
        exception anywhere ends the task in service ``failed``, never the agent."""
        try:
            self.tree.tick()
        except Exception as exc:
            log.exception("tick failed")
            try:
                self.root.stop(Status.INVALID)
            except Exception:
                log.exception("stopping the tree after a failed tick")
            # a request the tree took in this very tick is in service too (the intake told
            # the ledger when it was taken): it does not vanish with the tick
            self.ledger.end_service(f"internal error: {type(exc).__name__}: {exc}"[:500])

    def _before_tick(self) -> None:
        """Pull everything Zenoh brought since the last tick; take in new requests."""
        self.bus.poll()
        assert self.bus.requests is not None
        self.intake.admit(self.bus.requests.drain())

    def _after_tick(self) -> None:
        """Close a task that ended without a result; publish the phase and the tree (the
        status log, a visitor, has run already)."""
        if self.root.status != Status.RUNNING:  # the whole tree ended: nothing is in service
            self.ledger.serve(None)
        self.phase_feed.update()
        self.tree_feed.update(self.ledger.in_service)
