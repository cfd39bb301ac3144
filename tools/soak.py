"""Soak benchmark: back-to-back guidance tasks against a real agent process for many minutes.

Starts ``guide-agent run`` and ``guide-agent sim`` as separate OS processes on loopback, then
plays a visitor that asks for the scenario's destinations in turn (answering ``yes`` and
``seen``), one task after the other, until the time is up. Prints, at the end, the outcomes,
latency percentiles (request to first utterance, request to result) and the agent process's
resident memory over the run (first, peak, last, trend). Not a test: figures only.

With ``--faults`` the visitor's screen is a client of a ``guide-agent router`` process that is
killed (SIGKILL) every ``--fault-every-s`` (60) and started again ``--outage-s`` (4) later,
as a Wi-Fi router or access point would; the report adds tasks lost (a request that never got
a result: must be 0) and duplicated (a result received twice: must be 0). The time scale
defaults to 2 then, so the agent's answer waits outlast an outage.

    python3 tools/soak.py --minutes 10 --scenario lab --time-scale 20
    python3 tools/soak.py --minutes 10 --scenario lab --faults
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import zenoh  # noqa: E402
from chaos import rss_mb  # noqa: E402 - tools/chaos.py: the processes' memory, read once

from guide_agent.dialogue.scripted import wait_for_token  # noqa: E402
from guide_agent.net.delivery import reliable_publisher, reliable_subscriber  # noqa: E402
from guide_agent.net.transport import ZenohOptions, decode, free_port, open_session  # noqa: E402
from guide_msgs.keys import AGENT, DIALOGUE, SIM, Keys  # noqa: E402
from guide_msgs.messages import GuidanceRequest, TaskResult, Utterance, VisitorAnswer  # noqa: E402
from svp.errors import SvpError  # noqa: E402
from svp.scenario import load_scenario  # noqa: E402

log = logging.getLogger("soak")


def percentiles(values_s: list[float]) -> str:
    if not values_s:
        return "n/a"
    ms = sorted(v * 1000.0 for v in values_s)

    def at(q: float) -> float:
        return ms[min(len(ms) - 1, int(round(q * (len(ms) - 1))))]

    return (
        f"p50 {at(0.5):.0f} ms, p90 {at(0.9):.0f} ms, p99 {at(0.99):.0f} ms, "
        f"max {ms[-1]:.0f} ms (n={len(ms)})"
    )


def trend_mb_per_h(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of RSS over time, MB per hour."""
    if len(samples) < 2:
        return 0.0
    ts = [t for t, _ in samples]
    ms = [m for _, m in samples]
    mt, mm = sum(ts) / len(ts), sum(ms) / len(ms)
    var = sum((t - mt) ** 2 for t in ts)
    if var == 0.0:
        return 0.0
    return sum((t - mt) * (m - mm) for t, m in samples) / var * 3600.0


@dataclass
class Visitor:
    """The dialogue side: one request at a time, answers yes/seen, times every task."""

    session: zenoh.Session
    keys: Keys
    events: queue.SimpleQueue[tuple[float, Utterance | TaskResult]] = field(
        default_factory=queue.SimpleQueue
    )

    def __post_init__(self) -> None:
        k = self.keys
        #: every result received, by request_id (a count above 1 is a duplicate)
        self.received: Counter[str] = Counter()
        self._subs = [
            reliable_subscriber(self.session, k.dialogue_say, self._on_say),
            reliable_subscriber(self.session, k.task_result, self._on_result),
        ]
        self._token = self.session.liveliness().declare_token(k.alive(DIALOGUE))
        self.pub_request = reliable_publisher(self.session, k.dialogue_request)
        self.pub_answer = reliable_publisher(self.session, k.dialogue_answer)

    def _on_say(self, sample: zenoh.Sample) -> None:
        u = decode(Utterance, sample.payload.to_bytes(), key="say")
        if u is not None:
            self.events.put((time.perf_counter(), u))

    def _on_result(self, sample: zenoh.Sample) -> None:
        r = decode(TaskResult, sample.payload.to_bytes(), key="result")
        if r is not None:
            self.received[r.request_id] += 1
            self.events.put((time.perf_counter(), r))

    def task(self, destination: str, timeout_s: float) -> tuple[float | None, float, TaskResult]:
        """(s to the first utterance, s to the result, the result); TimeoutError otherwise."""
        request_id = f"soak-{uuid.uuid4().hex[:10]}"
        req = GuidanceRequest(request_id=request_id, visitor_id="visitor", destination=destination)
        t0 = time.perf_counter()
        self.pub_request.put(req.to_bytes())
        first: float | None = None
        give_up = t0 + timeout_s
        while (left := give_up - time.perf_counter()) > 0:
            try:
                t, event = self.events.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if event.request_id != request_id:
                continue
            if isinstance(event, TaskResult):
                return (None if first is None else first - t0), t - t0, event
            if first is None:
                first = t
            act = {"check_seen": "seen", "ask_to_follow": "yes"}.get(event.act)
            if act is not None:
                answer = VisitorAnswer.model_validate({"request_id": request_id, "act": act})
                self.pub_answer.put(answer.to_bytes())
        raise TimeoutError(f"no result for {request_id} ({destination}) within {timeout_s:g} s")

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.pub_request.undeclare()
        self.pub_answer.undeclare()
        self._token.undeclare()


class RouterFaults(threading.Thread):
    """Kills the router with SIGKILL every ``every_s`` and starts it again ``outage_s`` later,
    on its own thread (a visitor's task blocks while the link is down)."""

    def __init__(
        self,
        *,
        router: subprocess.Popen[bytes],
        argv: list[str],
        log_path: Path,
        every_s: float,
        outage_s: float,
    ) -> None:
        super().__init__(name="router-faults", daemon=True)
        self.router = router
        self.argv = argv
        self.log_path = log_path
        self.every_s = every_s
        self.outage_s = outage_s
        self.kills = 0
        self.stopped = threading.Event()

    def run(self) -> None:
        while not self.stopped.wait(self.every_s):
            self.router.send_signal(signal.SIGKILL)  # the access point goes
            self.router.wait()
            self.kills += 1
            log.info("router killed (%d)", self.kills)
            if self.stopped.wait(self.outage_s):
                return
            self.router = start(self.argv, self.log_path)

    def stop(self) -> subprocess.Popen[bytes]:
        self.stopped.set()
        self.join(timeout=self.outage_s + 5.0)
        return self.router


def start(argv: list[str], log_path: Path) -> subprocess.Popen[bytes]:
    with log_path.open("wb") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "guide_agent", *argv],
            stdout=subprocess.DEVNULL,
            stderr=out,
            start_new_session=True,
        )


def stop(proc: subprocess.Popen[bytes]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)


def tail(path: Path, lines: int = 5) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="how long (default 10)")
    parser.add_argument("--scenario", default="lab", help="scenario name or folder (default lab)")
    parser.add_argument(
        "--destination",
        action="append",
        default=None,
        help="destination to ask for (repeatable; default: all, in turn)",
    )
    parser.add_argument(
        "--time-scale", type=float, default=None, help="world speed-up (20; 2 with --faults)"
    )
    parser.add_argument(
        "--faults", action="store_true", help="the visitor behind a router killed now and then"
    )
    parser.add_argument("--fault-every-s", type=float, default=60.0, help="router kill period")
    parser.add_argument("--outage-s", type=float, default=4.0, help="how long it stays down")
    parser.add_argument("--task-timeout-s", type=float, default=120.0, help="wall s per task")
    parser.add_argument("--startup-s", type=float, default=600.0, help="wait for the processes")
    parser.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period")
    parser.add_argument(
        "--chaos",
        action="store_true",
        help="kill and restart the agent, world, kiosk, router and dialogues at seeded random "
        "instants, malformed payloads, the visitor behind a lossy link (tools/chaos.py)",
    )
    parser.add_argument("--seed", type=int, default=25, help="the chaos's random seed")
    parser.add_argument(
        "--chaos-every-s",
        type=float,
        nargs=2,
        default=(8.0, 20.0),
        metavar=("MIN", "MAX"),
        help="seconds between two faults, drawn uniformly (default 8 20)",
    )
    parser.add_argument(
        "--memray",
        metavar="DIR",
        type=Path,
        default=None,
        help="with --chaos: run the agent and the kiosk under memray (native stacks, the `bench` "
        "extra), one capture per start in DIR (read with `memray stats` or `memray flamegraph`)",
    )
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args(argv)
    if args.chaos:
        args.faults = True
    if args.time_scale is None:
        args.time_scale = 2.0 if args.faults else 20.0
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s: %(message)s",
    )
    if not (args.minutes > 0 and 0 < args.time_scale <= 1000 and args.task_timeout_s > 0):
        print(
            "soak: error: --minutes, --time-scale and --task-timeout-s must be > 0", file=sys.stderr
        )
        return 2
    try:
        scenario = load_scenario(args.scenario)
        destinations = args.destination or [d.name for d in scenario.spec.destinations]
        for name in destinations:
            scenario.destination(name)
    except SvpError as exc:
        print(f"soak: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2

    if args.chaos:
        return run_chaos(args, scenario_name=args.scenario, destinations=destinations)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = Keys(f"soak{os.getpid()}")
    scale = ["--time-scale", f"{args.time_scale:g}"]
    logs = Path(tempfile.mkdtemp(prefix="soak-"))
    router: subprocess.Popen[bytes] | None = None
    via_router: list[str] = []
    if args.faults:
        router = start(["router", "--listen", router_endpoint], logs / "router.log")
        via_router = ["--connect", router_endpoint]
    agent = start(
        ["run", args.scenario, "--robot", keys.robot, "--listen", endpoint, *scale]
        + ["--ledger", str(logs / "ledger.sqlite"), *via_router],
        logs / "agent.log",
    )
    sim = start(
        ["sim", args.scenario, "--robot", keys.robot, "--connect", endpoint, *scale],
        logs / "sim.log",
    )
    robot_side = ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,))
    session = open_session(robot_side)
    screen = (
        open_session(ZenohOptions(listen=(), connect=(router_endpoint,), mode="client"))
        if args.faults
        else session
    )
    faults: RouterFaults | None = None
    visitor: Visitor | None = None
    first_s: list[float] = []
    whole_s: list[float] = []
    outcomes: Counter[str] = Counter()
    reasons: Counter[str] = Counter()
    memory: list[tuple[float, float]] = []
    sim_memory: list[float] = []
    timeouts = 0
    try:
        print(
            f"soak: {scenario.name}, {len(destinations)} destination(s), "
            f"time x{args.time_scale:g}, {args.minutes:g} min; logs in {logs}",
            flush=True,
        )
        t_ready = time.monotonic()
        for component in (AGENT, SIM):
            left = args.startup_s - (time.monotonic() - t_ready)
            if not wait_for_token(session, keys.alive(component), timeout_s=max(left, 1.0)):
                print(f"soak: error: the {component} never came up", file=sys.stderr)
                print(tail(logs / f"{component}.log"), file=sys.stderr)
                return 1
        print(f"soak: processes up in {time.monotonic() - t_ready:.1f} s", flush=True)
        visitor = Visitor(session=screen, keys=keys)
        time.sleep(0.5)  # the agent learns of the visitor's subscriptions
        t0 = time.monotonic()
        end = t0 + args.minutes * 60.0
        next_sample = t0
        next_report = t0 + 60.0
        i = 0
        if router is not None:
            faults = RouterFaults(
                router=router,
                argv=["router", "--listen", router_endpoint],
                log_path=logs / "router.log",
                every_s=args.fault_every_s,
                outage_s=args.outage_s,
            )
            faults.start()
        while time.monotonic() < end:
            if agent.poll() is not None or sim.poll() is not None:
                print("soak: error: a process exited during the soak", file=sys.stderr)
                print(tail(logs / "agent.log"), file=sys.stderr)
                return 1
            destination = destinations[i % len(destinations)]
            i += 1
            try:
                first, whole, result = visitor.task(destination, args.task_timeout_s)
            except TimeoutError as exc:
                timeouts += 1
                log.warning("%s", exc)
                continue
            if first is not None:
                first_s.append(first)
            whole_s.append(whole)
            outcomes[result.outcome] += 1
            if result.reason:
                reasons[result.reason[:100]] += 1
            now = time.monotonic()
            if now >= next_sample:
                rss = rss_mb(agent.pid)
                if rss is not None:
                    memory.append((now - t0, rss))
                sim_rss = rss_mb(sim.pid)
                if sim_rss is not None:
                    sim_memory.append(sim_rss)
                next_sample = now + args.sample_s
            if now >= next_report:
                rss_now = memory[-1][1] if memory else float("nan")
                print(
                    f"soak: {(now - t0) / 60:.1f} min, {sum(outcomes.values())} tasks, "
                    f"agent RSS {rss_now:.1f} MB",
                    flush=True,
                )
                next_report = now + 60.0
        elapsed_min = (time.monotonic() - t0) / 60.0
        if visitor is not None:  # results still on their way after the last task
            time.sleep(2.0)
    finally:
        if faults is not None:
            router = faults.stop()
        if visitor is not None:
            visitor.close()
        if screen is not session:
            screen.close()
        session.close()
        rc_agent, rc_sim = stop(agent), stop(sim)
        if router is not None:
            stop(router)

    n = sum(outcomes.values())
    print(f"\nsoak over {elapsed_min:.1f} min: {n} tasks, {timeouts} without a result")
    if visitor is not None:
        duplicated = sum(1 for c in visitor.received.values() if c > 1)
        lost = timeouts
        if faults is not None:
            print(
                f"faults: router killed {faults.kills} time(s) for {args.outage_s:g} s; "
                f"lost {lost}, duplicated {duplicated}"
            )
        else:
            print(f"lost {lost}, duplicated {duplicated}")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    for reason, count in reasons.most_common(5):
        print(f"  {count} x {reason}")
    print(f"request -> first utterance: {percentiles(first_s)}")
    print(f"request -> result (whole task): {percentiles(whole_s)}")
    if memory:
        peak = max(m for _, m in memory)
        print(
            f"agent RSS: first {memory[0][1]:.1f} MB, peak {peak:.1f} MB, "
            f"last {memory[-1][1]:.1f} MB, trend {trend_mb_per_h(memory):+.1f} MB/h "
            f"over {len(memory)} samples"
        )
        warm_from_s = min(60.0, memory[-1][0] / 2.0)
        warm = [(t, m) for t, m in memory if t >= warm_from_s]
        print(
            f"agent RSS trend after the first {warm_from_s:.0f} s: "
            f"{trend_mb_per_h(warm):+.1f} MB/h over {len(warm)} samples"
        )
    if sim_memory:
        print(f"sim RSS: first {sim_memory[0]:.1f} MB, last {sim_memory[-1]:.1f} MB")
    print(f"agent exit status {rc_agent}, sim exit status {rc_sim} (SIGTERM)")
    duplicates = sum(1 for c in visitor.received.values() if c > 1) if visitor else 0
    return 0 if timeouts == 0 and duplicates == 0 and rc_agent == 0 else 1


def run_chaos(args: argparse.Namespace, *, scenario_name: str, destinations: list[str]) -> int:
    """The soak with chaos (tools/chaos.py): the figures a deployment must show, exit 1 unless
    nothing was lost or duplicated."""
    import random

    from chaos import Chaos, Ledgerless, Managed, kiosk_argv, slope_mb_per_h
    from lossy_proxy import LossyProxy

    keys = Keys(f"chaos{os.getpid()}")
    logs = Path(tempfile.mkdtemp(prefix="soak-chaos-"))
    # the oracle hears the malformed bursts too: each is dropped with a line, not worth printing
    logging.getLogger("guide_agent.net.transport").setLevel(logging.ERROR)
    agent_endpoint = f"tcp/127.0.0.1:{free_port()}"
    router_port = free_port()
    router_endpoint = f"tcp/127.0.0.1:{router_port}"
    scale = ["--time-scale", f"{args.time_scale:g}"]
    robot = ["--robot", keys.robot]
    router = Managed("router", ["router", "--listen", router_endpoint], logs / "router.log")
    agent = Managed(
        "agent",
        ["run", scenario_name, *robot, "--listen", agent_endpoint, "--connect", router_endpoint]
        + ["--ledger", str(logs / "ledger.sqlite"), *scale],
        logs / "agent.log",
    )
    sim = Managed(
        "sim",
        ["sim", scenario_name, *robot, "--connect", agent_endpoint, *scale],
        logs / "sim.log",
    )
    kiosk = Managed(
        "kiosk",
        kiosk_argv(scenario_name, robot=keys.robot, router_endpoint=router_endpoint),
        logs / "kiosk.log",
    )
    if args.memray is not None:
        args.memray.mkdir(parents=True, exist_ok=True)
        for m in (agent, kiosk):
            out = str(args.memray / f"{m.name}-{{start}}.bin")
            m.wrap = ["-m", "memray", "run", "--native", "-q", "-f", "-o", out]
    picker = random.Random(args.seed + 1)

    def dialogue_argv() -> list[str]:
        where = picker.choice(destinations)
        return ["dialogue", scenario_name, *robot, "--connect", router_endpoint] + [
            "--destination",
            where,
            "--timeout-s",
            "300",
        ]

    managed = (router, agent, sim, kiosk)
    for m in managed:
        m.start()
    observer = open_session(
        ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(router_endpoint, agent_endpoint))
    )
    oracle = Ledgerless(observer, keys)
    proxy = LossyProxy(upstream_port=router_port, cut_every_s=(5.0, 15.0), seed=args.seed)
    screen = open_session(ZenohOptions(listen=(), connect=(proxy.endpoint,), mode="client"))
    visitor: Visitor | None = None
    chaos: Chaos | None = None
    outcomes: Counter[str] = Counter()
    timeouts = 0
    print(
        f"soak --chaos: {scenario_name}, seed {args.seed}, time x{args.time_scale:g}, "
        f"{args.minutes:g} min, a fault every {args.chaos_every_s[0]:g}-"
        f"{args.chaos_every_s[1]:g} s; logs in {logs}",
        flush=True,
    )
    try:
        for component in (AGENT, SIM):
            if not wait_for_token(observer, keys.alive(component), timeout_s=args.startup_s):
                print(f"soak: error: the {component} never came up", file=sys.stderr)
                print(tail(logs / f"{component}.log"), file=sys.stderr)
                return 1
        visitor = Visitor(session=screen, keys=keys)
        time.sleep(0.5)
        chaos = Chaos(
            seed=args.seed,
            every_s=(args.chaos_every_s[0], args.chaos_every_s[1]),
            agent=agent,
            sim=sim,
            kiosk=kiosk,
            router=router,
            dialogue_argv=dialogue_argv,
            logs=logs,
            garbage=observer,
            keys=keys,
        )
        t0 = time.monotonic()
        end = t0 + args.minutes * 60.0
        next_sample = t0
        chaos.start()
        i = 0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_sample:
                for m in (*managed, chaos.dialogues):
                    m.sample(now - t0)
                next_sample = now + args.sample_s
            destination = destinations[i % len(destinations)]
            i += 1
            try:
                _, _, result = visitor.task(destination, args.task_timeout_s)
            except TimeoutError as exc:
                timeouts += 1
                log.warning("%s", exc)
                continue
            outcomes[result.outcome] += 1
        chaos.stop()  # every process running again: what is owed can now be answered
        drain_until = time.monotonic() + 120.0
        while oracle.lost() and time.monotonic() < drain_until:
            time.sleep(0.5)
        time.sleep(2.0)  # a late duplicate would arrive now
        elapsed_min = (time.monotonic() - t0) / 60.0
    finally:
        if chaos is not None and chaos.is_alive():
            chaos.stop()
        if visitor is not None:
            visitor.close()
        screen.close()
        proxy.close()
        codes = {m.name: m.stop() for m in managed}
        oracle.close()
        observer.close()

    lost, duplicated = oracle.lost(), oracle.duplicated()
    print(f"\nsoak --chaos over {elapsed_min:.1f} min, {proxy.cuts} link cuts")
    print("faults: " + ", ".join(f"{k} {v}" for k, v in sorted(chaos.events.items())))
    print(
        f"requests asked {len(oracle.asked)} (the visitor {i}, dialogues "
        f"{len(oracle.asked) - i if len(oracle.asked) >= i else 0}), results received "
        f"{sum(oracle.results.values())}, lost {len(lost)}, duplicated {len(duplicated)}"
    )
    print("the visitor's outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    # the oracle hears the wire beside the router; the visitor, behind the lossy link, may not
    print(
        f"the visitor heard no result within {args.task_timeout_s:g} s for {timeouts} of its "
        "requests (each such result was on the wire: see the oracle's count above)"
    )
    for rid in lost[:5]:
        print(f"  lost: {rid}")
    for rid in duplicated[:5]:
        print(f"  duplicated: {rid}")
    for m in managed:
        lives = [life for life in m.samples if life]
        if not lives:
            continue
        every = [x for life in lives for x in life]
        longest = max(lives, key=len)
        print(
            f"{m.name}: {m.starts} start(s); RSS first {every[0][1]:.0f} MB, peak "
            f"{max(x[1] for x in every):.0f} MB, last {every[-1][1]:.0f} MB; fds first "
            f"{every[0][2]}, max {max(x[2] for x in every)}, last {every[-1][2]}; longest life "
            f"{longest[-1][0] - longest[0][0]:.0f} s, RSS {longest[0][1]:.0f} -> "
            f"{longest[-1][1]:.0f} MB, fds {longest[0][2]} -> {longest[-1][2]}"
        )
        # flat or not is read after warm-up: the trend of the longest life's second half
        start, end = longest[0][0], longest[-1][0]
        half = [(t, v) for t, v, _ in longest if t >= (start + end) / 2]
        k = m.kinds
        print(
            f"  {m.name}, second half of its longest life ({len(half)} samples): RSS "
            f"{half[0][1]:.1f} -> {half[-1][1]:.1f} MB, trend {slope_mb_per_h(half):+.1f} MB/h; "
            f"at the last sample anon {k.get('RssAnon', 0):.0f}, file {k.get('RssFile', 0):.0f},"
            f" shared {k.get('RssShmem', 0):.0f} MB"
        )
    print("exit statuses at the end (SIGTERM): " + ", ".join(f"{k} {v}" for k, v in codes.items()))
    return 0 if not lost and not duplicated else 1


if __name__ == "__main__":
    sys.exit(main())
