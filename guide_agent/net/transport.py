"""Opening Zenoh sessions the same way in every process, and decoding payloads safely."""

from __future__ import annotations

import json
import logging
import random
import socket
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import zenoh
from pydantic import BaseModel, ValidationError

from svp.errors import condense

log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
#: Connect endpoints are retried for as long as the process runs (a router restarts, Wi-Fi
#: comes back): first after 0.25 s, then backing off to every 1 s. A client session's
#: ``zenoh.open`` waits for its router; a peer's returns at once and connects when it can.
CONNECT_RETRY = {
    "connect/timeout_ms": -1,
    "connect/exit_on_failure": False,
    "connect/retry": {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2},
}

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class ZenohOptions:
    """The options shared by every Zenoh command (docs/interfaces.md)."""

    listen: Sequence[str] = (DEFAULT_LISTEN,)
    connect: Sequence[str] = ()
    config_file: Path | None = None
    mode: str = "peer"
    extra: dict[str, object] = field(default_factory=dict)  # json5 path -> value overrides


def make_config(options: ZenohOptions) -> zenoh.Config:
    """Peer mode, explicit endpoints, multicast scouting and shared memory off, unless a config
    file says otherwise.

    Explicit endpoints matter: default endpoints bind every interface and multicast scouting
    does not find peers on loopback here (docs/sources.md). Shared memory is off: every message
    here is small JSON, and Zenoh's implicit shared memory for those over 3 kB cost more than it
    saved (docs/RELIABILITY.md, "Shared memory off"). Under CPU load it drops a buffer the
    receiver has not mapped within its watchdog's 100 ms (then recovered a heartbeat late);
    each peer's 16 MB pool stays mapped in the others after that peer dies, so memory grew at
    every restart; and a process killed with SIGKILL leaves its pool in /dev/shm.
    """
    if options.config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(options.config_file))
        except Exception as exc:
            raise ValueError(f"cannot read Zenoh config {options.config_file}: {exc}") from exc
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(options.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/delay", "0")
        conf.insert_json5("transport/shared_memory/enabled", "false")
    if options.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
    if options.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
        if options.config_file is None:
            for path, value in CONNECT_RETRY.items():
                conf.insert_json5(path, json.dumps(value))
    for path, value in options.extra.items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def open_session(options: ZenohOptions) -> zenoh.Session:
    """Open a session; the caller must ``close()`` it (callback holders hang at exit otherwise)."""
    return zenoh.open(make_config(options))


#: Longest piece of a log line or a reply error that comes from someone else's input.
MAX_LINE_CHARS = 300


def one_line(text: str, *, limit: int = MAX_LINE_CHARS) -> str:
    """``text`` as one printable line of at most ``limit`` characters (payloads may put
    newlines and control characters into field names that error messages repeat)."""
    flat = " ".join("".join(c if c.isprintable() else " " for c in text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def decode(model: type[M], payload: bytes, *, key: str) -> M | None:
    """Parse one payload; on bad input log one line naming the key and the problem, return None."""
    try:
        return model.model_validate_json(payload)
    except ValidationError as exc:
        log.warning(
            "dropped malformed %s on %s: %s",
            model.__name__,
            one_line(key),
            one_line(condense(exc, where="payload")),
        )
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        log.warning(
            "dropped malformed %s on %s: %s", model.__name__, one_line(key), one_line(str(exc))
        )
    return None


def _ephemeral_low() -> int:
    """The first port the kernel hands out for connections and ``:0`` listeners."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_port() -> int:
    """A TCP port on loopback that nobody uses right now (tests, the demo, benchmarks).

    Drawn below the kernel's ephemeral range: a port the kernel picked itself (``bind(0)``)
    may be handed to another process's connection or ``:0`` listener before the caller binds
    it, a port below that range only to someone who asks for it by number."""
    high = _ephemeral_low() - 1
    low = max(1024, high - 12_000)
    for _ in range(200):
        port = _RANDOM.randint(low, high)
        with socket.socket() as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    with socket.socket() as sock:  # a crowded range: let the kernel pick
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


_RANDOM = random.SystemRandom()  # every process draws its own ports


def undeclare_all(handles: list[Any]) -> None:
    """Undeclare subscribers, queryables and tokens, newest first, and forget them; one that
    fails (its session already closed) is only logged, so shutdown always completes."""
    for handle in reversed(handles):
        try:
            handle.undeclare()
        except Exception as exc:  # a closed session: nothing left to undeclare
            log.debug("undeclare failed: %s", exc)
    handles.clear()
