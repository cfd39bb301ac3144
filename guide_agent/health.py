"""Watching the agent's peers through their liveliness tokens ``guide/{r}/alive/{component}``.

Zenoh reports a token's key once when the first token on it appears and once when the last one
goes (a killed process within milliseconds, a frozen one after the lease), so a set of alive
components is all the state there is. A component counts as *down* only after it was seen alive
and then went away: a deployment whose perception or dialogue holds no token is never judged by
its tokens (the silence timeouts of the behaviours still apply there).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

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
    history (so tokens declared before the agent started count too). Thread-safe: Zenoh
    threads write, the tick thread reads."""

    def __init__(
        self,
        *,
        session: zenoh.Session,
        keys: Keys,
        on_change: Callable[[], None] = lambda: None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.session = session
        self.keys = keys
        self.on_change = on_change
        self.clock = clock
        self._lock = threading.Lock()
        self._alive: set[str] = set()
        self._seen: set[str] = set()
        self._down_since: dict[str, float] = {}
        self._deaths: dict[str, int] = {}
        self._events: list[PeerEvent] = []
        self._sub: zenoh.Subscriber[None] | None = None

    def start(self) -> None:
        if self._sub is None:
            self._sub = self.session.liveliness().declare_subscriber(
                self.keys.alive_any, self._on_sample, history=True
            )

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
                    self._down_since.pop(component, None)
                elif component in self._alive:
                    self._alive.discard(component)
                    self._down_since[component] = now
                    self._deaths[component] = self._deaths.get(component, 0) + 1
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

    def down(self, component: str) -> bool:
        """Seen alive once, gone now."""
        with self._lock:
            return component in self._seen and component not in self._alive

    def deaths(self, component: str) -> int:
        """How many times the component went away (a task compares before and after)."""
        with self._lock:
            return self._deaths.get(component, 0)

    def down_for_s(self, component: str) -> float | None:
        with self._lock:
            since = self._down_since.get(component)
        return None if since is None else self.clock() - since

    def events(self) -> list[PeerEvent]:
        with self._lock:
            return list(self._events)
