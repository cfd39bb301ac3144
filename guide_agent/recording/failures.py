"""Write errors foxglove reports only in its log (a full disk), caught for the recorder: one
line from the recorder instead of one from foxglove per message it could not write."""

from __future__ import annotations

import logging
import re
import threading

#: The loggers foxglove's MCAP writer reports a failed write on.
FOXGLOVE_LOGGERS = ("foxglove.log_sink_set", "foxglove_py.mcap")
_MCAP = re.compile(r"McapError|MCAP (error|writer)")
_OS_MESSAGE = re.compile(r'message: "([^"]+)"')


class WriteFailures(logging.Filter):
    """On foxglove's loggers: an MCAP write error is noted (the recorder asks with
    :meth:`take`) and not logged; the rest passes. Foxglove may log from a thread of its own,
    so the note is the process's, not a thread's: with two recorders in one process, either
    may hear the other's (only the words of its line would change)."""

    def __init__(self) -> None:
        super().__init__()
        self._first: str | None = None
        self._lock = threading.Lock()

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if not _MCAP.search(text):
            return True
        os_error = _OS_MESSAGE.search(text)
        with self._lock:
            if self._first is None:
                self._first = os_error[1] if os_error else text
        return False

    def take(self) -> str | None:
        """The first write error since the last call (None: none)."""
        with self._lock:
            first, self._first = self._first, None
        return first


WRITE_FAILURES = WriteFailures()


def watch_write_failures() -> WriteFailures:
    """Install the filter on foxglove's loggers (once per process)."""
    for name in FOXGLOVE_LOGGERS:
        logger = logging.getLogger(name)
        if WRITE_FAILURES not in logger.filters:
            logger.addFilter(WRITE_FAILURES)
    return WRITE_FAILURES
