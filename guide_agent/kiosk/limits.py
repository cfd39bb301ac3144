"""What a kiosk takes from one page or request: as much as a person does, not what a script can
send (Ask pressed in a loop, a flood of messages, a body of megabytes)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: Asks a page may make at once, and then one every ASK_EVERY_S (a visitor correcting a typo
#: asks two or three times in a row; a task then takes minutes).
ASK_BURST = 3
ASK_EVERY_S = 5.0
ASK_TOO_FAST = "You are asking very quickly: please wait a few seconds, then ask again."
#: Messages a page may send at once, and then per second (typing sends one per keystroke).
MESSAGE_BURST = 40
MESSAGES_PER_S = 20.0
#: Messages dropped over the limit before the page is closed (1008): a script, not a person.
MESSAGES_DROPPED_MAX = 200
#: The largest HTTP request body accepted (no route takes one; a body is a mistake or abuse).
HTTP_BODY_MAX_BYTES = 16 * 1024


@dataclass
class TokenBucket:
    """``burst`` at once, then ``per_s`` a second: :meth:`take` says whether one may go now."""

    burst: float
    per_s: float
    clock: Callable[[], float] = time.monotonic
    _tokens: float = field(init=False)
    _at: float = field(init=False)

    def __post_init__(self) -> None:
        self._tokens = self.burst
        self._at = self.clock()

    def take(self) -> bool:
        now = self.clock()
        self._tokens = min(self.burst, self._tokens + (now - self._at) * self.per_s)
        self._at = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


def ask_bucket(clock: Callable[[], float] = time.monotonic) -> TokenBucket:
    return TokenBucket(burst=ASK_BURST, per_s=1.0 / ASK_EVERY_S, clock=clock)


def message_bucket(clock: Callable[[], float] = time.monotonic) -> TokenBucket:
    return TokenBucket(burst=MESSAGE_BURST, per_s=MESSAGES_PER_S, clock=clock)


class BodyLimit:
    """ASGI middleware: an HTTP request whose body is over ``max_bytes`` gets 413 and the
    connection closed, by its Content-Length before anything is read, or as a chunked body
    grows past it."""

    def __init__(self, app: ASGIApp, *, max_bytes: int = HTTP_BODY_MAX_BYTES) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers", [])).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            await _too_large(send, self.max_bytes)
            return
        seen = 0
        started = False

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise _BodyTooLargeError
            return message

        async def watched(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted, watched)
        except _BodyTooLargeError:
            if not started:
                await _too_large(send, self.max_bytes)


class _BodyTooLargeError(Exception):
    pass


async def _too_large(send: Send, max_bytes: int) -> None:
    body = f"413: a request body may hold at most {max_bytes} bytes\n".encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", b"text/plain; charset=utf-8"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
