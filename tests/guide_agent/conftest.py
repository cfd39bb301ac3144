"""Fixtures for the guide agent's tests: free loopback ports, connected Zenoh sessions, the
test hall (tests/guide_agent/scenes.py) and a recorder of everything said on the robot's keys.

Every session connects to one listening hub session on a fresh port; the others listen on an
ephemeral loopback port too, so the peers find each other through the hub (Zenoh peers do not
route for one another). Every session is closed at teardown.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh
from pydantic_core import from_json

from guide_agent.net.options import LEAF_LISTEN
from guide_agent.net.transport import ZenohOptions, free_port, open_session
from guide_msgs.keys import Keys
from svp.navgrid import NavGrid
from svp.scenario import Scenario, load_scenario
from tests.guide_agent.scenes import make_hall

#: The resolution every test of the whole flow uses (fast, fine enough for the hall).
TEST_RESOLUTION_M = 0.4
#: Simulated seconds per wall second in tests.
TEST_TIME_SCALE = 20.0


class ZenohNet:
    """A hub session listening on a free loopback port, and peers connected to it."""

    def __init__(self) -> None:
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self._sessions: list[zenoh.Session] = []
        self.hub = self._open(ZenohOptions(listen=(self.endpoint,)))

    def _open(self, options: ZenohOptions) -> zenoh.Session:
        s = open_session(options)
        self._sessions.append(s)
        return s

    def session(self) -> zenoh.Session:
        """A new peer session connected to the hub (closed at teardown)."""
        return self._open(ZenohOptions(listen=(LEAF_LISTEN,), connect=(self.endpoint,)))

    def close(self) -> None:
        for s in reversed(self._sessions):
            try:
                s.close()
            except Exception:  # already closed by the test
                pass
        self._sessions.clear()


@pytest.fixture
def zenoh_net() -> Iterator[ZenohNet]:
    net = ZenohNet()
    try:
        yield net
    finally:
        net.close()


@pytest.fixture
def keys() -> Keys:
    return Keys("testbot")


@dataclass(frozen=True)
class Hall:
    root: Path
    scenario: Scenario
    navgrid: NavGrid


@pytest.fixture(scope="session")
def hall(tmp_path_factory: pytest.TempPathFactory) -> Hall:
    """The test hall, loaded once, with its navigation grid."""
    from guide_agent.sim.config import load_navgrid

    root = make_hall(tmp_path_factory.mktemp("hall"), resolution_m=TEST_RESOLUTION_M)
    scenario = load_scenario(root)
    return Hall(
        root=root,
        scenario=scenario,
        navgrid=load_navgrid(scenario, resolution_m=TEST_RESOLUTION_M),
    )


#: The hall's destinations as people call them: (old name line, new lines). The cafe (seen
#: from the desk, no guiding) becomes the bookshop, the library the bakery, the exit the lifts.
RENAMES = [
    ('name = "cafe"\n', 'name = "bookshop"\ntitle = "Bookshop"\naliases = ["books", "bookstore"]'),
    ('name = "library"\n', 'name = "bakery"\ntitle = "Bakery"\naliases = ["bread", "pastries"]'),
    ('name = "exit"\n', 'name = "lifts"\ntitle = "Elevators"\naliases = ["lift"]'),
]


@dataclass(frozen=True)
class Shops:
    """The test hall with titled, aliased destinations, its navigation grid and a planner."""

    scenario: Scenario
    navgrid: NavGrid
    planner: Any  # svp.planner.Planner


@pytest.fixture(scope="session")
def shops(hall: Hall, tmp_path_factory: pytest.TempPathFactory) -> Shops:
    """The test hall with named shops (``RENAMES``): the same mesh and landmarks, so the same
    cached grids."""
    from guide_agent.sim.config import load_navgrid
    from svp.planner import Planner

    root = tmp_path_factory.mktemp("shops") / "hall"
    shutil.copytree(hall.root, root)
    toml = root / "scenario.toml"
    text = toml.read_text()
    for old, new in RENAMES:
        assert text.count(old) == 1, f"the test hall changed: {old.strip()}"
        text = text.replace(old, new + "\n")
    toml.write_text(text.replace("The cafe is", "The bookshop is"))
    scenario = load_scenario(root)
    return Shops(
        scenario=scenario,
        navgrid=load_navgrid(scenario, resolution_m=TEST_RESOLUTION_M),
        planner=Planner(scenario, workers=1),
    )


@dataclass(frozen=True)
class Record:
    """One sample seen on the robot's keys: wall time, key suffix after guide/{r}/, JSON."""

    t: float
    key: str
    data: Any


class Recorder:
    """Subscribes to guide/{r}/** and keeps every JSON sample, in arrival order."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self.records: list[Record] = []
        self._lock = threading.RLock()  # predicates of wait_for read the records too
        self._cond = threading.Condition(self._lock)
        self._sub: Any = session.declare_subscriber(f"{keys.prefix}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)[len(self.keys.prefix) + 1 :]
        try:
            data = from_json(
                sample.payload.to_bytes()
            )  # not json's: see tests/guide_agent/loopback.py
        except ValueError:  # junk, or nested deeper than its limit
            data = sample.payload.to_bytes()
        with self._cond:
            self.records.append(Record(time.monotonic(), key, data))
            self._cond.notify_all()

    def on(self, key: str) -> list[Any]:
        """Payloads seen on one key suffix (e.g. ``nav/state``)."""
        with self._lock:
            return [r.data for r in self.records if r.key == key]

    def wait_for(
        self, predicate: Callable[[list[Record]], bool], *, timeout_s: float = 10.0
    ) -> bool:
        """Wait until ``predicate(records)`` holds (a deadline, not a timed assertion)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate(self.records):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None


@pytest.fixture
def recorder(zenoh_net: ZenohNet, keys: Keys) -> Iterator[Recorder]:
    rec = Recorder(zenoh_net.session(), keys)
    try:
        yield rec
    finally:
        rec.close()


class TaskSystem:
    """Agent (on the hub session), world, recorder and scripted dialogues (on peer sessions),
    all in this process: the whole task flow over real Zenoh on loopback."""

    def __init__(
        self,
        *,
        net: ZenohNet,
        keys: Keys,
        scenario: Scenario,
        navgrid: NavGrid,
        planner: Any,
        world_config: Any,
        agent_config: Any,
    ) -> None:
        from guide_agent.sim.node import World
        from guide_agent.task.agent import GuideAgent

        self.net = net
        self.keys = keys
        self.scenario = scenario
        self.navgrid = navgrid
        self.recorder = Recorder(net.session(), keys)
        self.world = World(
            scenario=scenario,
            session=net.session(),
            keys=keys,
            config=world_config,
            navgrid=navgrid,
        )
        self.agent = GuideAgent(
            scenario=scenario, session=net.hub, keys=keys, planner=planner, config=agent_config
        )
        self.dialogues: list[Any] = []

    def start(self) -> TaskSystem:
        self.world.start()
        self.agent.start()
        return self

    def ask(
        self,
        destinations: list[str],
        answers: list[str] | None = None,
        *,
        visitor_id: str | None = None,
        timeout_s: float = 30.0,
    ) -> list[Any]:
        """Ask for each destination in turn; the TaskResults (fewer on timeout)."""
        from guide_agent.dialogue.scripted import ScriptedDialogue

        dialogue = ScriptedDialogue(
            session=self.net.session(),
            keys=self.keys,
            requests=destinations,
            answers=answers or [],
            visitor_id=visitor_id or self.world.config.visitor_id,
        )
        self.dialogues.append(dialogue)
        dialogue.start()
        results = dialogue.wait(timeout_s)
        dialogue.stop()
        return results

    def stop(self) -> None:
        for d in self.dialogues:
            d.stop()
        self.agent.stop()
        self.world.stop()
        self.recorder.close()


@pytest.fixture
def task_system(zenoh_net: ZenohNet, keys: Keys) -> Iterator[Callable[..., TaskSystem]]:
    """A factory: ``task_system(scenario=..., navgrid=..., planner=..., world=..., agent=...)``
    starts a TaskSystem; every one is stopped at teardown."""
    systems: list[TaskSystem] = []

    def make(
        *, scenario: Scenario, navgrid: NavGrid, planner: Any, world: Any, agent: Any
    ) -> TaskSystem:
        system = TaskSystem(
            net=zenoh_net,
            keys=keys,
            scenario=scenario,
            navgrid=navgrid,
            planner=planner,
            world_config=world,
            agent_config=agent,
        )
        systems.append(system)
        return system.start()

    try:
        yield make
    finally:
        for system in reversed(systems):
            system.stop()
