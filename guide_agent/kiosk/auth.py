"""Who may open the kiosk's pages: loopback only, unless a token guards every route."""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import logging
import re
from http.cookies import SimpleCookie
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from starlette.responses import PlainTextResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger(__name__)

COOKIE = "kiosk_token"
#: The paths a route's own key opens (the phone page, its map, its QR code).
_ROUTE_PATH = re.compile(r"^/route/([^/]+)(?:/map\.svg|/qr\.png)?$")
#: Shortest token accepted (a guessable token guards nothing).
MIN_TOKEN_CHARS = 16


def route_key(token: str, request_id: str) -> str:
    """The key that opens one route's phone page on a kiosk guarded by ``token``: a phone is
    given this, never the token itself."""
    digest = hmac.new(token.encode(), request_id.encode(), hashlib.sha256).hexdigest()
    return digest[:24]


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_token(token: str | None, token_file: Path | None) -> str | None:
    """The token from ``--token`` or ``--token-file`` (ValueError, one line, on a bad one)."""
    if token is not None and token_file is not None:
        raise ValueError("give --token or --token-file, not both")
    if token_file is not None:
        try:
            token = token_file.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"cannot read the token file {token_file}: {exc}") from None
    if token is None:
        return None
    if len(token) < MIN_TOKEN_CHARS or not token.isprintable() or " " in token:
        raise ValueError(
            f"the token must be at least {MIN_TOKEN_CHARS} printable characters without spaces "
            "(e.g. python3 -c 'import secrets; print(secrets.token_urlsafe())')"
        )
    return token


def check_host(host: str, token: str | None) -> None:
    """ValueError (one line) when ``host`` is not loopback and no token guards the pages."""
    if not is_loopback(host) and token is None:
        raise ValueError(
            f"--host {host} would open the kiosk to the network: give --token T or "
            "--token-file F too (every page and websocket then requires it)"
        )


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}


def same_origin(scope: Scope) -> bool:
    """A websocket's Origin (when the browser sends one) is the page's own host."""
    headers = _headers(scope)
    origin = headers.get("origin")
    if origin is None:
        return True
    return urlsplit(origin).netloc.lower() == headers.get("host", "").lower()


class TokenGate:
    """ASGI middleware: the token on every http request and websocket;
    ``token`` None lets everything through but still refuses cross-origin websockets.

    The server binds to 127.0.0.1 by default. Another ``--host`` is refused (one line) unless a
    token is given; with a token, every route and websocket asks for it, as the ``token`` query
    parameter, an ``Authorization: Bearer`` header or an ``X-Kiosk-Token`` header; a page opened
    with ``?token=`` gets it back as an HttpOnly cookie, so its scripts, styles and websockets
    need nothing more. A request without it gets 401; a websocket is refused before it opens.
    Websockets from another origin (a web page elsewhere driving the visitor's browser) are
    refused with or without a token. A route's phone page is also opened by that route's own key
    (``?key=``, :func:`route_key`), which opens nothing else.
    """

    def __init__(self, app: ASGIApp, *, token: str | None) -> None:
        self.app = app
        self.token = token

    def _presented(self, scope: Scope) -> tuple[str | None, bool]:
        """(the token the request carries, whether it came in the query)."""
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if query.get("token"):
            return query["token"][0], True
        headers = _headers(scope)
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip(), False
        if "x-kiosk-token" in headers:
            return headers["x-kiosk-token"], False
        cookie = SimpleCookie()
        try:
            cookie.load(headers.get("cookie", ""))
        except Exception:  # a malformed cookie header carries no token
            return None, False
        morsel = cookie.get(COOKIE)
        return (morsel.value if morsel is not None else None), False

    def _valid(self, presented: str | None) -> bool:
        if self.token is None:
            return True
        return presented is not None and hmac.compare_digest(
            presented.encode("utf-8", "replace"), self.token.encode()
        )

    def _route_key_fits(self, scope: Scope) -> bool:
        """A phone holds a route's own key, not the token: it opens that route's pages only
        (``/route/{request_id}``, its map and its QR code), read-only."""
        if self.token is None or scope.get("method", "GET") not in ("GET", "HEAD"):
            return False
        m = _ROUTE_PATH.match(str(scope.get("path", "")))
        key = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("key")
        if m is None or not key:
            return False
        expected = route_key(self.token, unquote(m.group(1)))
        return hmac.compare_digest(key[0].encode("utf-8", "replace"), expected.encode())

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        presented, in_query = self._presented(scope)
        if scope["type"] == "websocket":
            if not same_origin(scope) or not self._valid(presented):
                log.warning("websocket refused: %s", scope.get("path"))
                await send({"type": "websocket.close", "code": 1008})
                return
            await self.app(scope, receive, send)
            return
        if not self._valid(presented) and not self._route_key_fits(scope):
            response = PlainTextResponse(
                "401: this kiosk requires its token (?token=..., or the header "
                "Authorization: Bearer ...)\n",
                status_code=401,
                headers={"WWW-Authenticate": "Bearer"},
            )
            await response(scope, receive, send)
            return
        if self.token is None or not in_query:
            await self.app(scope, receive, send)
            return

        async def send_with_cookie(message: Message) -> None:
            if message["type"] == "http.response.start":
                cookie = f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/"
                message = {
                    **message,
                    "headers": [*message.get("headers", []), (b"set-cookie", cookie.encode())],
                }
            await send(message)

        await self.app(scope, receive, send_with_cookie)
