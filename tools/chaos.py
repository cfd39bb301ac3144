"""The chaos of ``tools/soak.py --chaos``: the robot's processes killed and started again at
seeded random instants while a visitor asks, and what a deployment must show after: no
request without its result, none with two, memory and file descriptors flat.

Every ``--chaos-every-s`` (a seeded uniform range) one of these happens:

* the agent is sent SIGKILL or SIGTERM and started again on its ledger 1-3 s later;
* the simulated world, or the kiosk, is sent SIGKILL or SIGTERM and started again;
* the router the visitor's screen reaches the robot through is killed for 2-4 s;
* a ``guide-agent dialogue`` process asks for a destination and is killed 0.5-6 s later (or
  left to finish): its request, if it got out, must still get its result;
* a burst of malformed payloads (not JSON, wrong fields, binary) on the request, answer,
  perception and navigation keys.

The visitor's own screen reaches the router through a lossy proxy (100 ms each way, the link
cut every 5-15 s). Every request published on ``dialogue/request`` is counted, by whoever sent
it, and every TaskResult by request id.
"""

from __future__ import annotations

import logging
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from guide_agent.net.delivery import reliable_subscriber
from guide_agent.net.transport import decode, free_port
from guide_msgs.keys import Keys
from guide_msgs.messages import GuidanceRequest, TaskResult

log = logging.getLogger("soak.chaos")

#: Seconds a restarted process waits before it starts again, by what happened to it.
RESTART_AFTER_S = (1.0, 3.0)
ROUTER_OUTAGE_S = (2.0, 4.0)
#: A dialogue process is killed this long after it starts (or left alone, one time in four).
DIALOGUE_KILL_AFTER_S = (0.5, 6.0)
#: Payloads no peer may choke on.
MALFORMED: tuple[bytes, ...] = (
    b"not json",
    b"{",
    b'{"request_id": 7}',
    b'{"request_id": "x", "visitor_id": "v", "destination": null}',
    b"\x00\xff\x10" * 40,
    b'{"x": ' + b"[" * 5000 + b"]" * 5000 + b"}",
    b"[]",
    b'{"request_id": "' + b"a" * 5000 + b'"}',
)


def memory_mb(pid: int) -> dict[str, float] | None:
    """A process's resident memory by kind (Linux ``/proc``: ``VmRSS``, ``RssAnon`` (heaps),
    ``RssFile`` (code and mapped files), ``RssShmem`` (shared memory, e.g. Zenoh's)), in MB;
    None once it is gone."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return None
    kinds = {}
    for line in lines:
        name, _, rest = line.partition(":")
        if name in ("VmRSS", "RssAnon", "RssFile", "RssShmem"):
            kinds[name] = int(rest.split()[0]) / 1024.0
    return kinds if "VmRSS" in kinds else None


def rss_mb(pid: int) -> float | None:
    """Resident memory of a process, None once it is gone."""
    kinds = memory_mb(pid)
    return None if kinds is None else kinds["VmRSS"]


def slope_mb_per_h(samples: list[tuple[float, float]]) -> float:
    """The least-squares trend of (seconds, MB) samples, in MB per hour (0 for fewer than 2)."""
    if len(samples) < 2:
        return 0.0
    n = len(samples)
    mt = sum(t for t, _ in samples) / n
    mv = sum(v for _, v in samples) / n
    var = sum((t - mt) ** 2 for t, _ in samples)
    if var == 0:
        return 0.0
    return 3600.0 * sum((t - mt) * (v - mv) for t, v in samples) / var


def open_fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


@dataclass
class Managed:
    """A process the chaos may kill, started again with the same arguments."""

    name: str
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    #: interpreter arguments before ``-m guide_agent`` (e.g. ``-m memray run --native -o F``);
    #: ``{start}`` in one is the start's number
    wrap: list[str] = field(default_factory=list)
    starts: int = 0
    kills: Counter[str] = field(default_factory=Counter)
    #: (seconds into the run, RSS MB, open fds) of each sample, per start
    samples: list[list[tuple[float, float, int]]] = field(default_factory=list)
    #: the last sample's memory by kind (``memory_mb``)
    kinds: dict[str, float] = field(default_factory=dict)

    def start(self) -> None:
        with self.log_path.open("ab") as out:
            wrap = [w.format(start=self.starts + 1) for w in self.wrap]
            self.proc = subprocess.Popen(
                [sys.executable, *wrap, "-m", "guide_agent", *self.argv],
                stdout=subprocess.DEVNULL,
                stderr=out,
                start_new_session=True,
            )
        self.starts += 1
        self.samples.append([])

    def kill(self, how: signal.Signals) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(how)
            try:
                self.proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.kills[how.name] += 1

    def stop(self) -> int | None:
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def sample(self, at_s: float) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        kinds, fds = memory_mb(self.proc.pid), open_fds(self.proc.pid)
        if kinds is not None and fds is not None:
            self.samples[-1].append((at_s, kinds["VmRSS"], fds))
            self.kinds = kinds


class Ledgerless:
    """Every request seen on ``dialogue/request`` and every result on ``task/result``, by id:
    the oracle of lost and duplicated, independent of the agent's own ledger."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.asked: dict[str, float] = {}
        self.results: Counter[str] = Counter()
        self._lock = threading.Lock()
        # with history and miss recovery, as every peer of the robot listens: a sample sent
        # while a link was down reaches the oracle when it is back
        self._subs = [
            reliable_subscriber(session, keys.dialogue_request, self._on_request),
            reliable_subscriber(session, keys.task_result, self._on_result),
        ]

    def _on_request(self, sample: zenoh.Sample) -> None:
        r = decode(GuidanceRequest, sample.payload.to_bytes(), key="request")
        if r is not None:
            with self._lock:
                self.asked.setdefault(r.request_id, time.monotonic())

    def _on_result(self, sample: zenoh.Sample) -> None:
        r = decode(TaskResult, sample.payload.to_bytes(), key="result")
        if r is not None:
            with self._lock:
                self.results[r.request_id] += 1

    def lost(self) -> list[str]:
        with self._lock:
            return [rid for rid in self.asked if self.results[rid] == 0]

    def duplicated(self) -> list[str]:
        with self._lock:
            return [rid for rid, n in self.results.items() if n > 1 and rid in self.asked]

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


class Chaos(threading.Thread):
    """The seeded faults, on a thread of their own; :meth:`stop` ends them with every process
    running again."""

    def __init__(
        self,
        *,
        seed: int,
        every_s: tuple[float, float],
        agent: Managed,
        sim: Managed,
        kiosk: Managed,
        router: Managed,
        dialogue_argv: Callable[[], list[str]],
        logs: Path,
        garbage: zenoh.Session,
        keys: Keys,
    ) -> None:
        super().__init__(name="chaos", daemon=True)
        self.random = random.Random(seed)
        self.every_s = every_s
        self.agent, self.sim, self.kiosk, self.router = agent, sim, kiosk, router
        self.dialogue_argv = dialogue_argv
        self.logs = logs
        self.garbage = garbage
        self.keys = keys
        self.events: Counter[str] = Counter()
        self.dialogues = Managed("dialogue", [], logs / "dialogue.log")
        self._stopping = threading.Event()

    def run(self) -> None:
        while not self._stopping.wait(self.random.uniform(*self.every_s)):
            what = self.random.choice(
                ["agent", "agent", "sim", "kiosk", "router", "dialogue", "dialogue", "garbage"]
            )
            try:
                getattr(self, f"_{what}")()
            except Exception:  # a fault that failed to happen is logged; the soak goes on
                log.exception("chaos: %s", what)

    def _restart(self, target: Managed) -> None:
        how = self.random.choice([signal.SIGKILL, signal.SIGTERM])
        target.kill(how)
        self.events[f"{target.name} {how.name}"] += 1
        log.info("chaos: %s %s", target.name, how.name)
        self._stopping.wait(self.random.uniform(*RESTART_AFTER_S))
        target.start()

    def _agent(self) -> None:
        self._restart(self.agent)

    def _sim(self) -> None:
        self._restart(self.sim)

    def _kiosk(self) -> None:
        self._restart(self.kiosk)

    def _router(self) -> None:
        self.router.kill(signal.SIGKILL)
        self.events["router down"] += 1
        self._stopping.wait(self.random.uniform(*ROUTER_OUTAGE_S))
        self.router.start()

    def _dialogue(self) -> None:
        d = self.dialogues
        d.argv = self.dialogue_argv()
        d.start()
        if self.random.random() < 0.25:
            self.events["dialogue left to finish"] += 1
            return
        self._stopping.wait(self.random.uniform(*DIALOGUE_KILL_AFTER_S))
        how = self.random.choice([signal.SIGKILL, signal.SIGTERM])
        d.kill(how)
        self.events[f"dialogue {how.name}"] += 1

    def _garbage(self) -> None:
        k = self.keys
        for key in (k.dialogue_request, k.dialogue_answer, k.human("visitor"), k.nav_state):
            for payload in MALFORMED:
                self.garbage.put(key, payload)
        self.events["malformed burst"] += 1

    def stop(self) -> None:
        self._stopping.set()
        self.join(timeout=30.0)
        for target in (self.router, self.agent, self.sim, self.kiosk):
            if target.proc is None or target.proc.poll() is not None:
                target.start()


def kiosk_argv(scenario: str, *, robot: str, router_endpoint: str) -> list[str]:
    """A kiosk on a free port, reaching the robot through the router."""
    port = str(free_port())
    return ["kiosk", scenario, "--robot", robot, "--connect", router_endpoint, "--port", port]
