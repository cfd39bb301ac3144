"""The one way the guide-agent commands stop on SIGINT and SIGTERM: at any instant, cleanly."""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

log = logging.getLogger(__name__)

Handler = Callable[[int, FrameType | None], object]
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest(threading.Event):
    """Set by the first SIGINT or SIGTERM; ``signum`` says which (0: none yet).

    A signal never raises: a process must close its Zenoh session and stop its children
    before it exits, and an exception raised at a random instant can be swallowed (trimesh's
    optional imports catch BaseException) or unwind native frames. The command's main loop
    waits on the event, and its start-up looks at it between steps, so a stop during start-up
    ends it at the next step. A second signal, for an operator who will not wait, exits at once
    (``os._exit(128 + signum)``): nothing is flushed, and peers see the process's liveliness
    tokens go when its Zenoh lease ends."""

    def __init__(self) -> None:
        super().__init__()
        self.signum = 0

    def exit_code(self, done: int = 0) -> int:
        """``done`` when no signal came, else the shell's convention (128 + signal number)."""
        return 128 + self.signum if self.signum else done


_current: StopRequest | None = None


@contextmanager
def handling(
    handler: Handler, signals: tuple[signal.Signals, ...] = STOP_SIGNALS
) -> Iterator[None]:
    """Install ``handler`` for ``signals`` for the duration of the block (main thread only)."""
    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """SIGINT/SIGTERM set the yielded event instead of raising. Nested blocks share the
    outermost one's event (the command line installs it first thing, before any import a
    signal could interrupt), so a signal that came during start-up is still seen."""
    global _current
    if _current is not None:
        yield _current
        return
    request = StopRequest()

    def _set(signum: int, _frame: FrameType | None) -> None:
        if request.is_set():
            log.warning("second signal %d: exiting now", signum)
            os._exit(128 + signum)
        log.info("got signal %d: stopping", signum)
        request.signum = signum
        request.set()

    _current = request
    try:
        with handling(_set):
            yield request
    finally:
        _current = None


def stop_requested() -> bool:
    """Whether a SIGINT or SIGTERM came (a start-up step checks before a long one)."""
    return _current is not None and _current.is_set()


def _raise_keyboard_interrupt(_signum: int, _frame: FrameType | None) -> None:
    raise KeyboardInterrupt


@contextmanager
def sigterm_as_keyboard_interrupt() -> Iterator[None]:
    """SIGINT and SIGTERM end a keyboard loop blocked in ``input()`` the way Ctrl-C does (so
    its ``finally`` still runs)."""
    with handling(_raise_keyboard_interrupt):
        yield
