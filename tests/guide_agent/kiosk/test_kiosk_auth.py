"""The kiosk's token gate on near misses: a prefix, one character off, another case, an empty
header or query, and a route's own key used anywhere else. Each must get 401; the token
itself, by each way it may come, gets through (guide_agent/kiosk/auth.py)."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx
import pytest
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import PlainTextResponse
from starlette.routing import Route

from guide_agent.kiosk.auth import COOKIE, TokenGate, route_key

TOKEN = "kiosk-token-Abc123-xyz789"


async def _ok(_request: Request) -> PlainTextResponse:
    return PlainTextResponse("ok")


class Client:
    """Requests straight into the app (httpx's ASGI transport: no server, no socket)."""

    def __init__(self) -> None:
        self.app = Starlette(
            routes=[
                Route("/", _ok),
                Route("/route/{request_id}", _ok, methods=["GET", "POST"]),
                Route("/api/state", _ok),
            ],
            middleware=[Middleware(TokenGate, token=TOKEN)],
        )
        self.cookies: dict[str, str] = {}

    def request(self, method: str, path: str, **kw: Any) -> httpx.Response:
        async def go() -> httpx.Response:
            transport = httpx.ASGITransport(app=self.app)
            async with httpx.AsyncClient(
                transport=transport, base_url="http://127.0.0.1", cookies=self.cookies
            ) as c:
                return await c.request(method, path, **kw)

        return asyncio.run(go())

    def get(self, path: str, **kw: Any) -> httpx.Response:
        return self.request("GET", path, **kw)

    def post(self, path: str, **kw: Any) -> httpx.Response:
        return self.request("POST", path, **kw)


@pytest.fixture
def client() -> Client:
    return Client()


def _flip(c: str) -> str:
    return "b" if c != "b" else "c"


NEAR_MISSES = [
    TOKEN[:-1],  # a prefix
    TOKEN[:8],
    TOKEN + "x",  # the token and more
    TOKEN[:-1] + _flip(TOKEN[-1]),  # one character off, last
    _flip(TOKEN[0]) + TOKEN[1:],  # one character off, first
    TOKEN.upper(),  # another case
    TOKEN.lower(),
    "",
]


@pytest.mark.parametrize("presented", NEAR_MISSES)
def test_a_near_miss_is_refused_every_way_it_may_come(client: Client, presented: str) -> None:
    assert client.get("/", params={"token": presented}).status_code == 401
    assert client.get("/", headers={"Authorization": f"Bearer {presented}"}).status_code == 401
    assert client.get("/", headers={"X-Kiosk-Token": presented}).status_code == 401
    client.cookies = {COOKIE: presented or "-"}
    assert client.get("/").status_code == 401
    client.cookies = {}


def test_the_token_itself_gets_through_every_way(client: Client) -> None:
    assert client.get("/", params={"token": TOKEN}).status_code == 200
    assert client.get("/", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
    assert client.get("/", headers={"X-Kiosk-Token": TOKEN}).status_code == 200
    client.cookies = {COOKIE: TOKEN}
    assert client.get("/").status_code == 200
    client.cookies = {}
    assert client.get("/").status_code == 401  # nothing presented
    assert client.get("/", headers={"Authorization": "Bearer "}).status_code == 401
    assert client.get("/", params={"token": " " + TOKEN}).status_code == 401
    assert client.get("/", headers={"Authorization": f"Basic {TOKEN}"}).status_code == 401


def test_a_route_key_opens_its_route_only(client: Client) -> None:
    key = route_key(TOKEN, "kiosk-1-abcd")
    assert client.get("/route/kiosk-1-abcd", params={"key": key}).status_code == 200
    assert client.get("/route/kiosk-1-abce", params={"key": key}).status_code == 401
    assert client.get("/route/kiosk-1-abcd", params={"key": key[:-1]}).status_code == 401
    assert client.get("/route/kiosk-1-abcd", params={"key": key.upper()}).status_code == 401
    assert client.get("/api/state", params={"key": key}).status_code == 401
    assert client.post("/route/kiosk-1-abcd", params={"key": key}).status_code == 401
    # the key is not the token: it opens nothing as one
    assert client.get("/", params={"token": key}).status_code == 401


def test_a_token_of_exactly_the_minimum_length_is_taken_one_shorter_is_not() -> None:
    from guide_agent.kiosk.auth import MIN_TOKEN_CHARS, read_token

    assert read_token("k" * MIN_TOKEN_CHARS, None) == "k" * MIN_TOKEN_CHARS
    with pytest.raises(ValueError, match=f"at least {MIN_TOKEN_CHARS}"):
        read_token("k" * (MIN_TOKEN_CHARS - 1), None)
    assert MIN_TOKEN_CHARS == 16  # the documented minimum (docs/kiosk.md)


def test_only_a_token_in_the_address_is_kept_as_a_cookie(client: Client) -> None:
    """The kiosk's browser opens ``/?token=...`` once and keeps it (HttpOnly, same site);
    a program that sends a header each time gets no cookie it did not ask for."""
    opened = client.get("/", params={"token": TOKEN})
    cookie = opened.headers.get("set-cookie", "")
    assert cookie.startswith(f"{COOKIE}={TOKEN};") and "HttpOnly" in cookie
    assert "SameSite=Strict" in cookie
    for headers in ({"Authorization": f"Bearer {TOKEN}"}, {"X-Kiosk-Token": TOKEN}):
        assert "set-cookie" not in client.get("/", headers=headers).headers
