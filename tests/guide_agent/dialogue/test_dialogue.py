"""The simulated dialogue against a small scripted robot on a real Zenoh session: it asks in
turn, answers from its script, prints what the robot says, and its command exits as promised."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
from collections.abc import Iterator

import pytest
import zenoh

from guide_agent.dialogue.scripted import ScriptedDialogue
from guide_agent.net.transport import decode
from guide_agent.places import PlaceMatcher
from guide_agent.timeline import format_utterance
from guide_msgs.keys import AGENT, Keys
from guide_msgs.messages import GuidanceRequest, Pose2, TaskResult, Utterance, VisitorAnswer
from svp.scenario import DestinationSpec
from tests.guide_agent.conftest import ZenohNet


class ScriptedRobot:
    """Plays the agent's side: for each request it asks to follow, asks check_seen
    ``questions`` times, records the answers, and ends with ``outcome``."""

    def __init__(
        self, session: zenoh.Session, keys: Keys, *, questions: int = 2, outcome: str = "succeeded"
    ) -> None:
        self.session, self.keys = session, keys
        self.questions, self.outcome = questions, outcome
        self.requests: list[GuidanceRequest] = []
        self.answers: list[tuple[str, str]] = []  # (request_id, act)
        self._answers: queue.SimpleQueue[VisitorAnswer] = queue.SimpleQueue()
        self._requests: queue.SimpleQueue[GuidanceRequest] = queue.SimpleQueue()
        self._say = session.declare_publisher(keys.dialogue_say)
        self._result = session.declare_publisher(keys.task_result)
        self._subs = [
            session.declare_subscriber(keys.dialogue_request, self._on_request),
            session.declare_subscriber(keys.dialogue_answer, self._on_answer),
        ]
        self._token = session.liveliness().declare_token(keys.alive(AGENT))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _on_request(self, sample: zenoh.Sample) -> None:
        r = decode(GuidanceRequest, sample.payload.to_bytes(), key="request")
        if r is not None:
            self._requests.put(r)

    def _on_answer(self, sample: zenoh.Sample) -> None:
        a = decode(VisitorAnswer, sample.payload.to_bytes(), key="answer")
        if a is not None:
            self._answers.put(a)

    def _say_(self, request: GuidanceRequest, act: str, text: str, **extra: object) -> None:
        u = Utterance(request_id=request.request_id, act=act, text=text, **extra)
        self._say.put(u.to_bytes())

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                request = self._requests.get(timeout=0.05)
            except queue.Empty:
                continue
            self.requests.append(request)
            self._say_(request, "acknowledge", f"Sure, {request.destination}.")
            self._say_(request, "ask_to_follow", "Come along", target=Pose2(x=1.0, y=2.0))
            self._take_answer(request)
            for _ in range(self.questions):
                self._say_(request, "check_seen", "Do you see it?", landmark="sign")
                self._take_answer(request)
            self._say_(request, "farewell", "Bye")
            result = TaskResult(request_id=request.request_id, outcome=self.outcome)
            self._result.put(result.to_bytes())

    def _take_answer(self, request: GuidanceRequest) -> None:
        try:
            a = self._answers.get(timeout=5.0)
        except queue.Empty:
            self.answers.append((request.request_id, "<none>"))
            return
        self.answers.append((a.request_id, a.act))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        for s in self._subs:
            s.undeclare()
        self._token.undeclare()


@pytest.fixture
def robot_factory(zenoh_net: ZenohNet, keys: Keys) -> Iterator[list[ScriptedRobot]]:
    robots: list[ScriptedRobot] = []
    yield robots
    for r in robots:
        r.close()


def test_answers_come_from_the_script_with_defaults(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot = ScriptedRobot(zenoh_net.hub, keys, questions=3)
    robot_factory.append(robot)
    lines: list[str] = []
    dialogue = ScriptedDialogue(
        session=zenoh_net.session(),
        keys=keys,
        requests=["cafe", "exit"],
        answers=["not_seen", "no", "not_seen"],
        on_line=lines.append,
    )
    dialogue.start()
    results = dialogue.wait(20.0)
    dialogue.stop()
    assert [r.outcome for r in results] == ["succeeded", "succeeded"]
    assert [r.destination for r in robot.requests] == ["cafe", "exit"]
    first, second = (r.request_id for r in robot.requests)
    assert [r.request_id for r in results] == [first, second]
    # request 1: follow -> yes (the next scripted answer is a seen one), then not_seen,
    # then "no" is skipped by check_seen (not a seen answer): the default seen; request 2:
    # follow takes the scripted "no", then not_seen, then the defaults
    assert robot.answers == [
        (first, "yes"),
        (first, "not_seen"),
        (first, "seen"),
        (first, "seen"),
        (second, "no"),
        (second, "not_seen"),
        (second, "seen"),
        (second, "seen"),
    ]
    assert len(dialogue.transcript) == 2 * 6
    assert "robot [ask_to_follow] -> (1.00, 2.00): Come along" in lines
    assert sum(line.startswith("result ") for line in lines) == 2


def test_requests_go_one_at_a_time(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot = ScriptedRobot(zenoh_net.hub, keys, questions=1, outcome="failed")
    robot_factory.append(robot)
    dialogue = ScriptedDialogue(
        session=zenoh_net.session(), keys=keys, requests=["a", "b", "c"], answers=[]
    )
    dialogue.start()
    results = dialogue.wait(20.0)
    dialogue.stop()
    assert [r.outcome for r in results] == ["failed"] * 3
    # each request's answers all came before the next request: strictly one at a time
    order = [rid for rid, _ in robot.answers]
    assert order == sorted(order, key=[r.request_id for r in robot.requests].index)


def test_no_agent_gives_up_with_a_reason(zenoh_net: ZenohNet, keys: Keys) -> None:
    dialogue = ScriptedDialogue(
        session=zenoh_net.session(), keys=keys, requests=["cafe"], answers=[], agent_wait_s=0.3
    )
    dialogue.start()
    assert dialogue.wait(5.0) == []
    dialogue.stop()
    assert dialogue.error is not None and "no agent" in dialogue.error


def test_unknown_scripted_answer_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown answer 'maybe'"):
        ScriptedDialogue(
            session=None,  # type: ignore[arg-type]  # refused before any Zenoh use
            keys=Keys(),
            requests=["cafe"],
            answers=["maybe"],
        )


def _places() -> PlaceMatcher:
    def dest(name: str, title: str, aliases: list[str]) -> DestinationSpec:
        return DestinationSpec.model_validate(
            {
                "name": name,
                "title": title,
                "aliases": aliases,
                "position": [0.0, 0.0],
                "routes": [{"landmark": "sign"}],
            }
        )

    return PlaceMatcher(
        [
            dest("l1", "Bakery", ["bread"]),
            dest("l2", "Bookshop", ["books"]),
            dest("lifts", "Elevators", ["lift"]),
        ]
    )


def test_with_the_scenario_words_go_out_as_destination_names(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot = ScriptedRobot(zenoh_net.hub, keys, questions=0)
    robot_factory.append(robot)
    lines: list[str] = []
    dialogue = ScriptedDialogue(
        session=zenoh_net.session(),
        keys=keys,
        requests=["books", "zzz", "lift", "l1"],
        answers=[],
        on_line=lines.append,
        matcher=_places(),
    )
    dialogue.start()
    results = dialogue.wait(20.0)
    dialogue.stop()
    assert [r.destination for r in robot.requests] == ["l2", "lifts", "l1"]
    assert [r.outcome for r in results] == ["succeeded"] * 3
    assert [m.query for m in dialogue.unmatched] == ["zzz"]
    assert "dialogue: 'books' is Bookshop (l2)" in lines
    assert "dialogue: 'lift' is Elevators (lifts)" in lines
    assert not any("'l1' is" in line for line in lines)  # a name needs no saying
    [hint] = [line for line in lines if "did you mean" in line]
    assert hint.startswith("dialogue: unknown destination 'zzz'; did you mean: ")
    assert all(label in hint for label in ("Bakery (l1)", "Bookshop (l2)", "Elevators (lifts)"))


def test_utterances_read_as_one_line() -> None:
    u = Utterance(request_id="r", act="point", text="Look\nthere", landmark="sign")
    assert format_utterance(u) == "robot [point] (sign): Look there"


def _cli(
    *argv: str, stdin: str | None = None, timeout_s: float = 60.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "guide_agent", "dialogue", *argv],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def test_command_prints_what_the_robot_says_and_exits_0(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot_factory.append(ScriptedRobot(zenoh_net.hub, keys, questions=1))
    proc = _cli(
        "--robot",
        keys.robot,
        "--connect",
        zenoh_net.endpoint,
        "--destination",
        "cafe",
        "--answer",
        "not_seen",
        "--timeout-s",
        "20",
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.splitlines()
    assert out[0] == "robot [acknowledge]: Sure, cafe."
    assert "robot [check_seen] (sign): Do you see it?" in out
    assert [line for line in out if line.startswith("result ")][0].endswith(": succeeded")
    assert "robot [farewell]: Bye" in out


def test_command_exits_1_when_a_task_fails(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot_factory.append(ScriptedRobot(zenoh_net.hub, keys, questions=0, outcome="failed"))
    proc = _cli(
        "--robot",
        keys.robot,
        "--connect",
        zenoh_net.endpoint,
        "--destination",
        "cafe",
        "--timeout-s",
        "20",
    )
    assert proc.returncode == 1, proc.stderr
    assert [x for x in proc.stdout.splitlines() if x.startswith("result ")][0].endswith(": failed")


def test_command_with_a_scenario_resolves_the_visitors_words(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot = ScriptedRobot(zenoh_net.hub, keys, questions=0)
    robot_factory.append(robot)
    argv = ["mall", "--robot", keys.robot, "--connect", zenoh_net.endpoint, "--timeout-s", "20"]
    proc = _cli(*argv, "--destination", "books", "--destination", "bokshop")
    assert proc.returncode == 0, proc.stderr
    assert [r.destination for r in robot.requests] == ["l2", "l2"]
    out = proc.stdout.splitlines()
    assert "dialogue: 'books' is Bookshop (l2)" in out
    assert "dialogue: 'bokshop' is Bookshop (l2)" in out
    # words matching nothing are not sent: "did you mean", and the command exits 1
    proc = _cli(*argv, "--destination", "zzz")
    assert proc.returncode == 1, proc.stderr
    assert len(robot.requests) == 2
    [hint] = [line for line in proc.stdout.splitlines() if "did you mean" in line]
    assert hint.startswith("dialogue: unknown destination 'zzz'; did you mean: ")
    assert "results after" not in proc.stderr


def test_interactive_mode_reads_the_keyboard(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot = ScriptedRobot(zenoh_net.hub, keys, questions=1)
    robot_factory.append(robot)
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "guide_agent",
            "dialogue",
            "--interactive",
            "--robot",
            keys.robot,
            "--connect",
            zenoh_net.endpoint,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdin is not None and p.stdout is not None
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    stdout = p.stdout

    def read_all() -> None:
        for x in stdout:
            lines.put(x.strip())

    threading.Thread(target=read_all, daemon=True).start()

    def next_line() -> str:
        return lines.get(timeout=20.0)  # queue.Empty fails the test instead of hanging

    def type_(text: str) -> None:
        assert p.stdin is not None
        p.stdin.write(text + "\n")
        p.stdin.flush()

    try:
        assert next_line().startswith("where to?")
        type_("library")
        seen: list[str] = []
        for wanted in ("follow? [y/n]", "seen? [y/n]"):
            while (line := next_line()) != wanted:
                seen.append(line)
            type_("n")
        while not (line := next_line()).startswith("result "):
            pass
        assert line.endswith(": succeeded")
        type_("quit")
        assert p.wait(timeout=20) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert [r.destination for r in robot.requests] == ["library"]
    assert [a for _, a in robot.answers] == ["no", "not_seen"]
    assert "robot [acknowledge]: Sure, library." in seen


def test_interactive_mode_with_a_scenario_asks_again_when_the_words_match_nothing(
    zenoh_net: ZenohNet, keys: Keys, robot_factory: list[ScriptedRobot]
) -> None:
    robot = ScriptedRobot(zenoh_net.hub, keys, questions=0)
    robot_factory.append(robot)
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "guide_agent",
            "dialogue",
            "mall",
            "--interactive",
            "--robot",
            keys.robot,
            "--connect",
            zenoh_net.endpoint,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdin is not None and p.stdout is not None
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    stdout = p.stdout

    def read_all() -> None:
        for x in stdout:
            lines.put(x.strip())

    threading.Thread(target=read_all, daemon=True).start()

    def next_line() -> str:
        return lines.get(timeout=20.0)

    def type_(text: str) -> None:
        assert p.stdin is not None
        p.stdin.write(text + "\n")
        p.stdin.flush()

    try:
        assert next_line().startswith("where to?")
        type_("zzz")
        hint = next_line()
        assert hint.startswith("dialogue: unknown destination 'zzz'; did you mean: "), hint
        assert next_line().startswith("where to?")  # asked again; nothing was sent
        type_("books")
        assert next_line() == "dialogue: 'books' is Bookshop (l2)"
        while next_line() != "follow? [y/n]":
            pass
        type_("n")
        while not (line := next_line()).startswith("result "):
            pass
        assert line.endswith(": succeeded")
        type_("quit")
        assert p.wait(timeout=20) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert [r.destination for r in robot.requests] == ["l2"]
    assert [a for _, a in robot.answers] == ["no"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "--destination"),
        (["--destination", "cafe", "--answer", "maybe"], "unknown answer 'maybe'"),
        (["--destination", "cafe", "--timeout-s", "0"], "--timeout-s"),
        (["no_such_place", "--destination", "cafe"], "unknown scenario 'no_such_place'"),
    ],
)
def test_bad_command_line_exits_2_with_one_line(argv: list[str], message: str) -> None:
    proc = _cli(*argv, "--listen", "tcp/127.0.0.1:0")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr, proc.stderr
