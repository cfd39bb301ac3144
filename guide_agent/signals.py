"""The one way the guide-agent commands handle SIGINT and SIGTERM.

A process must close its Zenoh session and stop its children before it exits, so a signal never
raises in the middle of a callback: it sets an event the main loop waits on (or, for a loop
blocked in ``input()``, raises KeyboardInterrupt, which ``input`` turns into a clean stop). The
previous handlers come back on exit, so tests that run commands in-process keep pytest's.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

log = logging.getLogger(__name__)

Handler = Callable[[int, FrameType | None], object]
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
def stop_on_signals() -> Iterator[threading.Event]:
    """SIGINT/SIGTERM set the yielded event instead of raising."""
    event = threading.Event()

    def _set(signum: int, _frame: FrameType | None) -> None:
        log.info("got signal %d: stopping", signum)
        event.set()

    with handling(_set):
        yield event


def _raise_keyboard_interrupt(_signum: int, _frame: FrameType | None) -> None:
    raise KeyboardInterrupt


@contextmanager
def sigterm_as_keyboard_interrupt() -> Iterator[None]:
    """SIGTERM ends a keyboard loop the way Ctrl-C does (so its ``finally`` still runs)."""
    with handling(_raise_keyboard_interrupt, (signal.SIGTERM,)):
        yield
