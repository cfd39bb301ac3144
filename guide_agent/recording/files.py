"""Names of the recorded files, and finding a task's file once the recorder has closed it; no
foxglove or mcap import, so that the demo can use it to say where the files are.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterable
from pathlib import Path

SUFFIX = ".mcap"
#: every MCAP file ends with this magic; a file without it is still being written (or was cut)
MCAP_MAGIC = b"\x89MCAP0\r\n"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_MAX_ID_CHARS = 80


def safe_id(request_id: str) -> str:
    """The request id with every run of unsafe characters as one ``_`` (and no leading dot)."""
    safe = _UNSAFE.sub("_", request_id).lstrip(".")[:_MAX_ID_CHARS]
    return safe or "_"


def file_name(request_id: str, *, at_ns: int, attempt: int = 0) -> str:
    """The file of a task that starts ``at_ns`` (ns since the epoch); ``attempt`` > 0 when a
    file of that name already exists.

    A file is named ``<UTC time>_<request id>.mcap`` (``20250101T120000.123Z_visitor-1-ab12.mcap``):
    sorted by name is sorted by time, and the request id, reduced to safe characters, says whose
    task it holds.
    """
    seconds, ns = divmod(at_ns, 1_000_000_000)
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(seconds)) + f".{ns // 1_000_000:03d}Z"
    again = f"-{attempt}" if attempt else ""
    return f"{stamp}{again}_{safe_id(request_id)}{SUFFIX}"


def is_finished(path: Path) -> bool:
    """Whether the writer has closed ``path`` (it ends with the MCAP magic)."""
    try:
        with path.open("rb") as f:
            f.seek(0, 2)
            if f.tell() < 2 * len(MCAP_MAGIC):
                return False
            f.seek(-len(MCAP_MAGIC), 2)
            return f.read() == MCAP_MAGIC
    except OSError:
        return False


def recordings_of(directory: Path, request_ids: Iterable[str]) -> dict[str, list[Path]]:
    """The files in ``directory`` of each request id, oldest first (one per task; more only
    when the same request id was served twice)."""
    wanted = {rid: f"_{safe_id(rid)}{SUFFIX}" for rid in request_ids}
    found: dict[str, list[Path]] = {rid: [] for rid in wanted}
    try:
        names = sorted(p for p in directory.iterdir() if p.name.endswith(SUFFIX))
    except OSError:
        return found
    for path in names:
        for rid, ending in wanted.items():
            if path.name.endswith(ending):
                found[rid].append(path)
    return found


def wait_for_recordings(
    directory: Path, request_ids: Iterable[str], *, timeout_s: float
) -> dict[str, list[Path]]:
    """:func:`recordings_of`, once every request has a finished file or ``timeout_s`` wall
    seconds have passed (the recorder closes a file just after the task's result)."""
    ids = list(request_ids)
    deadline = time.monotonic() + timeout_s
    while True:
        found = recordings_of(directory, ids)
        done = all(paths and all(is_finished(p) for p in paths) for paths in found.values())
        if done or time.monotonic() >= deadline:
            return found
        time.sleep(0.05)
