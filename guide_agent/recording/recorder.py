"""The recorder of ``guide-agent run --record DIR``: one MCAP file per task (docs/interfaces.md,
"Recording"), written with foxglove-sdk, so that an engineer can replay what went wrong.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from pathlib import Path

import foxglove
import zenoh
from foxglove.channels import PoseInFrameChannel, SceneUpdateChannel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions, MCAPWriter
from pydantic import BaseModel
from pydantic_core import from_json

from guide_agent.net.transport import one_line
from guide_agent.recording.channels import (
    MALFORMED_PAYLOAD_CHARS,
    MalformedSample,
    Topics,
    json_schema_bytes,
    model_for,
    schema_name,
)
from guide_agent.recording.failures import watch_write_failures
from guide_agent.recording.files import file_name
from guide_agent.recording.scene import building_scene, pose_in_frame
from guide_msgs.keys import Keys
from guide_msgs.messages import (
    GuidanceRequest,
    HumanState,
    Message,
    NavState,
    TaskResult,
    TaskStatus,
)
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: the schema of keys this project does not define: any JSON (empty schema data)
UNTYPED = foxglove.Schema(name="json", encoding="jsonschema", data=b"")

#: samples waiting for the writer thread, and their payload bytes, at most
QUEUE_CAPACITY = 20_000
QUEUE_MAX_BYTES = 64 * 1024 * 1024
#: messages written into one file at most; beyond, all but the result are skipped (counted)
MAX_MESSAGES_PER_FILE = 500_000
#: channels of Zenoh keys (a new visitor id is a new key); beyond, new keys are not recorded
MAX_CHANNELS = 64
#: requests whose early messages are kept for their file, and messages kept of each
MAX_WAITING_REQUESTS = 64
MAX_KEPT_PER_REQUEST = 32
#: visitors whose latest state is kept for the start of a file
MAX_VISITORS = 16
#: request ids remembered (finished, or already given a file)
MAX_REMEMBERED_IDS = 4096
#: recent files listed in :attr:`Recorder.files`
MAX_LISTED_FILES = 1000
#: a sender's stamp beyond this (seconds since the epoch) is not believed: receive time instead
MAX_STAMP_S = 4_000_000_000.0
#: under this much room left in its folder, a failed file is put down to a full disk
LOW_SPACE_B = 1 << 20
#: wall seconds :meth:`Recorder.stop` waits for the writer to finish the queue
STOP_TIMEOUT_S = 10.0
#: wall seconds a rejection heard before its own request waits for it (:class:`Recorder`)
LATE_REQUEST_WAIT_S = 1.0


@dataclass(frozen=True)
class Sample:
    """One sample as received: full key, payload, receive time (ns since the epoch)."""

    key: str
    payload: bytes
    log_time_ns: int


@dataclass(frozen=True)
class _Decoded:
    sample: Sample
    suffix: str
    model: type[Message] | None
    message: Message | None


@dataclass
class _TaskFile:
    request_id: str
    path: Path
    writer: MCAPWriter
    visitor_id: str | None
    destination: str | None
    dropped_before: int  # the recorder's queue drops when the file opened
    messages: int = 0
    skipped: int = 0
    malformed: int = 0


class _RecentIds:
    """A set that forgets its oldest members beyond ``capacity``."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._ids: OrderedDict[str, None] = OrderedDict()

    def add(self, item: str) -> None:
        self._ids[item] = None
        self._ids.move_to_end(item)
        while len(self._ids) > self.capacity:
            self._ids.popitem(last=False)

    def __contains__(self, item: object) -> bool:
        return item in self._ids


@dataclass
class _Kept:
    """What is kept between files: early messages of requests, the latest states."""

    requests: OrderedDict[str, list[_Decoded]] = field(default_factory=OrderedDict)
    robot: _Decoded | None = None
    visitors: OrderedDict[str, _Decoded] = field(default_factory=OrderedDict)

    def keep(self, request_id: str, item: _Decoded) -> None:
        items = self.requests.setdefault(request_id, [])
        self.requests.move_to_end(request_id)
        if len(items) < MAX_KEPT_PER_REQUEST:
            items.append(item)
        while len(self.requests) > MAX_WAITING_REQUESTS:
            self.requests.popitem(last=False)

    def state(self, item: _Decoded) -> None:
        if isinstance(item.message, NavState):
            self.robot = item
        elif isinstance(item.message, HumanState):
            self.visitors[item.message.visitor_id] = item
            self.visitors.move_to_end(item.message.visitor_id)
            while len(self.visitors) > MAX_VISITORS:
                self.visitors.popitem(last=False)


def prepare_directory(directory: Path) -> Path:
    """Create ``directory`` if needed and check that files can be written there; an OSError
    (one line) when not, before the agent starts."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f"--record {directory}: not a directory")
    directory.mkdir(parents=True, exist_ok=True)
    probe = directory / f".write-test-{time.time_ns()}"
    try:
        probe.write_bytes(b"")
    except OSError as exc:
        raise OSError(f"--record {directory}: cannot write there ({exc.strerror})") from None
    probe.unlink(missing_ok=True)
    return directory


class Recorder:
    """Records each task heard on ``guide/{r}/**`` of ``session`` into ``directory``.

    It listens on the agent's own session with its own subscriber on ``guide/{r}/**``; the Zenoh
    callback only stamps each sample with its receive time (``time.time_ns()``, never going back)
    and queues it, and one writer thread does the rest, off the tick thread. Whatever fails in
    there (a full disk, a bug) is logged in one line and drops that task's file; the agent never
    notices.

    When a file opens and closes:

    - A task's file opens at the first ``task/status`` naming a request (the agent has taken it
      into service) and closes at that request's ``task/result``. Everything heard on
      ``guide/{r}/**`` meanwhile goes in, other visitors' requests and busy rejections included:
      that is what the robot lived through.
    - What arrived of that request before (the request itself while it waited in the queue, an
      utterance published in the same tick) and the last robot and visitor states are written at
      the file's start, with their own receive times; then the building, once.
    - A request that never enters service (rejected at once: unknown destination, busy) gets a
      small file of its own (request, apology, result, building) when no task's file is open;
      while one is, it is in that file and gets none, so a burst of rejections cannot flood DIR.
      The agent can answer such a request before the recorder's subscriber hears the request
      itself (two callbacks of one sample, on two threads): its small file then waits up to
      ``LATE_REQUEST_WAIT_S`` for it, and stamps it just before the answer it caused.

    Memory is bounded: the queue (samples and bytes; beyond, samples are dropped and counted in
    the file's metadata), what is kept of waiting requests, the channels and the ids remembered.
    """

    def __init__(
        self,
        *,
        session: zenoh.Session,
        keys: Keys,
        scenario: Scenario,
        directory: Path,
        max_messages_per_file: int = MAX_MESSAGES_PER_FILE,
    ) -> None:
        self.session = session
        self.keys = keys
        self.topics = Topics(keys)
        self.scenario = scenario
        self.directory = Path(directory)
        self.max_messages_per_file = max_messages_per_file
        #: the files written, newest last (bounded)
        self.files: deque[Path] = deque(maxlen=MAX_LISTED_FILES)
        #: samples dropped because the queue was full; files dropped after an error; errors
        self.dropped_samples = 0
        self.dropped_files = 0
        self.errors = 0
        self._scene, self.scene_facts = building_scene(scenario)
        self._context = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._robot_pose = PoseInFrameChannel(self.topics.robot_pose, context=self._context)
        self._visitor_pose = PoseInFrameChannel(self.topics.visitor_pose, context=self._context)
        self._scene_channel = SceneUpdateChannel(self.topics.scene, context=self._context)
        self._malformed = foxglove.Channel(
            self.topics.malformed,
            schema=self._schema(MalformedSample),
            message_encoding="json",
            context=self._context,
        )
        self._queue: queue.Queue[Sample] = queue.Queue(maxsize=QUEUE_CAPACITY)
        self._queued_bytes = 0
        self._lock = threading.Lock()  # receive times and queue order agree
        self._last_ns = 0
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscriber: zenoh.Subscriber[None] | None = None
        self._file: _TaskFile | None = None
        self._kept = _Kept()
        self._finished = _RecentIds(MAX_REMEMBERED_IDS)
        self._had_file = _RecentIds(MAX_REMEMBERED_IDS)
        #: rejections heard before their request: request id -> (result, monotonic deadline)
        self._awaiting: OrderedDict[str, tuple[TaskResult, float]] = OrderedDict()
        self._warned_channels = False
        self._quiet = False  # an error outside any file was logged: the next ones are not
        self._failures = watch_write_failures()

    # --- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Subscribe to ``guide/{r}/**`` and start the writer thread."""
        if self._thread is not None:
            return
        self._stopping.clear()
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()
        self._subscriber = self.session.declare_subscriber(
            f"{self.keys.prefix}/**", self._on_sample
        )
        log.info("recording each task into %s", self.directory)

    def stop(self) -> None:
        """Stop listening, write what is queued, close the open file (a task without its
        result: the metadata says so)."""
        if self._thread is None:
            return
        if self._subscriber is not None:
            try:
                self._subscriber.undeclare()
            except Exception as exc:  # a closed session: nothing more will come anyway
                log.debug("recorder: undeclaring its subscriber: %s", exc)
            self._subscriber = None
        self._stopping.set()
        self._thread.join(timeout=STOP_TIMEOUT_S)
        if self._thread.is_alive():
            log.warning("recorder: the writer did not finish within %.0f s", STOP_TIMEOUT_S)
        self._thread = None

    def __enter__(self) -> Recorder:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    # --- Zenoh thread -----------------------------------------------------------------------

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """Stamp and queue; never raises into Zenoh, never blocks."""
        try:
            payload = sample.payload.to_bytes()
            key = str(sample.key_expr)
            with self._lock:
                now = max(time.time_ns(), self._last_ns)
                self._last_ns = now
                if self._queued_bytes + len(payload) > QUEUE_MAX_BYTES:
                    self.dropped_samples += 1
                    return
                try:
                    self._queue.put_nowait(Sample(key=key, payload=payload, log_time_ns=now))
                except queue.Full:
                    self.dropped_samples += 1
                    return
                self._queued_bytes += len(payload)
        except Exception as exc:
            log.debug("recorder: a sample was not queued: %s", exc)

    # --- writer thread ----------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            self._small_files_due(time.monotonic())
            try:
                sample = self._queue.get(timeout=0.1)
            except queue.Empty:
                if self._stopping.is_set():
                    break
                continue
            with self._lock:
                self._queued_bytes -= len(sample.payload)
            try:
                self._handle(sample)
            except Exception as exc:
                self._drop_file(exc)
        self._small_files_due(float("inf"))
        try:
            self._close(outcome=None, note="the recorder stopped before the task's result")
        except Exception as exc:
            self._drop_file(exc)
        for channel in self._channels.values():
            channel.close()

    def _handle(self, sample: Sample) -> None:
        suffix = self.topics.suffix(sample.key)
        model = model_for(suffix)
        message: Message | None = None
        try:
            if model is not None:
                message = model.model_validate_json(sample.payload)
            else:
                # other keys: any JSON, recorded schemaless. pydantic-core's parser, not json's:
                # it has its own depth limit, where json's recursion in this thread can abort the
                # process when another thread lowers the recursion limit meanwhile
                from_json(sample.payload)
        except (ValueError, UnicodeDecodeError) as exc:
            self._write_malformed(sample, exc)
            return
        item = _Decoded(sample=sample, suffix=suffix, model=model, message=message)
        request_id: str | None = getattr(message, "request_id", None)
        if (
            isinstance(message, TaskStatus)
            and message.request_id is not None
            and message.request_id not in self._finished
            and message.request_id not in self._had_file
        ):
            self._open(message.request_id, opened_ns=sample.log_time_ns)
        current = self._file
        if current is not None:
            self._write(item)
        if (
            request_id is not None
            and (current is None or current.request_id != request_id)
            and request_id not in self._finished
        ):
            self._kept.keep(request_id, item)
        self._kept.state(item)
        if isinstance(message, TaskResult):
            self._on_result(message)
        elif isinstance(message, GuidanceRequest) and message.request_id in self._awaiting:
            result, _ = self._awaiting.pop(message.request_id)
            self._small_file(result)

    def _on_result(self, result: TaskResult) -> None:
        rid = result.request_id
        if self._file is None and rid not in self._had_file and rid not in self._finished:
            # never in service (rejected at once) while no task was recorded: a small file,
            # once its request is heard too
            early = self._kept.requests.get(rid, [])
            if not any(isinstance(i.message, GuidanceRequest) for i in early):
                self._awaiting[rid] = (result, time.monotonic() + LATE_REQUEST_WAIT_S)
                while len(self._awaiting) > MAX_WAITING_REQUESTS:
                    self._small_file(self._awaiting.popitem(last=False)[1][0])
                return
            self._small_file(result)
            return
        try:
            if self._file is not None and self._file.request_id == rid:
                self._close(outcome=result.outcome, note=result.reason or "")
        finally:
            self._finished.add(rid)
            self._kept.requests.pop(rid, None)

    def _small_file(self, result: TaskResult) -> None:
        """The small file of a request rejected at once: its request first (stamped no later
        than the answers it caused), then what was said of it; none while a task's file is
        open (the rejection went into that one)."""
        rid = result.request_id
        try:
            early = self._kept.requests.get(rid, [])
            answered_ns = min(
                (i.sample.log_time_ns for i in early if not isinstance(i.message, GuidanceRequest)),
                default=None,
            )
            if answered_ns is not None:
                self._kept.requests[rid] = [
                    _Decoded(
                        sample=Sample(
                            key=i.sample.key,
                            payload=i.sample.payload,
                            log_time_ns=min(i.sample.log_time_ns, answered_ns - 1),
                        ),
                        suffix=i.suffix,
                        model=i.model,
                        message=i.message,
                    )
                    if isinstance(i.message, GuidanceRequest)
                    else i
                    for i in early
                ]
            if self._file is None and rid not in self._had_file:
                self._open(rid, opened_ns=answered_ns or time.time_ns())
                self._close(outcome=result.outcome, note=result.reason or "")
        finally:
            self._finished.add(rid)
            self._kept.requests.pop(rid, None)

    def _small_files_due(self, now: float) -> None:
        """The small files whose request did not come in time: written without it."""
        while self._awaiting:
            rid, (result, deadline) = next(iter(self._awaiting.items()))
            if deadline > now:
                return
            del self._awaiting[rid]
            try:
                self._small_file(result)
            except Exception as exc:
                self._drop_file(exc)

    # --- files ------------------------------------------------------------------------------

    def _open(self, request_id: str, *, opened_ns: int) -> None:
        if self._file is not None:
            self._close(outcome=None, note=f"request {request_id} was served before its result")
        early = self._kept.requests.pop(request_id, [])
        request = next((i.message for i in early if isinstance(i.message, GuidanceRequest)), None)
        visitor_id = request.visitor_id if request is not None else None
        states = [self._kept.robot] if self._kept.robot is not None else []
        states += [
            v for vid, v in self._kept.visitors.items() if visitor_id is None or vid == visitor_id
        ]
        first = sorted([*early, *states], key=lambda i: i.sample.log_time_ns)
        start_ns = min([i.sample.log_time_ns for i in first] + [opened_ns])
        self._had_file.add(request_id)  # tried once: a file that fails is not retried
        path = self._free_path(request_id, start_ns)
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, compression_threads=0)
        try:
            writer = foxglove.open_mcap(path, context=self._context, writer_options=options)
        except Exception as exc:  # a full disk: that task is not recorded, the next may be
            self.errors += 1
            self.dropped_files += 1
            path.unlink(missing_ok=True)
            log.warning("recorder: %s: %s; dropped %s", type(exc).__name__, self._why(exc), path)
            return
        self._quiet = False
        self._file = _TaskFile(
            request_id=request_id,
            path=path,
            writer=writer,
            visitor_id=visitor_id,
            destination=request.destination if request is not None else None,
            dropped_before=self.dropped_samples,
        )
        self._scene_channel.log(self._scene, log_time=start_ns)
        self._check_written()
        for item in first:
            self._write(item)

    def _check_written(self) -> None:
        """Raise the write error foxglove only logged (a full disk), so the file is dropped."""
        cause = self._failures.take()
        if cause is not None:
            raise OSError(cause)

    def _free_path(self, request_id: str, at_ns: int) -> Path:
        for attempt in range(100):
            path = self.directory / file_name(request_id, at_ns=at_ns, attempt=attempt)
            if not path.exists():
                return path
        raise FileExistsError(f"no free file name for {request_id} in {self.directory}")

    def _close(self, *, outcome: str | None, note: str) -> None:
        task = self._file
        if task is None:
            return
        metadata = {
            "request_id": task.request_id,
            "robot": self.keys.robot,
            "outcome": outcome or "",
            "note": note,
            "visitor_id": task.visitor_id or "",
            "destination": task.destination or "",
            "messages": str(task.messages),
            "skipped": str(task.skipped),
            "malformed": str(task.malformed),
            "dropped": str(self.dropped_samples - task.dropped_before),
        }
        task.writer.write_metadata("task", metadata)
        task.writer.write_metadata("scene", self.scene_facts.as_metadata())
        task.writer.close()
        self._check_written()  # a file that failed is dropped (self._file still names it)
        self._file = None
        self.files.append(task.path)
        log.info(
            "recorded task %s (%s, %d messages): %s",
            task.request_id,
            outcome or "no result",
            task.messages,
            task.path,
        )

    def _drop_file(self, exc: BaseException) -> None:
        """One line, and the file of the task in progress is dropped (never half-written).
        Errors outside any file are logged once until a file opens again (no flood)."""
        task, self._file = self._file, None
        self.errors += 1
        if task is None:
            if not self._quiet:
                log.warning("recorder: %s: %s", type(exc).__name__, one_line(str(exc)))
            self._quiet = True
            return
        self.dropped_files += 1
        try:
            task.writer.close()
        except Exception as close_exc:
            log.debug("recorder: closing the dropped file: %s", close_exc)
        try:
            task.path.unlink(missing_ok=True)
        except OSError as unlink_exc:
            log.debug("recorder: removing the dropped file: %s", unlink_exc)
        log.warning("recorder: %s: %s; dropped %s", type(exc).__name__, self._why(exc), task.path)

    def _why(self, exc: BaseException) -> str:
        """The error in one line, with what lay under it: the write error foxglove logged,
        else a full disk when the folder has almost no room left (foxglove's own error then
        says only "I/O error from writing")."""
        why = one_line(str(exc))
        cause = self._failures.take()
        if cause is None:
            try:
                st = os.statvfs(self.directory)
            except OSError:
                st = None
            if st is not None and st.f_bavail * st.f_frsize < LOW_SPACE_B:
                free_kb = st.f_bavail * st.f_frsize // 1024
                cause = f"No space left on device: {free_kb} kB free in {self.directory}"
        return why if cause is None or cause in why else f"{why} ({cause})"

    # --- messages ---------------------------------------------------------------------------

    def _schema(self, model: type[BaseModel]) -> foxglove.Schema:
        return foxglove.Schema(
            name=schema_name(model), encoding="jsonschema", data=json_schema_bytes(model)
        )

    def _channel(self, key: str, model: type[Message] | None) -> foxglove.Channel | None:
        channel = self._channels.get(key)
        if channel is not None:
            return channel
        if len(self._channels) >= MAX_CHANNELS:
            if not self._warned_channels:
                self._warned_channels = True
                log.warning("recorder: %d channels already; %s not recorded", MAX_CHANNELS, key)
            return None
        schema = self._schema(model) if model is not None else UNTYPED
        channel = foxglove.Channel(
            key, schema=schema, message_encoding="json", context=self._context
        )
        self._channels[key] = channel
        return channel

    def _write(self, item: _Decoded) -> None:
        task = self._file
        assert task is not None
        message, t = item.message, item.sample.log_time_ns
        if task.messages >= self.max_messages_per_file and not isinstance(message, TaskResult):
            task.skipped += 1
            return
        channel = self._channel(item.sample.key, item.model)
        if channel is None:
            task.skipped += 1
            return
        channel.log(item.sample.payload, log_time=t)
        task.messages += 1
        if isinstance(message, NavState):
            self._log_pose(self._robot_pose, message, log_time_ns=t)
        elif isinstance(message, HumanState):
            if task.visitor_id is None:
                task.visitor_id = message.visitor_id  # no request seen: the first visitor
            if message.visitor_id == task.visitor_id:
                self._log_pose(self._visitor_pose, message, log_time_ns=t)
        self._check_written()

    def _log_pose(
        self, channel: PoseInFrameChannel, state: NavState | HumanState, *, log_time_ns: int
    ) -> None:
        """The pose of a state, stamped with the sender's clock when it gives a sane one."""
        stamp_s = state.stamp
        if stamp_s is None or not 0.0 <= stamp_s < MAX_STAMP_S:
            stamp_s = log_time_ns / 1e9
        pose = pose_in_frame(
            x_m=state.x, y_m=state.y, z_m=self.scenario.floor_z, yaw_rad=state.yaw, stamp_s=stamp_s
        )
        channel.log(pose, log_time=log_time_ns)

    def _write_malformed(self, sample: Sample, exc: BaseException) -> None:
        task = self._file
        if task is None:
            return
        task.malformed += 1
        record = MalformedSample(
            key=sample.key,
            error=one_line(str(exc)),
            payload=sample.payload[:MALFORMED_PAYLOAD_CHARS].decode("utf-8", errors="replace"),
        )
        self._malformed.log(record.model_dump_json().encode(), log_time=sample.log_time_ns)


def start_recorder(
    *, session: zenoh.Session, keys: Keys, scenario: Scenario, directory: Path
) -> Recorder | None:
    """A started recorder, or None (one line logged) when it cannot start: recording is a
    help for engineers and never keeps the agent from serving."""
    try:
        recorder = Recorder(session=session, keys=keys, scenario=scenario, directory=directory)
        recorder.start()
    except Exception as exc:
        log.warning("recording off: %s: %s", type(exc).__name__, one_line(str(exc)))
        return None
    return recorder
