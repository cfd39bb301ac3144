"""The guide agent: the behaviour tree of the guiding task, ticked over Zenoh, and the planner
served as the ``guide/{r}/svp/plan`` queryable (``guide-agent run SCENARIO``).

Threads: one tick thread owns the tree and every subscription (polled, never blocking); it
ticks every ``tick_period_s``, and at once when a request or an answer arrives. One worker
plans for the tree, another for the queryable, so a slow query never delays the task.

Request policy: a GuidanceRequest's destination is a scenario destination name, or words that
match one (its title, an alias, a typo: guide_agent/places.py), served as that destination; one
that matches none (or several) is ``rejected`` at once, the reason naming the closest
destinations ("unknown destination 'xyz'; did you mean: ...?"); otherwise it waits in a FIFO
queue of ``queue_size`` requests beside the one in service, and one more is ``rejected`` as
busy. Every request gets exactly one TaskResult: served ones from the tree,
rejected ones at intake, and whatever is left when the agent stops gets ``failed``/``rejected``
with the reason "the agent stopped".

Peers: the agent watches the liveliness tokens ``guide/{r}/alive/*``. When a watched peer
(``watched_peers``: the sim and the dialogue) that held its token withdraws it, the task in
service ends ``failed`` with the reason ("the sim died ...") at the next tick: its motion is
cancelled, and the robot returns to base unless navigation itself died. Requests taken while a
watched peer is down fail the same way; once it is back they are served again.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
import uuid
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FuturesTimeout
from pathlib import Path

import py_trees
import zenoh
from py_trees.common import Status
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from behaviours.base import PlannerApi, TaskContext
from behaviours.planning import PlanWorkers
from behaviours.task import Check, RequestQueue
from behaviours.zenoh_io import Bus
from guide_agent.health import PeerWatch
from guide_agent.places import PlaceMatcher
from guide_agent.signals import stop_on_signals
from guide_agent.transport import DEFAULT_LISTEN, one_line
from guide_agent.tree import build_tree, render
from guide_msgs.keys import AGENT, DIALOGUE, SIM, Keys
from guide_msgs.messages import GuidanceRequest, TaskResult, TaskStatus, Utterance
from svp.errors import SvpError, condense
from svp.models import GuideModel, PlannerParams, PlanRequest
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Queries waiting for the planner beyond this many are answered "busy" at once.
MAX_PENDING_QUERIES = 32


class AgentConfig(BaseModel):
    """Every wait of the agent, with its default. World seconds are divided by ``time_scale``;
    the planner's timeout is compute time and is not. Defaults marked (F) are those of the
    supervisor the paper's authors used (FACTS.md).

    Request policy (docs/RELIABILITY.md): requests are served one at a time in arrival order;
    at most ``queue_size`` wait beside the one in service and any more are answered
    ``rejected`` with a reason starting "busy"; a destination that is no destination name
    and matches none by its words is ``rejected`` at once, with the closest ones.
    Each request gets exactly one TaskResult, also when the agent stops (then ``failed`` for
    the one in service, ``rejected`` for those waiting, reason "the agent stopped").
    A planner call that overruns ``plan_timeout_s`` fails its task and is abandoned to its
    own thread, so the next task plans at once."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    time_scale: float = Field(1.0, gt=0.0, le=1000.0, description="World s per wall s.")
    tick_period_s: float = Field(0.05, gt=0.0, le=1.0, description="Wall s between ticks.")
    queue_size: int = Field(8, ge=0, le=10_000, description="Requests that may wait.")
    max_replans: int = Field(2, ge=0, le=20, description="Re-plans when the visitor strays.")
    answer_timeout_s: float = Field(15.0, gt=0.0, description="Wait for a check_seen answer.")
    follow_answer_timeout_s: float = Field(
        5.0, gt=0.0, description="Wait for an ask_to_follow answer; silence counts as yes."
    )
    point_hold_s: float = Field(2.5, ge=0.0, le=60.0, description="(F) pointing held.")
    observe_s: float = Field(3.0, ge=0.0, description="(F) time given to look at a landmark.")
    gesture_margin_s: float = Field(5.0, gt=0.0, description="Gesture lost after hold + this.")
    perception_lost_s: float = Field(10.0, gt=0.0, description="(F) perception lost after.")
    nav_timeout_s: float = Field(60.0, gt=0.0, description="Longest one navigation goal.")
    follow_timeout_s: float = Field(60.0, gt=0.0, description="Visitor reaches placement.")
    follow_stall_s: float = Field(
        6.0, gt=0.0, description="Visitor makes no progress this long: stopped following."
    )
    follow_progress_m: float = Field(0.3, gt=0.0, description="What counts as progress.")
    arrival_tolerance_m: float = Field(
        0.6, gt=0.0, description="Visitor this close to their placement has arrived."
    )
    wander_m: float = Field(
        2.0, gt=0.0, description="Visitor this much farther than their closest: walked away."
    )
    ask_to_move_m: float = Field(
        0.5, ge=0.0, description="(F) the visitor is asked to follow only beyond this."
    )
    reposition_m: float = Field(
        0.6, ge=0.0, description="(F) the robot takes a new place only beyond this."
    )
    base_tolerance_m: float = Field(0.3, ge=0.0, description="Robot this close is at base.")
    accompany_max_m: float = Field(
        60.0,
        ge=0.0,
        description="When pointing cannot work (no placement, or the landmark still not seen "
        "after the fallbacks), the robot walks the visitor to the destination if the walk from "
        "where it is is at most this long; 0 never.",
    )
    accompany_timeout_s: float = Field(
        180.0, gt=0.0, description="The visitor reaches the destination walking with the robot."
    )
    plan_timeout_s: float = Field(10.0, gt=0.0, description="Planner compute time, wall s.")
    watched_peers: tuple[str, ...] = Field(
        (SIM, DIALOGUE),
        description="Components whose liveliness token withdrawn ends the task in service "
        "failed (only once they held one).",
    )
    navigation_peer: str = Field(
        SIM, min_length=1, description="Component whose token stands for navigation."
    )
    guide_model: GuideModel | None = Field(None, description="None: the planner's default.")
    params: PlannerParams | None = Field(None, description="None: the planner's defaults.")


class GuideAgent:
    """The supervisor: tree, tick thread, request intake and the svp/plan queryable."""

    def __init__(
        self,
        *,
        scenario: Scenario,
        session: zenoh.Session,
        keys: Keys,
        planner: PlannerApi,
        config: AgentConfig | None = None,
    ) -> None:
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
        self.peers = PeerWatch(session=session, keys=keys, on_change=self._wake.set)
        self._query_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="svp-query")
        self._query_planner = PlanWorkers(name="svp-query-plan")
        self._pending_queries = 0
        self._pending_lock = threading.Lock()
        self._namespace = f"/guide_agent_{uuid.uuid4().hex[:8]}"
        self.ctx = TaskContext(
            bus=self.bus,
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
        self.root = build_tree(ctx=self.ctx, config=self.config, queue=self.queue)
        self.tree = py_trees.trees.BehaviourTree(self.root)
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
        self._queryable: zenoh.Queryable[None] | None = None
        self._token: zenoh.LivelinessToken | None = None
        #: wall seconds between consecutive tick starts and tick durations (for benchmarks)
        self.tick_periods_s: deque[float] = deque(maxlen=100_000)
        self.tick_durations_s: deque[float] = deque(maxlen=100_000)
        #: the latest results published (bounded: the agent runs for days)
        self.results: deque[TaskResult] = deque(maxlen=1000)

    # --- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Declare subscriptions, the queryable and the liveliness token; start ticking."""
        if self._thread is not None:
            return
        self.bus.open()
        for key in (self.keys.dialogue_request, self.keys.dialogue_answer):
            self._wake_subs.append(self.session.declare_subscriber(key, self._on_wake))
        self._queryable = self.session.declare_queryable(self.keys.svp_plan, self._on_query)
        self.peers.start()
        self.tree.setup(timeout=5.0)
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
            self._apologize(self._in_service, "the agent stopped")
            self._publish_result(
                TaskResult(
                    request_id=self._in_service.request_id,
                    outcome="failed",
                    reason="the agent stopped",
                )
            )
        assert self.bus.requests is not None
        for request in [*self.queue.drain(), *self.bus.requests.drain()]:
            self._reject(request, "the agent stopped")
        if self._queryable is not None:
            self._queryable.undeclare()
            self._queryable = None
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self.peers.stop()
        self._plan_executor.shutdown(wait=False, cancel_futures=True)
        self._query_executor.shutdown(wait=False, cancel_futures=True)
        self._query_planner.shutdown(wait=False, cancel_futures=True)
        self.bus.close()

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
        except Exception as exc:
            log.exception("tick failed")
            try:
                self.root.stop(Status.INVALID)
            except Exception:
                log.exception("stopping the tree after a failed tick")
            if self._in_service is not None and not self._reported:
                reason = f"internal error: {type(exc).__name__}: {exc}".splitlines()[0][:500]
                self._apologize(self._in_service, reason)
                self._publish_result(
                    TaskResult(
                        request_id=self._in_service.request_id, outcome="failed", reason=reason
                    )
                )
            self._in_service = None

    def _intake(self) -> None:
        assert self.bus.requests is not None
        for request in self.bus.requests.drain():
            resolved = self._resolve_destination(request)
            if resolved is None:
                continue
            request = resolved
            # an idle robot takes the first request out of the queue at this very tick
            idle_slot = 1 if self._current_request() is None else 0
            if len(self.queue) >= self.queue.capacity + idle_slot:
                self._reject(request, f"busy: {len(self.queue)} request(s) already waiting")
                continue
            self.queue.push(request)
            log.info("queued %s (%d waiting)", request.request_id, len(self.queue))

    def _resolve_destination(self, request: GuidanceRequest) -> GuidanceRequest | None:
        """The request with its destination as a scenario destination name: a name as it is,
        other words matched to the title and aliases (guide_agent/places.py). None when they
        match no destination well enough, or several: then it is rejected, with the closest."""
        match = self.places.match(request.destination)
        if match.destination is None:
            self._reject(request, match.reason())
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

    def _apologize(self, request: GuidanceRequest, reason: str) -> None:
        self.bus.put(
            self.keys.dialogue_say,
            Utterance(
                request_id=request.request_id,
                act="apologize",
                text=f"Sorry: {reason}{'' if reason.endswith(('.', '?', '!')) else '.'}"[:2000],
            ),
        )

    def _reject(self, request: GuidanceRequest, reason: str) -> None:
        log.info("rejected %s: %s", request.request_id, reason)
        self._apologize(request, reason)
        self._publish_result(
            TaskResult(request_id=request.request_id, outcome="rejected", reason=reason)
        )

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
        self._publish_result(result)

    def _publish_result(self, result: TaskResult) -> None:
        self.results.append(result)
        self.bus.put(self.keys.task_result, result)
        log.info(
            "result %s: %s%s",
            result.request_id,
            result.outcome,
            f" ({result.reason})" if result.reason else "",
        )

    def _current_request(self) -> GuidanceRequest | None:
        try:
            request: GuidanceRequest | None = self._bb.get("request")
        except KeyError:
            return None
        return request

    def _switch_service(self, request: GuidanceRequest | None) -> None:
        if self._in_service is not None and not self._reported:
            self._publish_result(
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

    # --- the svp/plan queryable -------------------------------------------------------------

    def _on_query(self, query: zenoh.Query) -> None:
        """Runs on a Zenoh thread: validate at once, plan on the query worker."""
        payload = query.payload
        if payload is None:
            query.reply_err("empty query: the payload must be a PlanRequest (JSON)")
            log.warning("svp/plan: rejected an invalid PlanRequest: no payload")
            return
        try:
            request = PlanRequest.model_validate_json(payload.to_bytes())
        except ValidationError as exc:
            why = one_line(condense(exc, where="payload"))
            query.reply_err(f"invalid PlanRequest: {why}")
            log.warning("svp/plan: rejected an invalid PlanRequest: %s", why)
            return
        except (ValueError, UnicodeDecodeError) as exc:
            why = one_line(str(exc))
            query.reply_err(f"invalid PlanRequest: {why}")
            log.warning("svp/plan: rejected an invalid PlanRequest: %s", why)
            return
        served = self._served_resolutions()
        asked = request.params.resolution_m
        if asked is not None and all(abs(asked - r) > 1e-9 for r in served):
            # building grids at another resolution takes minutes: never on a stranger's query
            why = f"params.resolution_m {asked:g} m not served (only {', '.join(map(str, served))})"
            query.reply_err(f"bad request: {why}")
            log.warning("svp/plan: refused a request: %s", why)
            return
        with self._pending_lock:
            if self._pending_queries >= MAX_PENDING_QUERIES:
                query.reply_err(f"busy: {self._pending_queries} plans already waiting")
                return
            self._pending_queries += 1
        try:
            self._query_executor.submit(self._serve_query, query, request)
        except RuntimeError:  # executor shut down: the agent is stopping
            with self._pending_lock:
                self._pending_queries -= 1
            query.reply_err("the agent is stopping")

    def _served_resolutions(self) -> list[float]:
        """Grid resolutions the queryable plans at: the scenario's and the agent's own."""
        served = [float(self.scenario.spec.grid.resolution_m)]
        own = self.config.params.resolution_m if self.config.params is not None else None
        if own is not None:
            served.append(float(own))
        return served

    def _serve_query(self, query: zenoh.Query, request: PlanRequest) -> None:
        """Query worker: queries are planned in turn, each at most ``plan_timeout_s``; an
        overrunning call is abandoned so the queries behind it are not held up."""
        timeout_s = self.config.plan_timeout_s
        try:
            if self._query_planner.stuck():
                why = f"the planner is stuck ({self._query_planner.running()} calls never returned)"
                query.reply_err(why)
                log.warning("svp/plan: %s", why)
                return
            future = self._query_planner.submit(self.planner.plan, request)
            try:
                # not future.result(): re-raising here would tie this frame (and the query,
                # which Zenoh only finalises once dropped) to the future's exception
                exc = future.exception(timeout=timeout_s)
            except FuturesTimeout:
                self._query_planner.abandon(future)
                why = f"the planner took longer than {timeout_s:g} s"
                query.reply_err(why)
                log.warning("svp/plan: %s", why)
                return
            if isinstance(exc, SvpError | ValueError):
                why = one_line(str(exc))
                query.reply_err(f"bad request: {why}")
                log.warning("svp/plan: refused a request: %s", why)
            elif exc is not None:  # a planner bug answers this query, never kills the agent
                why = one_line(f"{type(exc).__name__}: {exc}")
                log.error("svp/plan: planner failed: %s", why)
                query.reply_err(f"planner failed: {why}")
            else:
                query.reply(
                    self.keys.svp_plan,
                    future.result().model_dump_json().encode(),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                )
            del exc, future
        finally:
            with self._pending_lock:
                self._pending_queries -= 1


# --- command line ---------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from guide_agent.options import add_zenoh_arguments

    parser.add_argument("scenario", help="scenario name (mall, lab) or folder")
    parser.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        metavar="K",
        help="divide every wait by K (match the sim's --time-scale)",
    )
    parser.add_argument(
        "--queue-size",
        type=int,
        default=8,
        metavar="N",
        help="requests that may wait while one is served (default 8)",
    )
    parser.add_argument(
        "--max-replans",
        type=int,
        default=2,
        metavar="N",
        help="re-plans when the visitor does not follow (default 2)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="AgentConfig as JSON (command-line options override it)",
    )
    parser.add_argument(
        "--cache-dir", type=Path, default=None, metavar="DIR", help="planner grid cache folder"
    )
    parser.add_argument(
        "--print-tree", action="store_true", help="print the behaviour tree and exit"
    )
    add_zenoh_arguments(parser, default_listen=DEFAULT_LISTEN)


def config_from_args(args: argparse.Namespace) -> AgentConfig:
    """AgentConfig from ``--config`` and the options; a bad value is a one-line ValueError."""
    base: dict[str, object] = {}
    try:
        if args.config is not None:
            base = AgentConfig.model_validate_json(Path(args.config).read_bytes()).model_dump()
        base.update(
            time_scale=args.time_scale, queue_size=args.queue_size, max_replans=args.max_replans
        )
        return AgentConfig.model_validate(base)
    except ValidationError as exc:
        raise ValueError(f"bad agent configuration: {condense(exc, where='config')}") from None


def run(args: argparse.Namespace) -> int:
    """``guide-agent run SCENARIO``: serve until SIGINT/SIGTERM."""
    import sys

    from guide_agent.options import zenoh_options
    from guide_agent.transport import open_session

    try:
        config = config_from_args(args)
        from svp.planner import Planner
        from svp.scenario import load_scenario

        scenario = load_scenario(args.scenario)
        planner = Planner(scenario, cache_dir=args.cache_dir)
    except (SvpError, ValueError, OSError) as exc:
        print(f"guide-agent run: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    keys = Keys(args.robot)
    if not args.print_tree:
        try:  # grids now, not on the first request (building them may take minutes)
            log.info("loading the planner's grids for %s", scenario.name)
            planner.grids()
        except (SvpError, ValueError, OSError) as exc:
            print(f"guide-agent run: error: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2
    if args.print_tree:
        with _print_session() as session:
            agent = GuideAgent(
                scenario=scenario, session=session, keys=keys, planner=planner, config=config
            )
            print(agent.tree_text())
        return 0
    with stop_on_signals() as stop, open_session(zenoh_options(args)) as session:
        agent = GuideAgent(
            scenario=scenario, session=session, keys=keys, planner=planner, config=config
        )
        agent.start()
        try:
            while not stop.wait(0.5):
                pass
        finally:
            agent.stop()
    return 0


def _print_session() -> zenoh.Session:
    """A session that talks to nobody (no endpoints), only to build and print the tree."""
    from guide_agent.transport import ZenohOptions, open_session

    return open_session(ZenohOptions(listen=(), connect=()))
