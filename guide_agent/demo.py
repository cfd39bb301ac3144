"""``guide-agent demo SCENARIO``: agent, simulated world and scripted dialogue as three OS
processes on loopback, one scripted visitor, and a readable timeline of what happened.
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import zenoh
from pydantic import ValidationError

from guide_agent.dialogue.scripted import check_answers, wait_for_token
from guide_agent.net.options import LEAF_LISTEN
from guide_agent.net.transport import ZenohOptions, free_port, open_session
from guide_agent.places import PlaceMatcher
from guide_agent.signals import stop_on_signals
from guide_agent.sim.config import WorldConfig, load_scenario_or_fail, visitor_model
from guide_agent.sim.motion import FollowPolicy, visitor_start
from guide_agent.timeline import Timeline, xy_text
from guide_msgs.keys import AGENT, KIOSK, SIM, Keys
from guide_msgs.messages import (
    TaskResult,
)
from svp.errors import SvpError, condense
from svp.models import Point2, VisitorModel
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Default speed-up of the demo: a guided task takes some 10 s instead of 40 s.
DEFAULT_TIME_SCALE = 4.0
#: Wall seconds a child gets to stop after SIGINT before it is killed.
STOP_GRACE_S = 5.0
#: Wall seconds the agent gets to close a task's recording after its result.
RECORDING_WAIT_S = 10.0
#: Wall seconds the agent and the sim get to come up (they load the scenario and its grids).
STARTUP_TIMEOUT_S = 60.0


def choose_destination(scenario: Scenario, *, visitor_model: VisitorModel, visitor_xy: Any) -> str:
    """The first destination whose plan from the desk involves guiding (else the first one)."""
    from svp.planner import Planner

    if not scenario.spec.destinations:
        raise ValueError(f"scenario {scenario.name!r} has no destinations")
    planner = Planner(scenario, workers=1)
    base = scenario.base.as_tuple()
    for dest in scenario.spec.destinations:
        try:
            result = planner.plan(
                planner.request_for(
                    dest.name,
                    guide_xy=base,
                    visitor_xy=(float(visitor_xy[0]), float(visitor_xy[1])),
                    visitor_model=visitor_model,
                )
            )
        except (SvpError, ValueError) as exc:
            log.info("destination %s: %s", dest.name, exc)
            continue
        if result.status == "ok" and result.guiding:
            return dest.name
    return scenario.spec.destinations[0].name


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path
    log_file: TextIO


class Demo:
    """Runs the three processes and prints the timeline to ``out``.

    The demo's own Zenoh session is the one every child connects to (on a free port), so it hears
    everything from the first message on. It builds the scenario's grids once before starting the
    children (they then read them from the cache instead of building them three times), waits for
    the agent's and the sim's liveliness tokens before the dialogue starts, and always stops its
    children: SIGINT first, SIGKILL after a grace period.
    """

    def __init__(self, *, args: argparse.Namespace, out: TextIO) -> None:
        self.args = args
        self.out = out
        self.keys = Keys(args.robot)
        self.children: list[Child] = []
        self.log_dir = Path(tempfile.mkdtemp(prefix="guide-demo-"))
        self._inbox: queue.SimpleQueue[tuple[str, bytes, float]] = queue.SimpleQueue()
        self.session: zenoh.Session | None = None

    def say(self, line: str) -> None:
        print(line, file=self.out, flush=True)

    # -- children ---------------------------------------------------------------------------

    def spawn(self, name: str, argv: list[str]) -> Child:
        log_path = self.log_dir / f"{name}.log"
        log_file = log_path.open("w")
        cmd = [sys.executable, "-m", "guide_agent.cli", *argv]
        log.info("starting %s: %s", name, " ".join(cmd))
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=log_file, stderr=subprocess.STDOUT, env=env
        )
        child = Child(name=name, proc=proc, log_path=log_path, log_file=log_file)
        self.children.append(child)
        return child

    def stop_children(self) -> None:
        """SIGINT to every child still running, then SIGKILL after the grace period."""
        for c in self.children:
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in self.children:
            try:
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop after SIGINT: killing it", c.name)
                c.proc.kill()
                c.proc.wait()
            c.log_file.close()

    def died(self) -> Child | None:
        """A child that exited before the end (the dialogue may exit once it is done)."""
        for c in self.children:
            if c.proc.poll() is not None and c.name != "dialogue":
                return c
        return None

    def tail_logs(self, *, lines: int = 8) -> None:
        for c in self.children:
            text = c.log_path.read_text(errors="replace").splitlines()[-lines:]
            print(f"--- {c.name} (exit {c.proc.poll()}), {c.log_path}:", file=sys.stderr)
            for line in text:
                print(f"    {line}", file=sys.stderr)

    # -- the run ----------------------------------------------------------------------------

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._inbox.put((str(sample.key_expr), sample.payload.to_bytes(), time.monotonic()))

    def run(self) -> int:
        a = self.args
        scenario = load_scenario_or_fail(a.scenario)
        try:
            world = WorldConfig(
                visitor_preset=a.visitor_preset,
                visitor_start=None
                if a.visitor_start is None
                else Point2(x=a.visitor_start[0], y=a.visitor_start[1]),
                follow=FollowPolicy.parse(a.follow),
                time_scale=a.time_scale,
            )
        except ValidationError as exc:
            raise ValueError(condense(exc, flag=True)) from None
        eye, speed = visitor_model(scenario, world)
        # what a visitor would type: names, titles and aliases, typos too ("books")
        places = PlaceMatcher.from_scenario(scenario)
        resolved = []
        for d in a.destination:
            found = places.match(d)
            if found.destination is None:
                raise ValueError(f"scenario {scenario.name!r}: {found.reason()}")
            resolved.append(found.destination)
        a.destination = resolved
        self.say(f"scenario {scenario.name}: grids (built once, then cached)...")
        navgrid = self._precompute(scenario)
        robot_xy = scenario.base.as_tuple()
        visitor_xy = visitor_start(navgrid, robot_xy=np.array(robot_xy), given=world.visitor_start)
        model = VisitorModel(eye_height_m=eye, speed_mps=speed)
        destinations = a.destination or [
            choose_destination(scenario, visitor_model=model, visitor_xy=visitor_xy)
        ]
        self.say(
            f"robot base {xy_text(*robot_xy)}, visitor at {xy_text(*visitor_xy)} (eye {eye:.2f} m, "
            f"{speed:.2f} m/s, follows {world.follow}), asking for {', '.join(destinations)}, "
            f"time x{a.time_scale:g}"
        )
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        common = ["--robot", self.keys.robot, "--listen", LEAF_LISTEN, "--connect", endpoint]
        session = self.session = open_session(ZenohOptions(listen=(endpoint,)))
        timeline = Timeline(keys=self.keys, time_scale=a.time_scale)
        sub = session.declare_subscriber(f"{self.keys.prefix}/**", self._on_sample)
        try:
            return self._supervise(
                session=session,
                timeline=timeline,
                scenario=scenario,
                destinations=destinations,
                model=model,
                common=common,
                world=world,
            )
        finally:
            self.stop_children()
            sub.undeclare()
            session.close()

    def _precompute(self, scenario: Scenario) -> Any:
        from svp.cache import load_or_build_grids

        try:
            grids = load_or_build_grids(scenario, progress=True)
        except SvpError as exc:
            raise ValueError(str(exc)) from None
        return grids.navgrid

    def _supervise(
        self,
        *,
        session: zenoh.Session,
        timeline: Timeline,
        scenario: Scenario,
        destinations: list[str],
        model: VisitorModel,
        common: list[str],
        world: Any,
    ) -> int:
        a = self.args
        scale = ["--time-scale", f"{a.time_scale:g}"]
        sim_argv = ["sim", str(scenario.root), *scale, "--follow", str(world.follow), *common]
        if a.visitor_preset:
            sim_argv += ["--visitor-preset", a.visitor_preset]
        if a.visitor_start:
            sim_argv += ["--visitor-start", *(f"{v:g}" for v in a.visitor_start)]
        # the demo's own result ledger, not the robot's (`guide-agent run` keeps one per robot)
        ledger = ["--ledger", str(self.log_dir / "ledger.sqlite")]
        record = self._record_argv()  # the agent records each task (MCAP)
        self.spawn("agent", ["run", str(scenario.root), *scale, *record, *ledger, *common])
        self.spawn("sim", sim_argv)
        if a.kiosk:  # the visitor kiosk and operator pages too (guide_agent/kiosk/)
            port = ["--port", str(a.kiosk_port)]
            self.spawn("kiosk", ["kiosk", str(scenario.root), *port, *common])
        with stop_on_signals() as stopped:
            deadline = time.monotonic() + STARTUP_TIMEOUT_S
            waiting = [AGENT, SIM, *([KIOSK] if a.kiosk else [])]
            while waiting:
                if stopped.is_set():
                    return 130
                dead = self.died()
                if dead is not None:
                    self.say(f"{dead.name} exited ({dead.proc.returncode}) while starting")
                    self.tail_logs()
                    return 1
                if time.monotonic() > deadline:
                    self.say(f"{', '.join(waiting)} not up within {STARTUP_TIMEOUT_S:g} s")
                    self.tail_logs()
                    return 1
                key = self.keys.alive(waiting[0])
                if wait_for_token(session, key, timeout_s=0.2, stop=stopped):
                    waiting.pop(0)
            self._drain(timeline)  # what they said while coming up, in order
            self.say(f"{timeline.stamp()}  agent and sim are up; logs in {self.log_dir}")
            if a.kiosk:
                self.say(f"kiosk: http://127.0.0.1:{a.kiosk_port}/")
                self.say(f"operator: http://127.0.0.1:{a.kiosk_port}/operator")
            dialogue = ["dialogue", *common, "--timeout-s", f"{a.timeout_s:g}"]
            for d in destinations:
                dialogue += ["--destination", d]
            for answer in a.answer:
                dialogue += ["--answer", answer]
            self.spawn("dialogue", dialogue)
            deadline = time.monotonic() + a.timeout_s
            while len(timeline.results) < len(destinations):
                if stopped.is_set():
                    self.say("interrupted")
                    return 130
                if time.monotonic() > deadline:
                    self.say(f"{timeline.stamp()}  timed out after {a.timeout_s:g} s")
                    self.tail_logs()
                    return 1
                dead = self.died()
                if dead is not None:
                    self.say(f"{timeline.stamp()}  {dead.name} exited ({dead.proc.returncode})")
                    self.tail_logs()
                    return 1
                try:
                    key, payload, t = self._inbox.get(timeout=0.1)
                except queue.Empty:
                    continue
                for line in timeline.feed(key, payload, now=t):
                    self.say(line)
            ok = all(r.outcome == "succeeded" for r in timeline.results)
            self._write_pictures(scenario, timeline)
            self._say_recordings(timeline.results)
            self.say(
                f"{timeline.stamp()}  {'task succeeded' if ok else 'task did not succeed'} "
                f"({', '.join(r.outcome for r in timeline.results)})"
            )
            if a.kiosk:
                self._serve_kiosk(timeline, stopped)
            if ok:
                shutil.rmtree(self.log_dir, ignore_errors=True)
            else:
                self.say(f"logs kept in {self.log_dir}")
            return 0 if ok else 1

    @cached_property
    def pictures_root(self) -> Path:
        """``--pictures-dir``, else a new temporary folder (made once, on first use)."""
        if self.args.pictures_dir is not None:
            return Path(self.args.pictures_dir)
        return Path(tempfile.mkdtemp(prefix="guide-demo-pictures-"))

    @cached_property
    def record_dir(self) -> Path:
        """Where the agent records each task: ``--record-dir``, else next to the pictures."""
        if self.args.record_dir is not None:
            return Path(self.args.record_dir)
        return self.pictures_root / "recordings"

    def _record_argv(self) -> list[str]:
        return [] if self.args.no_record else ["--record", str(self.record_dir)]

    def _say_recordings(self, results: list[TaskResult]) -> None:
        """Where each task was recorded (the agent closes a file just after the result)."""
        if self.args.no_record or not results:
            return
        from guide_agent.recording.files import wait_for_recordings

        ids = [r.request_id for r in results]
        found = wait_for_recordings(self.record_dir, ids, timeout_s=RECORDING_WAIT_S)
        for rid, paths in found.items():
            if not paths:
                self.say(f"no recording of [{rid}] in {self.record_dir}")
            for path in paths:
                self.say(f"recording of [{rid}]: {path} (guide-agent replay {path})")

    def _write_pictures(self, scenario: Scenario, timeline: Timeline) -> None:
        """Pictures of every plan the agent made (top-down plan, both agents' views).

        Drawn in a child process: the agent in this one goes on serving the kiosk, and must
        not host OpenGL nor die of it.
        """
        plans = timeline.plans
        if self.args.no_pictures or not plans:
            return
        from svp.pictures.route import SaidRoute
        from svp.pictures.write import write_plans_pictures_apart

        root = Path(self.pictures_root)
        jobs = [(p.request, p.result, root / f"plan-{i}") for i, p in enumerate(plans, start=1)]
        said: list[SaidRoute | None] = []
        for p in plans:  # the last plan of a request is the one the words were said from
            u = timeline.routes_said.get(p.request_id)
            last = max(i for i, q in enumerate(plans) if q.request_id == p.request_id)
            pointed = timeline.pointed.get(p.request_id, [])
            said.append(
                None
                if u is None or plans[last] is not p
                else SaidRoute(
                    text=u.text,
                    route=u.route,
                    second_landmark=pointed[1] if len(pointed) > 1 else None,
                )
            )
        drawn_all = write_plans_pictures_apart(scenario, jobs, said)
        for i, (plan, drawn) in enumerate(zip(plans, drawn_all, strict=True), start=1):
            if isinstance(drawn, str):  # pictures are a nicety: report, never fail the demo
                self.say(f"pictures of plan {i} not written: {drawn}")
                continue
            self.say(f"pictures of plan {i} [{plan.request_id}]: {', '.join(map(str, drawn))}")

    def _serve_kiosk(self, timeline: Timeline, stopped: threading.Event) -> None:
        """After the scripted visitor the kiosk stays open for people, until Ctrl-C."""
        self.say(f"{timeline.stamp()}  the kiosk stays open for visitors; Ctrl-C to stop")
        while not stopped.is_set():
            dead = self.died()
            if dead is not None:
                self.say(f"{timeline.stamp()}  {dead.name} exited ({dead.proc.returncode})")
                return
            try:
                key, payload, t = self._inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            for line in timeline.feed(key, payload, now=t):
                self.say(line)

    def _drain(self, timeline: Timeline) -> None:
        while True:
            try:
                key, payload, t = self._inbox.get_nowait()
            except queue.Empty:
                return
            for line in timeline.feed(key, payload, now=t):
                self.say(line)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="a built-in scenario name (mall, lab) or a folder")
    parser.add_argument(
        "--destination",
        action="append",
        default=[],
        metavar="NAME",
        help="destination asked for (repeatable; default: the first one that needs guiding)",
    )
    parser.add_argument("--visitor-preset", metavar="NAME", help="a visitor preset (e.g. child)")
    parser.add_argument(
        "--visitor-start",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="visitor's start (default: 0.75 m from the robot's base)",
    )
    parser.add_argument(
        "--answer",
        action="append",
        default=[],
        metavar="ANSWER",
        help="scripted answers, in order (default: seen, yes)",
    )
    parser.add_argument(
        "--follow",
        default="always",
        metavar="POLICY",
        help="always | never | stop-after:SECONDS (default always)",
    )
    parser.add_argument(
        "--time-scale",
        type=float,
        default=DEFAULT_TIME_SCALE,
        metavar="K",
        help=f"simulated time runs K times faster (default {DEFAULT_TIME_SCALE:g})",
    )
    parser.add_argument(
        "--timeout-s",
        type=float,
        default=120.0,
        metavar="T",
        help="give up after T wall seconds (default 120)",
    )
    parser.add_argument(
        "--pictures-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="where to write each task's plan pictures (default: a new temporary folder)",
    )
    parser.add_argument("--no-pictures", action="store_true", help="write no pictures")
    parser.add_argument(
        "--record-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="where the agent records each task as an MCAP file (default: "
        "<pictures dir>/recordings)",
    )
    parser.add_argument("--no-record", action="store_true", help="record no MCAP files")
    parser.add_argument(
        "--kiosk",
        action="store_true",
        help="also serve the visitor kiosk and operator pages; they stay open until Ctrl-C",
    )
    parser.add_argument(
        "--kiosk-port", type=int, default=8080, metavar="P", help="the kiosk's port (8080)"
    )
    parser.add_argument("--robot", default="guide", help="robot id: keys live under guide/ROBOT/")


def run(args: argparse.Namespace) -> int:
    """Exit 0 when every task succeeded, 1 otherwise, 2 on bad input."""
    if not args.timeout_s > 0.0:
        raise ValueError("--timeout-s must be > 0")
    if not 0.0 < args.time_scale <= 1000.0:
        raise ValueError("--time-scale must be in (0, 1000]")
    check_answers(args.answer)
    if not 0 < args.kiosk_port <= 65535:
        raise ValueError("--kiosk-port must be in 1..65535")
    demo = Demo(args=args, out=sys.stdout)
    return demo.run()
