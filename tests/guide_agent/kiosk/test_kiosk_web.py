"""The kiosk server without a browser: the token gate on every route and websocket, what a
page may send (malformed messages get an error and the connection stays), the command's bad
options (one line, exit 2), and ``guide-agent demo --kiosk`` serving the pages until Ctrl-C.
Real HTTP (httpx) and websockets (the websockets client) on loopback."""

from __future__ import annotations

import json
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from guide_agent import cli
from guide_agent.kiosk.app import KioskSettings, create_app
from guide_agent.kiosk.command import add_arguments, settings_from_args
from guide_agent.kiosk.server import KioskServer
from guide_agent.kiosk.suggest import Places
from guide_agent.net.transport import free_port
from guide_msgs.keys import AGENT, Keys
from tests.guide_agent.conftest import Hall, Recorder, ZenohNet
from tests.guide_agent.test_demo import processes_with

TOKEN = "kiosk-test-token-0123456789"


@pytest.fixture
def bare(zenoh_net: ZenohNet, keys: Keys, hall: Hall) -> Iterator[Callable[..., KioskServer]]:
    """A kiosk with no agent behind it (the pages and the gate only)."""
    servers: list[KioskServer] = []

    def make(*, token: str | None = None) -> KioskServer:
        settings = KioskSettings(keys=keys, places=Places.from_scenario(hall.scenario), token=token)
        server = KioskServer(create_app(session=zenoh_net.session(), settings=settings)).start()
        servers.append(server)
        return server

    try:
        yield make
    finally:
        for server in servers:
            server.stop()


def ws_url(server: KioskServer, path: str = "/ws/kiosk", token: str | None = None) -> str:
    url = server.url.replace("http://", "ws://") + path
    return url + (f"?token={token}" if token else "")


def recv(ws: ClientConnection) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(ws.recv(timeout=5.0))
    return data


# --- the token ----------------------------------------------------------------------------------


def test_with_a_token_every_route_and_websocket_requires_it(
    bare: Callable[..., KioskServer],
) -> None:
    s = bare(token=TOKEN)
    for path in ("/", "/operator", "/static/kiosk.js", "/static/operator.css", "/api/state"):
        for params in ({}, {"token": "wrong-token-0123456789"}):
            r = httpx.get(s.url + path, params=params)
            assert r.status_code == 401, (path, params)
            assert "token" in r.text and r.headers["www-authenticate"] == "Bearer"
    page = httpx.get(s.url + "/", params={"token": TOKEN})
    assert page.status_code == 200 and 'for="destination">Destination<' in page.text
    assert page.cookies.get("kiosk_token") == TOKEN  # the page's scripts need nothing more
    assert "HttpOnly" in page.headers["set-cookie"]
    with httpx.Client(base_url=s.url, cookies={"kiosk_token": TOKEN}) as c:
        assert c.get("/static/kiosk.js").status_code == 200
    bearer = httpx.get(s.url + "/api/state", headers={"Authorization": f"Bearer {TOKEN}"})
    assert bearer.status_code == 200 and bearer.json()["robot"] == "testbot"
    header = httpx.get(s.url + "/operator", headers={"X-Kiosk-Token": TOKEN})
    assert header.status_code == 200 and "Behaviour tree" in header.text
    for path in ("/ws/kiosk", "/ws/operator"):
        with pytest.raises(InvalidStatus):
            connect(ws_url(s, path))
        with pytest.raises(InvalidStatus):
            connect(ws_url(s, path, token="wrong-token-0123456789"))
    with connect(ws_url(s, token=TOKEN)) as ws:
        assert recv(ws)["type"] == "hello"
    with connect(
        ws_url(s, "/ws/operator"), additional_headers={"Cookie": f"kiosk_token={TOKEN}"}
    ) as ws:
        assert recv(ws)["type"] == "snapshot"  # no map: the kiosk was given no floor plan


def test_websockets_from_another_origin_are_refused(bare: Callable[..., KioskServer]) -> None:
    s = bare()
    with pytest.raises(InvalidStatus):
        connect(ws_url(s), origin="http://evil.example")  # type: ignore[arg-type]
    with connect(ws_url(s), origin=s.url) as ws:  # type: ignore[arg-type]
        assert recv(ws)["type"] == "hello"


# --- what a page may send -----------------------------------------------------------------------


def test_malformed_messages_get_an_error_and_the_connection_stays(
    bare: Callable[..., KioskServer], recorder: Recorder, zenoh_net: ZenohNet, keys: Keys
) -> None:
    s = bare()
    with connect(ws_url(s)) as ws:
        hello = recv(ws)
        assert hello == {
            "type": "hello",
            "ready": False,  # no agent here
            "busy": False,
            "reset_after_s": 8.0,
            "places": True,
        }
        for bad, words in [
            ("not json", "message"),
            (json.dumps({"type": "launch"}), "type"),
            (json.dumps({"type": "answer", "act": "maybe"}), "act"),
            (json.dumps({"type": "ask", "text": "x" * 201}), "text"),
            (json.dumps({"type": "suggest", "text": "a", "seq": -1}), "seq"),
            (json.dumps({"type": "ask", "text": "cafe", "extra": 1}), "extra"),
        ]:
            ws.send(bad)
            got = recv(ws)
            assert got["type"] == "error" and words in got["message"], (bad, got)
            assert "\n" not in got["message"]
        ws.send(b"\x00\x01")
        assert recv(ws) == {"type": "error", "message": "messages are JSON text, not binary"}
        ws.send(json.dumps({"type": "answer", "act": "yes"}))
        assert recv(ws)["message"] == "there is no question of yours to answer"
        ws.send(json.dumps({"type": "ask", "text": "cafe"}))
        got = recv(ws)
        assert got["type"] == "notice" and "not ready" in got["message"]
        ws.send(json.dumps({"type": "suggest", "text": "caf", "seq": 3}))
        got = recv(ws)
        assert got["type"] == "suggestions" and got["seq"] == 3
        assert [i["name"] for i in got["items"]] == ["cafe"]
        # an ordered sentinel, not a sleep: once an agent is up, a good ask goes out on the
        # kiosk's one request publisher, after anything the bad messages would have sent
        token = zenoh_net.session().liveliness().declare_token(keys.alive(AGENT))
        try:
            deadline = time.monotonic() + 10.0  # "not ready" until the kiosk sees the token
            while not httpx.get(s.url + "/api/state").json()["ready"]:
                assert time.monotonic() < deadline, "the kiosk never saw the agent"
                time.sleep(0.05)
            ws.send(json.dumps({"type": "ask", "text": "cafe"}))
            reply = recv(ws)
            assert reply["type"] == "asked", reply
            assert recorder.wait_for(lambda _: bool(recorder.on("dialogue/request")))
            assert [r["destination"] for r in recorder.on("dialogue/request")] == ["cafe"]
        finally:
            token.undeclare()


def test_an_oversized_message_closes_only_that_connection(
    bare: Callable[..., KioskServer],
) -> None:
    s = bare()
    with connect(ws_url(s)) as ws, connect(ws_url(s)) as other:
        recv(ws), recv(other)
        ws.send("x" * 100_000)
        with pytest.raises(ConnectionClosed):
            recv(ws)
        other.send(json.dumps({"type": "suggest", "text": "exit"}))
        assert recv(other)["type"] == "suggestions"


# --- the command line ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--host", "0.0.0.0"], "--host 0.0.0.0 would open the kiosk to the network"),
        (["--host", "192.168.1.5"], "--token"),
        (["--token", "short"], "at least 16"),
        (["--token", "has spaces in this token"], "without spaces"),
        (["--token", TOKEN, "--token-file", "t.txt"], "not both"),
        (["--token-file", "/nonexistent/token"], "cannot read the token file"),
        (["--port", "70000"], "--port must be in 0..65535"),
        (["--reset-after-s", "nan"], "--reset-after-s"),
        (["--task-timeout-s", "0"], "--task-timeout-s"),
        (["no_such_scenario"], "no_such_scenario"),
        (["--robot", "a/b"], "robot id"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["kiosk", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("guide-agent kiosk: error: ") and "\n" not in err, err
    assert words in err, err


def test_another_host_with_a_token_is_accepted(tmp_path: Path) -> None:
    import argparse

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    token_file = tmp_path / "token"
    token_file.write_text(f"{TOKEN}\n")
    for argv in (
        ["--host", "0.0.0.0", "--token", TOKEN],
        ["--host", "::", "--token-file", str(token_file)],
    ):
        assert settings_from_args(parser.parse_args(argv)).token == TOKEN


def test_a_port_in_use_exits_2(zenoh_net: ZenohNet, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        argv = ["kiosk", "--port", str(port), "--connect", zenoh_net.endpoint]
        assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"guide-agent kiosk: error: cannot listen on 127.0.0.1:{port}"), err


# --- the demo -----------------------------------------------------------------------------------


def test_demo_with_kiosk_prints_the_urls_and_serves_until_interrupted(hall: Hall) -> None:
    robot = f"demok{uuid.uuid4().hex[:8]}"
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "guide_agent", "demo", str(hall.root), "--kiosk"]
        + ["--kiosk-port", str(port), "--time-scale", "20", "--robot", robot, "--no-pictures"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    assert proc.stdout is not None
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout or []], daemon=True).start()
    out: list[str] = []
    try:
        deadline = time.monotonic() + 90.0
        while not any("the kiosk stays open" in x for x in out):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(out)
            try:
                out.append(lines.get(timeout=1.0))
            except queue.Empty:
                continue
        text = "".join(out)
        assert f"kiosk: http://127.0.0.1:{port}/\n" in text
        assert f"operator: http://127.0.0.1:{port}/operator\n" in text
        assert "task succeeded" in text  # the scripted visitor still went first
        page = httpx.get(f"http://127.0.0.1:{port}/")
        assert page.status_code == 200 and "Ask the guide robot" in page.text
        state = httpx.get(f"http://127.0.0.1:{port}/api/state").json()
        assert state["robot"] == robot and state["ready"] and not state["busy"]
        assert httpx.get(f"http://127.0.0.1:{port}/operator").status_code == 200
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, proc.stderr.read() if proc.stderr else ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert processes_with(f"--robot {robot}") == []


# --- abuse: floods, big bodies, slow and churning clients -----------------------------------------


def test_a_flood_of_messages_is_dropped_said_once_then_the_page_is_closed(
    bare: Callable[..., KioskServer],
) -> None:
    """No person types 300 messages at once: past the burst they are dropped, the page told
    once, and a page that goes on is closed (1008); the next page is served as usual."""
    from guide_agent.kiosk.app import TOO_MANY_MESSAGES
    from guide_agent.kiosk.limits import MESSAGE_BURST, MESSAGES_DROPPED_MAX

    s = bare()
    got: list[dict[str, Any]] = []
    with connect(ws_url(s)) as ws:
        recv(ws)  # hello
        for i in range(MESSAGE_BURST + MESSAGES_DROPPED_MAX + 20):
            try:
                ws.send(json.dumps({"type": "suggest", "text": "caf", "seq": i}))
            except ConnectionClosed:
                break
        with pytest.raises(ConnectionClosed) as closed:
            while True:
                got.append(recv(ws))
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    notices = [m for m in got if m["type"] == "notice"]
    assert notices == [{"type": "notice", "message": TOO_MANY_MESSAGES}]
    answered = [m for m in got if m["type"] == "suggestions"]
    assert MESSAGE_BURST <= len(answered) < MESSAGE_BURST + 20  # the burst, and what refilled
    with connect(ws_url(s)) as again:
        recv(again)
        again.send(json.dumps({"type": "suggest", "text": "caf", "seq": 1}))
        assert recv(again)["type"] == "suggestions"


def test_a_request_body_over_16_kib_gets_413_without_being_read(
    bare: Callable[..., KioskServer],
) -> None:
    s = bare()
    assert httpx.request("GET", s.url + "/api/state", content=b"x" * 100).status_code == 200
    big = httpx.request("GET", s.url + "/api/state", content=b"x" * (16 * 1024 + 1))
    assert big.status_code == 413 and "16384 bytes" in big.text
    # a client that announces a gigabyte is answered before it sends any of it
    with socket.create_connection(("127.0.0.1", s.port), timeout=5.0) as raw:
        raw.sendall(b"POST /api/state HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000000\r\n\r\n")
        assert raw.recv(64).startswith(b"HTTP/1.1 413")


def test_slow_clients_do_not_hold_up_the_others(bare: Callable[..., KioskServer]) -> None:
    """Twenty connections that send half a request and wait, and a page that never reads what
    it is sent: meanwhile every other request is answered at once."""
    import contextlib

    s = bare()
    stack = contextlib.ExitStack()
    stalled = []
    for _ in range(20):
        raw = socket.create_connection(("127.0.0.1", s.port), timeout=5.0)
        raw.sendall(b"GET /api/state HTTP/1.1\r\nHost: x\r\nX-Slow: ")  # never finished
        stalled.append(raw)
    try:
        deaf = stack.enter_context(connect(ws_url(s)))  # asks and never reads the answers
        for i in range(30):
            deaf.send(json.dumps({"type": "suggest", "text": "c", "seq": i}))
        for _ in range(10):
            t0 = time.monotonic()
            assert httpx.get(s.url + "/api/state", timeout=5.0).status_code == 200
            assert time.monotonic() - t0 < 1.0
        with connect(ws_url(s)) as ws:
            recv(ws)
            ws.send(json.dumps({"type": "suggest", "text": "caf", "seq": 1}))
            assert recv(ws)["type"] == "suggestions"
    finally:
        stack.close()
        for raw in stalled:
            raw.close()


def test_a_thousand_pages_opened_and_closed_leave_it_serving(
    bare: Callable[..., KioskServer],
) -> None:
    """1,000 connects and disconnects, as fast as this client goes (well within a minute):
    afterwards no page is left counted, no file descriptor held, and a page is served."""
    import os

    s = bare()
    fds_before = len(os.listdir("/proc/self/fd"))
    t0 = time.monotonic()
    for _ in range(1000):
        with connect(ws_url(s)) as ws:
            assert recv(ws)["type"] == "hello"
    took_s = time.monotonic() - t0
    assert took_s < 60.0
    deadline = time.monotonic() + 5.0
    while httpx.get(s.url + "/api/state").json()["visitors"] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert httpx.get(s.url + "/api/state").json()["visitors"] == 0
    assert len(os.listdir("/proc/self/fd")) <= fds_before + 10
    with connect(ws_url(s)) as ws:
        recv(ws)
        ws.send(json.dumps({"type": "suggest", "text": "caf", "seq": 1}))
        assert recv(ws)["type"] == "suggestions"
