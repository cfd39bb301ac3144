"""Recording (docs/interfaces.md, "Recording"): a real task (agent, sim and scripted dialogue
in this process over Zenoh on loopback, time x20) recorded with ``guide_agent.recording``, then read
back with the ``mcap`` package's reader (protobuf channels decoded by mcap-protobuf-support),
never with the recorder's own code. The oracles are independent of the recorder: what the
dialogue heard (its transcript), the result it got, where the sim says the robot is, the
scenario's mesh.
"""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from guide_agent.recording.recorder import (
    LATE_REQUEST_WAIT_S,
    MAX_KEPT_PER_REQUEST,
    MAX_WAITING_REQUESTS,
    Recorder,
    Sample,
)
from guide_agent.sim.config import WorldConfig
from guide_agent.task.config import AgentConfig
from guide_msgs.keys import Keys
from guide_msgs.messages import GuidanceRequest, TaskResult, Utterance, VisitorAnswer
from svp.models import PlannerParams
from svp.planner import Planner
from tests.guide_agent import disks
from tests.guide_agent.conftest import TEST_RESOLUTION_M, TEST_TIME_SCALE, Hall, TaskSystem

JSON_CHANNELS = {
    "dialogue/request": "guide_msgs.GuidanceRequest",
    "dialogue/say": "guide_msgs.Utterance",
    "dialogue/answer": "guide_msgs.VisitorAnswer",
    "task/status": "guide_msgs.TaskStatus",
    "task/result": "guide_msgs.TaskResult",
    "task/plan": "guide_msgs.TaskPlan",
    "nav/goal": "guide_msgs.NavGoal",
    "nav/state": "guide_msgs.NavState",
    "gesture/point": "guide_msgs.PointGesture",
    "gesture/state": "guide_msgs.GestureState",
    "perception/human/visitor": "guide_msgs.HumanState",
}
FOXGLOVE_CHANNELS = {
    "pose/robot": "foxglove.PoseInFrame",
    "pose/visitor": "foxglove.PoseInFrame",
    "scene/building": "foxglove.SceneUpdate",
}


@dataclass(frozen=True)
class Read:
    """One message as the mcap reader gives it, in file order."""

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    log_time_ns: int
    data: bytes
    decoded: Any  # JSON for json channels, the protobuf message for protobuf ones


@dataclass(frozen=True)
class McapFile:
    messages: list[Read]
    metadata: dict[str, dict[str, str]]

    def on(self, suffix: str) -> list[Read]:
        return [m for m in self.messages if m.topic.split("/", 2)[2] == suffix]


def read_mcap(path: Path) -> McapFile:
    """The whole file with the mcap reader, in the order it was written."""
    messages = []
    with path.open("rb") as f:
        reader = make_reader(f)
        protobuf = DecoderFactory()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None, channel.topic
            if channel.message_encoding == "json":
                decoded: Any = json.loads(message.data)
            else:
                decode = protobuf.decoder_for(channel.message_encoding, schema)
                assert decode is not None, channel.topic
                decoded = decode(message.data)
            messages.append(
                Read(
                    topic=channel.topic,
                    schema_name=schema.name,
                    schema_encoding=schema.encoding,
                    message_encoding=channel.message_encoding,
                    log_time_ns=message.log_time,
                    data=message.data,
                    decoded=decoded,
                )
            )
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return McapFile(messages=messages, metadata=metadata)


@pytest.fixture(scope="module")
def hall_planner(hall: Hall) -> Planner:
    return Planner(hall.scenario, workers=1)


@dataclass
class Recorded:
    system: TaskSystem
    recorder: Recorder
    directory: Path


@pytest.fixture
def recorded(
    task_system: Callable[..., TaskSystem], hall: Hall, hall_planner: Planner, tmp_path: Path
) -> Iterator[Callable[..., Recorded]]:
    """A task system in the hall whose agent's session has a recorder on it."""
    made: list[Recorder] = []

    def make(*, directory: Path | None = None, **agent: Any) -> Recorded:
        system = task_system(
            scenario=hall.scenario,
            navgrid=hall.navgrid,
            planner=hall_planner,
            world=WorldConfig(time_scale=TEST_TIME_SCALE, resolution_m=TEST_RESOLUTION_M),
            agent=AgentConfig(
                time_scale=TEST_TIME_SCALE,
                params=PlannerParams(resolution_m=TEST_RESOLUTION_M),
                **agent,
            ),
        )
        if directory is None:
            directory = tmp_path / "recordings"
            directory.mkdir()
        recorder = Recorder(
            session=system.agent.session,
            keys=system.keys,
            scenario=hall.scenario,
            directory=directory,
        )
        recorder.start()
        made.append(recorder)
        return Recorded(system=system, recorder=recorder, directory=directory)

    try:
        yield make
    finally:
        for recorder in made:
            recorder.stop()


def wait_for_files(recorder: Recorder, n: int, timeout_s: float = 10.0) -> list[Path]:
    deadline = time.monotonic() + timeout_s
    while len(recorder.files) < n and time.monotonic() < deadline:
        time.sleep(0.02)
    return list(recorder.files)


def yaw_of(q: Any) -> float:
    return 2.0 * math.atan2(q.z, q.w)


# --- a whole guided task --------------------------------------------------------------------


def test_a_guided_task_is_recorded_in_one_file_foxglove_can_open(
    recorded: Callable[..., Recorded], hall: Hall
) -> None:
    r = recorded()
    [result] = r.system.ask(["exit"])
    assert result.outcome == "succeeded", result.reason
    dialogue = r.system.dialogues[-1]
    [path] = wait_for_files(r.recorder, 1)
    assert sorted(r.directory.iterdir()) == [path], "exactly one file for the task"
    assert path.name.endswith(f"_{result.request_id}.mcap")
    f = read_mcap(path)

    # every channel in the order written has non-decreasing log times
    by_topic: dict[str, list[int]] = {}
    for m in f.messages:
        by_topic.setdefault(m.topic, []).append(m.log_time_ns)
    for topic, times in by_topic.items():
        assert times == sorted(times), topic

    # the expected channels, each with the right schema and encodings
    prefix = r.system.keys.prefix
    schemas = {m.topic: (m.schema_name, m.schema_encoding, m.message_encoding) for m in f.messages}
    for suffix, name in JSON_CHANNELS.items():
        assert schemas.get(f"{prefix}/{suffix}") == (name, "jsonschema", "json"), suffix
    for suffix, name in FOXGLOVE_CHANNELS.items():
        assert schemas.get(f"{prefix}/{suffix}") == (name, "protobuf", "protobuf"), suffix

    # what was said is what the dialogue heard, in order (its own transcript is the oracle)
    said = [Utterance.model_validate(m.decoded) for m in f.on("dialogue/say")]
    assert said == dialogue.transcript
    assert [u.act for u in said] == [
        "acknowledge",
        "ask_to_follow",
        "point",
        "check_seen",
        "route",
        "farewell",
    ]
    # the request opens the file, the result closes it and is the one the dialogue got
    [request] = [GuidanceRequest.model_validate(m.decoded) for m in f.on("dialogue/request")]
    assert request == dialogue.sent[0]
    [recorded_result] = [TaskResult.model_validate(m.decoded) for m in f.on("task/result")]
    assert recorded_result == result
    json_messages = [m for m in f.messages if m.message_encoding == "json"]
    assert max(json_messages, key=lambda m: m.log_time_ns).topic.endswith("task/result")
    assert min(json_messages, key=lambda m: m.log_time_ns).log_time_ns <= min(
        m.log_time_ns for m in f.on("task/status")
    )
    phases = [m.decoded["phase"] for m in f.on("task/status")]
    assert phases[0] == "received" and phases[-1] == "done" and "guiding" in phases
    assert all("Plan placement (SVP)" in m.decoded["tree"] for m in f.on("task/status"))
    [plan] = f.on("task/plan")
    assert plan.decoded["result"]["landmark"] == result.landmark

    # the robot's last pose is where the sim says the robot is (it waits at base)
    last = f.on("pose/robot")[-1].decoded
    x, y, yaw = r.system.world.snapshot()["robot"]
    assert last.frame_id == "map"
    assert math.hypot(last.pose.position.x - x, last.pose.position.y - y) < 0.05
    assert abs(math.remainder(yaw_of(last.pose.orientation) - yaw, math.tau)) < 0.05
    # the visitor's pose follows the visitor: at their placement when the robot points
    pointed_ns = f.on("gesture/point")[0].log_time_ns
    at_point = [m for m in f.on("pose/visitor") if m.log_time_ns <= pointed_ns][-1].decoded
    assert result.visitor is not None
    gap_m = math.dist(
        (at_point.pose.position.x, at_point.pose.position.y), (result.visitor.x, result.visitor.y)
    )
    assert gap_m < 0.6, "the arrival tolerance"

    # the building, once, at the start: every face of the mesh, each landmark named
    [scene] = f.on("scene/building")
    assert scene.log_time_ns == min(m.log_time_ns for m in f.messages)
    entities = {e.id: e for e in scene.decoded.entities}
    triangles = sum(
        (len(t.indices) if len(t.indices) else len(t.points)) // 3
        for t in entities["building"].triangles
    )
    assert triangles == len(hall.scenario.mesh.faces)
    for lm in hall.scenario.landmarks:
        assert [t.text for t in entities[f"landmark/{lm.name}"].texts] == [lm.name]

    assert f.metadata["task"]["request_id"] == result.request_id
    assert f.metadata["task"]["outcome"] == "succeeded"
    assert f.metadata["task"]["dropped"] == "0"


def test_replay_prints_the_timeline_in_order(
    recorded: Callable[..., Recorded], capsys: pytest.CaptureFixture[str]
) -> None:
    from guide_agent.cli import main

    r = recorded()
    [result] = r.system.ask(["exit"])
    [path] = wait_for_files(r.recorder, 1)
    capsys.readouterr()
    assert main(["replay", str(path)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert f"task {result.request_id}" in out and "outcome succeeded" in out
    acts = [u.act for u in r.system.dialogues[-1].transcript]
    spoken = [ln for ln in lines if "dialogue/say" in ln]
    assert [next(a for a in acts if f"[{a}]" in ln) for ln in spoken] == acts
    offsets = [float(ln.split()[0]) for ln in lines if ln.lstrip().startswith("+")]
    assert offsets == sorted(offsets) and offsets[0] >= 0.0
    for expected in ("asks the way to exit", "phase guiding", "plan: landmark east_sign"):
        assert expected in out, expected
    assert "RESULT succeeded" in lines[-1]
    assert main(["replay", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["metadata"]["task"]["request_id"] == result.request_id
    said = [m["message"]["act"] for m in doc["messages"] if m["channel"].endswith("/say")]
    assert said == acts


# --- requests that wait, requests rejected at once ------------------------------------------


def test_a_queued_request_opens_its_file_with_the_request_and_a_rejection_gets_a_small_file(
    recorded: Callable[..., Recorded],
) -> None:
    # the tasks wait for the visitor's answers (up to 10 wall minutes at x20); the test answers
    # only once the second request is known to be waiting in the queue: no wall-clock race
    r = recorded(answer_timeout_s=12_000.0)
    sender = r.system.net.session()
    pub = sender.declare_publisher(r.system.keys.dialogue_request)
    answers = sender.declare_publisher(r.system.keys.dialogue_answer)
    time.sleep(0.5)  # the route to the agent exists
    moon = GuidanceRequest(request_id="moon/1 ?", visitor_id="visitor", destination="moon")
    pub.put(moon.to_bytes())
    results = r.system.recorder
    assert results.wait_for(lambda _: len(results.on("task/result")) >= 1)
    first, second = (
        GuidanceRequest(request_id=f"queued-{i}", visitor_id="visitor", destination="cafe")
        for i in range(2)
    )

    def questions(request_id: str) -> list[str]:
        return [
            u["act"]
            for u in results.on("dialogue/say")
            if u["request_id"] == request_id and u["act"] in ("ask_to_follow", "check_seen")
        ]

    def answer_until_done(request_id: str) -> None:
        """Answer each question as a visitor who follows and sees, until the task's result."""
        answered = 0
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            if any(x["request_id"] == request_id for x in results.on("task/result")):
                return
            asked = questions(request_id)
            for act in asked[answered:]:
                reply = "yes" if act == "ask_to_follow" else "seen"
                answers.put(VisitorAnswer(request_id=request_id, act=reply).to_bytes())
            answered = len(asked)
            time.sleep(0.02)
        pytest.fail(f"no result for {request_id}")

    pub.put(first.to_bytes())
    assert results.wait_for(lambda _: bool(questions("queued-0")), timeout_s=30.0)
    pub.put(second.to_bytes())  # while the first is served: it waits in the queue
    deadline = time.monotonic() + 10.0
    while len(r.system.agent.intake) < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(r.system.agent.intake) == 1, "the second request never reached the queue"
    answer_until_done("queued-0")
    answer_until_done("queued-1")
    assert results.wait_for(lambda _: len(results.on("task/result")) >= 3, timeout_s=30.0)
    files = wait_for_files(r.recorder, 3)
    assert len(files) == 3 and sorted(r.directory.iterdir()) == sorted(files)
    small, file1, file2 = (read_mcap(p) for p in files)
    # the rejection while idle: request, apology, result (and the building); safe file name
    assert files[0].name.endswith("_moon_1_.mcap")
    told = [m.topic.split("/", 2)[2] for m in small.messages]
    assert [t for t in told if t.startswith(("dialogue/", "task/"))] == [
        "dialogue/request",
        "dialogue/say",
        "task/result",
    ]
    assert {"scene/building", "nav/state", "pose/robot"} <= set(told)  # where it happened
    assert small.on("task/result")[0].decoded["outcome"] == "rejected"
    # the waiting request is in the first task's file (it arrived then) and opens its own
    assert {m.decoded["request_id"] for m in file1.on("dialogue/request")} == {
        "queued-0",
        "queued-1",
    }
    [request2] = file2.on("dialogue/request")
    assert request2.decoded["request_id"] == "queued-1"
    first_status = min(m.log_time_ns for m in file2.on("task/status"))
    assert request2.log_time_ns < first_status, "received while it waited: before the task"
    assert request2.log_time_ns < max(m.log_time_ns for m in file1.messages)
    assert [m.decoded["request_id"] for m in file2.on("task/result")] == ["queued-1"]
    assert file2.metadata["task"]["destination"] == "cafe"


# --- faults -----------------------------------------------------------------------------------


def test_a_recorder_error_drops_that_file_and_the_agent_serves_on(
    recorded: Callable[..., Recorded], monkeypatch: pytest.MonkeyPatch
) -> None:
    r = recorded()
    original = Recorder._write
    calls: list[int] = []

    def fail_once(self: Recorder, item: Any) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        original(self, item)

    monkeypatch.setattr(Recorder, "_write", fail_once)
    results = r.system.ask(["cafe", "cafe"])
    assert [res.outcome for res in results] == ["succeeded", "succeeded"]
    [path] = wait_for_files(r.recorder, 1)
    assert sorted(r.directory.iterdir()) == [path], "the broken file is gone"
    assert path.name.endswith(f"_{results[1].request_id}.mcap")
    assert r.recorder.dropped_files == 1
    f = read_mcap(path)
    assert [m.decoded["request_id"] for m in f.on("task/result")] == [results[1].request_id]


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A folder on a tmpfs of SMALL_DISK_KIB."""
    with disks.small_disk(tmp_path / "small-disk", kib=SMALL_DISK_KIB) as where:
        yield where


#: The small disk: room for about one recorded task and a half.
SMALL_DISK_KIB = 96


def test_a_full_disk_drops_that_task_s_recording_and_the_tasks_go_on(
    recorded: Callable[..., Recorded], small_disk: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A real full disk (ENOSPC from a tmpfs too small for the recordings): every task still
    succeeds, each file the disk could not hold is dropped with one line and leaves nothing
    behind, and every file left is whole (foxglove's reader opens it, its result inside)."""
    r = recorded(directory=small_disk)
    with caplog.at_level(logging.WARNING, logger="guide_agent.recording"):
        results = r.system.ask(["cafe", "exit", "cafe", "exit"], timeout_s=60.0)
        assert [res.outcome for res in results] == ["succeeded"] * 4
        r.recorder.stop()
    dropped = [rec for rec in caplog.records if "dropped" in rec.getMessage()]
    assert r.recorder.dropped_files >= 1 and len(dropped) == r.recorder.dropped_files
    assert all("No space left on device" in rec.getMessage() for rec in dropped)
    left = sorted(small_disk.iterdir())
    assert left == sorted(r.recorder.files) and len(left) + r.recorder.dropped_files == 4
    for path in left:
        f = read_mcap(path)
        [result] = [m.decoded for m in f.on("task/result")]
        assert path.name.endswith(f"_{result['request_id']}.mcap")
        assert result["outcome"] == "succeeded"


def test_an_agent_stopped_mid_task_closes_the_file_with_the_failed_result(
    recorded: Callable[..., Recorded],
) -> None:
    from guide_agent.dialogue.scripted import ScriptedDialogue

    r = recorded()
    dialogue = ScriptedDialogue(
        session=r.system.net.session(), keys=r.system.keys, requests=["exit"], answers=[]
    )
    r.system.dialogues.append(dialogue)
    dialogue.start()
    seen = r.system.recorder
    assert seen.wait_for(lambda _: bool(seen.on("nav/goal")))
    r.system.agent.stop()  # as guide-agent run does on SIGINT: the agent, then the recorder
    r.recorder.stop()
    [path] = list(r.recorder.files)
    f = read_mcap(path)
    [result] = [m.decoded for m in f.on("task/result")]
    assert (result["outcome"], result["reason"]) == ("failed", "the agent stopped")
    assert f.metadata["task"]["outcome"] == "failed"
    assert [m.decoded["act"] for m in f.on("dialogue/say")][-1] == "apologize"


def test_memory_is_bounded_while_requests_wait(hall: Hall, tmp_path: Path) -> None:
    """Requests that never get a result, and their messages, are kept within bounds."""
    recorder = Recorder(
        session=None,  # type: ignore[arg-type]  # never started: fed directly
        keys=Keys("bounded"),
        scenario=hall.scenario,
        directory=tmp_path,
    )
    for i in range(3 * MAX_WAITING_REQUESTS):
        for j in range(3):
            u = Utterance(request_id=f"r{i}", act="acknowledge", text="x" * j)
            recorder._handle(
                Sample(key="guide/bounded/dialogue/say", payload=u.to_bytes(), log_time_ns=i)
            )
    kept = recorder._kept.requests
    assert len(kept) == MAX_WAITING_REQUESTS and all(len(v) <= 3 for v in kept.values())
    for _ in range(2 * MAX_KEPT_PER_REQUEST):
        u = Utterance(request_id="chatty", act="acknowledge", text="again")
        recorder._handle(
            Sample(key="guide/bounded/dialogue/say", payload=u.to_bytes(), log_time_ns=9)
        )
    assert len(kept["chatty"]) == MAX_KEPT_PER_REQUEST
    assert list(tmp_path.iterdir()) == [], "no file without a task in service"


@pytest.mark.parametrize("request_heard", ["first", "after its answer", "never"])
def test_a_rejection_heard_before_its_request_still_opens_its_file_with_it(
    hall: Hall, tmp_path: Path, request_heard: str
) -> None:
    """The agent can answer a request before the recorder's own subscriber hears it (two
    callbacks of one sample, on two threads). Fed in each order: the small file starts with
    the request, stamped before the apology it caused, whatever order they came in; a request
    never heard leaves a small file without it, once LATE_REQUEST_WAIT_S has passed."""
    recorder = Recorder(
        session=None,  # type: ignore[arg-type]  # never started: fed directly
        keys=Keys("late"),
        scenario=hall.scenario,
        directory=tmp_path,
    )
    request = GuidanceRequest(request_id="moon-1", visitor_id="v", destination="moon")
    sorry = Utterance(request_id="moon-1", act="apologize", text="I do not know the moon.")
    result = TaskResult(request_id="moon-1", outcome="rejected", reason="nowhere called moon")
    heard = [("dialogue/say", sorry), ("task/result", result)]
    if request_heard == "first":
        heard.insert(0, ("dialogue/request", request))
    elif request_heard == "after its answer":
        heard.append(("dialogue/request", request))
    for t_ns, (suffix, message) in enumerate(heard, start=1_000):
        recorder._handle(
            Sample(key=f"guide/late/{suffix}", payload=message.to_bytes(), log_time_ns=t_ns)
        )
    if request_heard == "never":
        assert list(tmp_path.iterdir()) == [], "it waits for the request a while"
        recorder._small_files_due(time.monotonic() + LATE_REQUEST_WAIT_S + 0.1)
    [path] = list(tmp_path.iterdir())
    told = [m.topic.split("/", 2)[2] for m in read_mcap(path).messages]
    said = [t for t in told if t.startswith(("dialogue/", "task/"))]
    if request_heard == "never":
        assert said == ["dialogue/say", "task/result"]
    else:
        assert said == ["dialogue/request", "dialogue/say", "task/result"]
    assert read_mcap(path).metadata["task"]["outcome"] == "rejected"


#: A child interpreter records deeply nested payloads on a schemaless key in a thread, while
#: its main thread raises and restores the recursion limit the way hypothesis does around each
#: example, with a gc callback like hypothesis's. json's parser, recursing in that thread, can
#: then abort the whole process ("Cannot recover from stack overflow"): issue 11's SIGABRT.
DEEP_RECORDING = """
import gc, sys, threading, time
from pathlib import Path
from guide_agent.recording.recorder import Recorder, Sample
from guide_msgs.keys import Keys
from svp.scenario import load_scenario

def gc_callback(phase, info):
    try:
        time.perf_counter()
    except RecursionError:
        pass

gc.callbacks.insert(0, gc_callback)
gc.set_threshold(50)
recorder = Recorder(session=None, keys=Keys("deep"), scenario=load_scenario(sys.argv[1]),
                    directory=Path(sys.argv[2]))
deep = b"[" * 4500 + b"]" * 4500
stop = threading.Event()
handled = []

def record():
    while not stop.is_set():
        recorder._handle(Sample(key="guide/deep/vendor/extra", payload=deep, log_time_ns=1))
        handled.append(1)

thread = threading.Thread(target=record)
thread.start()
give_up = time.monotonic() + float(sys.argv[3])
while time.monotonic() < give_up:
    sys.setrecursionlimit(6000)
    time.sleep(0.002)
    sys.setrecursionlimit(1000)
    time.sleep(0.0001)
stop.set()
thread.join()
print(len(handled))
"""


def test_deeply_nested_payloads_never_abort_the_recorder_s_process(
    hall: Hall, tmp_path: Path
) -> None:
    done = subprocess.run(
        [sys.executable, "-X", "faulthandler", "-c", DEEP_RECORDING]
        + [str(hall.root), str(tmp_path), "6"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert int(done.stdout.strip()) > 100  # it recorded (as malformed) all along


# --- the commands -----------------------------------------------------------------------------


@pytest.mark.parametrize("content", [None, b"", b"not an mcap file at all", "truncated"])
def test_replay_of_a_missing_or_corrupt_file_exits_2_with_one_line(
    content: bytes | str | None,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    recorded: Callable[..., Recorded],
) -> None:
    from guide_agent.cli import main

    path = tmp_path / "task.mcap"
    if content == "truncated":
        r = recorded()
        r.system.ask(["cafe"])
        [good] = wait_for_files(r.recorder, 1)
        data = good.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif isinstance(content, bytes):
        path.write_bytes(content)
    capsys.readouterr()
    assert main(["replay", str(path)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("guide-agent replay: error:"), captured.err
    assert str(path) in lines[0] and "Traceback" not in captured.err
    assert captured.out == ""


def test_run_with_a_record_path_that_is_a_file_exits_2_with_one_line(
    hall: Hall, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from guide_agent.cli import main

    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    argv = ["run", str(hall.root), "--record", str(not_a_dir), "--listen", "tcp/127.0.0.1:0"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("guide-agent run: error: --record") and "\n" not in err, err
