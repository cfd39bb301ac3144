"""Watching the agent's peers through their liveliness tokens ``guide/{r}/alive/{component}``."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from guide_msgs.keys import Keys

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PeerEvent:
    """A component came up or went down (monotonic seconds)."""

    component: str
    alive: bool
    at_s: float


class PeerWatch:
    """Which components hold their liveliness token now, fed by a liveliness subscriber with
    history (so tokens declared before the agent started count too). ``grace_s``: wall
    seconds a component may be gone before it counts as down (absent: 0). Thread-safe: Zenoh
    threads write, the tick thread reads.

    Zenoh reports a token's key once when the first token on it appears and once when the last one
    goes (a killed process within milliseconds, a frozen one after the lease), so a set of alive
    components is all the state there is. A component counts as *down* only after it was seen alive
    and then went away: a deployment whose perception or dialogue holds no token is never judged by
    its tokens (the silence timeouts of the behaviours still apply there).

    A peer across a Wi-Fi link or a router (the dialogue screen) loses its token whenever the link
    drops for a moment, and delivery recovers what was said meanwhile (guide_agent/net/delivery.py):
    a component with a *grace* counts as down only once it has been gone for that long, and an
    absence shorter than its grace is no death at all.
    """

    def __init__(
        self,
        *,
        watch: Callable[[str, Callable[[zenoh.Sample], None]], Any],
        keys: Keys,
        on_change: Callable[[], None] = lambda: None,
        clock: Callable[[], float] = time.monotonic,
        grace_s: Mapping[str, float] | None = None,
    ) -> None:
        self.watch = watch
        self.keys = keys
        self.on_change = on_change
        self.clock = clock
        self.grace_s = dict(grace_s or {})
        self._lock = threading.Lock()
        self._alive: set[str] = set()
        self._seen: set[str] = set()
        self._down_since: dict[str, float] = {}
        #: past absences longer than the component's grace (deaths), per component
        self._deaths: dict[str, int] = {}
        self._events: list[PeerEvent] = []
        self._sub: Any = None

    def start(self) -> None:
        """Subscribe to the tokens (through ``watch``: ``Bus.liveliness_watch``, with history)."""
        if self._sub is None:
            self._sub = self.watch(self.keys.alive_any, self._on_sample)

    def stop(self) -> None:
        if self._sub is not None:
            try:
                self._sub.undeclare()
            except Exception as exc:  # a closed session has nothing left to undeclare
                log.debug("liveliness subscriber undeclare failed: %s", exc)
            self._sub = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh thread: record the change, then wake whoever reacts to it."""
        try:
            component = str(sample.key_expr).rsplit("/", 1)[-1]
            alive = sample.kind == zenoh.SampleKind.PUT
            now = self.clock()
            with self._lock:
                if alive:
                    self._alive.add(component)
                    self._seen.add(component)
                    since = self._down_since.pop(component, None)
                    if since is not None and now - since >= self._grace(component):
                        self._deaths[component] = self._deaths.get(component, 0) + 1
                elif component in self._alive:
                    self._alive.discard(component)
                    self._down_since[component] = now
                else:
                    return
                self._events.append(PeerEvent(component, alive, now))
                del self._events[:-256]  # bounded: the agent runs for days
            log.log(
                logging.INFO if alive else logging.WARNING,
                "peer %s %s",
                component,
                "is up" if alive else "died (liveliness token withdrawn)",
            )
            self.on_change()
        except Exception:  # never raise into Zenoh
            log.exception("liveliness sample")

    # --- what the tree reads ------------------------------------------------------------------

    def alive(self, component: str) -> bool:
        with self._lock:
            return component in self._alive

    def _grace(self, component: str) -> float:
        return self.grace_s.get(component, 0.0)

    def _gone_too_long(self, component: str) -> bool:
        """Gone now, for at least its grace (caller holds the lock)."""
        since = self._down_since.get(component)
        return since is not None and self.clock() - since >= self._grace(component)

    def down(self, component: str) -> bool:
        """Seen alive once, gone now, for longer than its grace."""
        with self._lock:
            return component in self._seen and self._gone_too_long(component)

    def deaths(self, component: str) -> int:
        """How many times the component went away for longer than its grace, the current
        absence included (a task compares before and after)."""
        with self._lock:
            return self._deaths.get(component, 0) + int(self._gone_too_long(component))

    def down_for_s(self, component: str) -> float | None:
        with self._lock:
            since = self._down_since.get(component)
        return None if since is None else self.clock() - since

    def events(self) -> list[PeerEvent]:
        with self._lock:
            return list(self._events)
