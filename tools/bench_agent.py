"""Benchmark of the guide agent, in-process with separate Zenoh sessions on loopback.

Prints: latency from a GuidanceRequest to the first utterance (acknowledge); plan latency
through the ``svp/plan`` queryable (beside the planner called directly); the agent's tick period
while the queryable is hammered and a task runs; and the wall time of whole simulated tasks at a
given time scale. Not a test: figures only.

    python3 tools/bench_agent.py --scenario mall --destination c2 --time-scale 20
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import zenoh  # noqa: E402

from guide_agent.net.transport import ZenohOptions, decode, free_port, open_session  # noqa: E402
from guide_agent.sim.config import WorldConfig  # noqa: E402
from guide_agent.sim.node import World  # noqa: E402
from guide_agent.task.agent import GuideAgent  # noqa: E402
from guide_agent.task.config import AgentConfig  # noqa: E402
from guide_msgs.keys import AGENT, Keys  # noqa: E402
from guide_msgs.messages import GuidanceRequest, TaskResult, Utterance, VisitorAnswer  # noqa: E402
from svp.planner import Planner  # noqa: E402
from svp.scenario import load_scenario  # noqa: E402

log = logging.getLogger("bench_agent")


def _stats(values_s: list[float]) -> str:
    if not values_s:
        return "n/a"
    ms = sorted(v * 1000.0 for v in values_s)
    p95 = ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))]
    return (
        f"median {statistics.median(ms):.2f} ms, p95 {p95:.2f} ms, max {ms[-1]:.2f} ms "
        f"(n={len(ms)})"
    )


class Visitor:
    """A dialogue client that times the agent: request -> acknowledge, request -> result;
    answers ask_to_follow with yes and check_seen with seen."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.session, self.keys = session, keys
        self.events: queue.SimpleQueue[tuple[float, Utterance | TaskResult]] = queue.SimpleQueue()
        self._subs = [
            session.declare_subscriber(keys.dialogue_say, self._on_say),
            session.declare_subscriber(keys.task_result, self._on_result),
        ]
        self.pub_request = session.declare_publisher(keys.dialogue_request)
        self.pub_answer = session.declare_publisher(keys.dialogue_answer)

    def _on_say(self, sample: zenoh.Sample) -> None:
        u = decode(Utterance, sample.payload.to_bytes(), key="say")
        if u is not None:
            self.events.put((time.perf_counter(), u))

    def _on_result(self, sample: zenoh.Sample) -> None:
        r = decode(TaskResult, sample.payload.to_bytes(), key="result")
        if r is not None:
            self.events.put((time.perf_counter(), r))

    def task(self, request_id: str, destination: str, timeout_s: float) -> tuple[float, float, str]:
        """(seconds to the first utterance, seconds to the result, outcome)."""
        req = GuidanceRequest(request_id=request_id, visitor_id="visitor", destination=destination)
        t0 = time.perf_counter()
        self.pub_request.put(req.to_bytes())
        first: float | None = None
        give_up = t0 + timeout_s
        while time.perf_counter() < give_up:
            try:
                t, event = self.events.get(timeout=0.5)
            except queue.Empty:
                continue
            if event.request_id != request_id:
                continue
            if isinstance(event, TaskResult):
                return (first or t) - t0, t - t0, event.outcome
            if first is None:
                first = t
            act = {"check_seen": "seen", "ask_to_follow": "yes"}.get(event.act)
            if act is not None:
                answer = VisitorAnswer.model_validate({"request_id": request_id, "act": act})
                self.pub_answer.put(answer.to_bytes())
        raise TimeoutError(f"no result for {request_id} within {timeout_s} s")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="mall", help="scenario name or folder")
    parser.add_argument("--destination", default=None, help="default: the first destination")
    parser.add_argument("--time-scale", type=float, default=20.0)
    parser.add_argument("--tasks", type=int, default=5, help="whole tasks to time")
    parser.add_argument("--queries", type=int, default=50, help="svp/plan queries to time")
    parser.add_argument("--load-tasks", type=int, default=3, help="tasks run under load")
    parser.add_argument("--tick-period-s", type=float, default=0.05)
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)

    scenario = load_scenario(args.scenario)
    destination = args.destination or scenario.spec.destinations[0].name
    planner = Planner(scenario)
    t = time.perf_counter()
    grids = planner.grids()
    print(f"scenario {scenario.name}, destination {destination}, time scale {args.time_scale:g}")
    print(f"grids ready in {time.perf_counter() - t:.2f} s")

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    hub = open_session(ZenohOptions(listen=(endpoint,)))
    peers = [
        open_session(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,)))
        for _ in range(3)
    ]
    keys = Keys("bench")
    world = World(
        scenario=scenario,
        session=peers[0],
        keys=keys,
        config=WorldConfig(time_scale=args.time_scale),
        navgrid=grids.navgrid,
    )
    agent = GuideAgent(
        scenario=scenario,
        session=hub,
        keys=keys,
        planner=planner,
        config=AgentConfig(time_scale=args.time_scale, tick_period_s=args.tick_period_s),
    )
    world.start()
    agent.start()
    visitor = Visitor(peers[1], keys)
    client = peers[2]
    try:
        give_up = time.monotonic() + 10.0
        while time.monotonic() < give_up and not (
            agent.bus.nav_state is not None
            and any(r.ok is not None for r in client.liveliness().get(keys.alive(AGENT)))
            and getattr(visitor.pub_request.matching_status, "matching", False)
        ):
            time.sleep(0.05)

        # 1 + 4: whole tasks (first utterance latency and wall time)
        first_s, whole_s, outcomes = [], [], []
        for i in range(args.tasks):
            f, w, outcome = visitor.task(f"bench-{i}", destination, timeout_s=120.0)
            first_s.append(f)
            whole_s.append(w)
            outcomes.append(outcome)
            time.sleep(0.2)  # the next visitor steps up
        print(f"request -> first utterance: {_stats(first_s)}")
        print(
            f"whole task at time scale {args.time_scale:g}: "
            f"{statistics.median(whole_s):.2f} s median wall "
            f"(min {min(whole_s):.2f}, max {max(whole_s):.2f}), outcomes {outcomes}"
        )

        # 2: plan latency through the queryable vs the planner called directly
        nav = agent.bus.nav_state
        assert nav is not None
        human = agent.bus.human("visitor")
        visitor_xy = (human[0].x, human[0].y) if human else (nav.x + 0.75, nav.y)
        request = planner.request_for(destination, guide_xy=(nav.x, nav.y), visitor_xy=visitor_xy)
        payload = request.model_dump_json().encode()
        direct_s, query_s = [], []
        for _ in range(args.queries):
            t = time.perf_counter()
            planner.plan(request)
            direct_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            replies = list(client.get(keys.svp_plan, payload=payload, timeout=30.0))
            query_s.append(time.perf_counter() - t)
            assert replies and replies[0].ok is not None, "svp/plan query failed"
        last = replies[0].ok
        assert last is not None
        result = json.loads(last.payload.to_bytes())
        print(f"plan, direct: {_stats(direct_s)}")
        print(
            f"plan through svp/plan: {_stats(query_s)} -> {result['status']} {result['landmark']}"
        )

        # 3: tick period under load: queries hammering the planner while a task runs
        agent.tick_periods_s.clear()
        stop = threading.Event()

        def hammer() -> None:
            while not stop.is_set():
                list(client.get(keys.svp_plan, payload=payload, timeout=30.0))

        hammers = [threading.Thread(target=hammer, daemon=True) for _ in range(2)]
        for h in hammers:
            h.start()
        loaded = [
            visitor.task(f"bench-load-{i}", destination, timeout_s=120.0)
            for i in range(args.load_tasks)
        ]
        stop.set()
        for h in hammers:
            h.join(timeout=30.0)
        periods = list(agent.tick_periods_s)
        durations = list(agent.tick_durations_s)[-len(periods) :]
        print(
            f"tick period under load (target {args.tick_period_s * 1000:.0f} ms, 2 query "
            f"threads, {len(loaded)} tasks, {[o for _, _, o in loaded]}): {_stats(periods)}"
        )
        print(f"tick duration (work per tick): {_stats(durations)}")
    finally:
        agent.stop()
        world.stop()
        for s in peers:
            s.close()
        hub.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
