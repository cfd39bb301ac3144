"""``guide-agent replay FILE``: the timeline of one recorded task, read back with the ``mcap``
package's reader, for the engineer who wants to see what went wrong without opening Foxglove.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from pydantic_core import from_json

from guide_agent.recording.channels import suffix_of
from guide_agent.timeline import Timeline
from guide_msgs.keys import Keys


@dataclass(frozen=True)
class Entry:
    """One recorded message: receive time, channel, schema, payload."""

    log_time_ns: int
    topic: str
    schema: str
    message_encoding: str
    data: bytes


@dataclass
class Recording:
    """A whole file: its metadata records and every message in log-time order."""

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    entries: list[Entry] = field(default_factory=list)

    @property
    def start_ns(self) -> int:
        return self.entries[0].log_time_ns if self.entries else 0

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for e in self.entries:
            out[e.topic] = out.get(e.topic, 0) + 1
        return out


def read_recording(path: Path) -> Recording:
    """Every message and metadata record of ``path``; ValueError (one line) when the file is
    missing, not an MCAP file, or cut short."""
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    recording = Recording(path=path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                recording.entries.append(
                    Entry(
                        log_time_ns=message.log_time,
                        topic=channel.topic,
                        schema=schema.name if schema is not None else "",
                        message_encoding=channel.message_encoding,
                        data=message.data,
                    )
                )
            for record in reader.iter_metadata():
                recording.metadata[record.name] = dict(record.metadata)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except Exception as exc:  # the reader's errors for a bad file are of many kinds
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"{path}: not a complete MCAP recording ({detail})") from None
    return recording


def _summary(timeline: Timeline, entry: Entry) -> list[str]:
    """What one message says (often nothing: an unchanged state, a Foxglove channel)."""
    suffix = suffix_of(entry.topic)
    if entry.message_encoding != "json":
        return []
    if suffix == "recording/malformed":
        bad = from_json(entry.data)
        return [f"malformed payload on {suffix_of(str(bad.get('key')))}: {bad.get('error')}"]
    try:
        return timeline.describe(suffix, entry.data)
    except ValueError as exc:
        return [f"unreadable {entry.schema or 'message'}: {str(exc).splitlines()[0]}"]


def _header(recording: Recording) -> list[str]:
    task = recording.metadata.get("task", {})
    scene = recording.metadata.get("scene", {})
    counts = recording.counts()
    span_s = (
        (recording.entries[-1].log_time_ns - recording.start_ns) / 1e9 if recording.entries else 0
    )
    lines = [f"recording {recording.path}"]
    if task:
        what = f"task {task.get('request_id', '?')}"
        if task.get("destination"):
            what += f": {task.get('visitor_id') or 'a visitor'} asks for {task['destination']}"
        outcome = task.get("outcome") or "no result"
        note = f" ({task['note']})" if task.get("note") else ""
        lines.append(f"{what}; outcome {outcome}{note}")
    lines.append(
        f"{len(recording.entries)} messages on {len(counts)} channels over {span_s:.2f} s"
        + (
            f"; building of scenario {scene.get('scenario')}: {scene.get('triangles')} "
            f"triangles, {scene.get('landmarks')} landmarks"
            if scene
            else ""
        )
    )
    lossy = [
        f"{k} {task[k]}" for k in ("skipped", "malformed", "dropped") if task.get(k, "0") != "0"
    ]
    if lossy:
        lines.append("not recorded as received: " + ", ".join(lossy))
    poses = [f"{suffix_of(t)} {n}" for t, n in sorted(counts.items()) if "/pose/" in t]
    if poses:
        lines.append("poses (foxglove.PoseInFrame, not listed): " + ", ".join(poses))
    return lines


def timeline_lines(recording: Recording) -> list[str]:
    """The readable timeline: header, then one line per message that says something."""
    robot = recording.metadata.get("task", {}).get("robot") or "guide"
    timeline = Timeline(keys=Keys(robot))
    lines = _header(recording)
    width = max((len(suffix_of(e.topic)) for e in recording.entries), default=0)
    for entry in recording.entries:
        offset_s = (entry.log_time_ns - recording.start_ns) / 1e9
        channel = suffix_of(entry.topic)
        for text in _summary(timeline, entry):
            lines.append(f"{offset_s:+9.3f} s  {channel:<{width}}  {text}")
    return lines


def timeline_json(recording: Recording) -> dict[str, Any]:
    """Everything, for machines: metadata, and each message with its summary and, for JSON
    channels, its payload."""
    robot = recording.metadata.get("task", {}).get("robot") or "guide"
    timeline = Timeline(keys=Keys(robot))
    messages = []
    for entry in recording.entries:
        decoded: Any = None
        if entry.message_encoding == "json":
            try:
                decoded = from_json(entry.data)
            except ValueError:
                decoded = None
        messages.append(
            {
                "t_s": (entry.log_time_ns - recording.start_ns) / 1e9,
                "log_time_ns": entry.log_time_ns,
                "channel": entry.topic,
                "schema": entry.schema,
                "message_encoding": entry.message_encoding,
                "summary": _summary(timeline, entry),
                "message": decoded,
                "bytes": len(entry.data),
            }
        )
    return {
        "file": str(recording.path),
        "metadata": recording.metadata,
        "channels": recording.counts(),
        "messages": messages,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="an MCAP file written by guide-agent run --record")
    parser.add_argument("--json", action="store_true", help="one JSON object instead of lines")


def run(args: argparse.Namespace) -> int:
    """Exit 0 with the timeline on stdout; 2 (one line) for a missing or corrupt file.

    One line per message that says something, in log-time order: the offset from the file's first
    message, the channel (after ``guide/{r}/``) and what happened, worded as the demo's timeline
    words it (what was said, the phase, the plan's placements, the outcome). The 10 Hz streams
    make a line only when something changes; the Foxglove channels (poses, the building) are
    counted in the header, not listed. ``--json`` prints everything as one JSON object instead.
    A missing, corrupt or truncated file exits 2 with one line.
    """
    recording = read_recording(args.file)
    if args.json:
        print(json.dumps(timeline_json(recording), indent=1))
    else:
        print("\n".join(timeline_lines(recording)))
    return 0
