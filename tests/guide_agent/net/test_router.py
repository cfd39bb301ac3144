"""``guide-agent router``: two clients that only know the router talk through it, across a
restart of the router process; bad configuration exits 2 with one line."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from guide_agent.net.delivery import reliable_publisher, reliable_subscriber
from guide_agent.net.transport import ZenohOptions, free_port, open_session


def _router(endpoint: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "guide_agent", "router", "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()  # "router listening on ..." once it is up
    assert "router listening on" in line, proc.stderr.read() if proc.stderr else ""
    return proc


def test_clients_talk_through_the_router_and_survive_its_restart() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _router(endpoint)
    client = ZenohOptions(listen=(), connect=(endpoint,), mode="client")
    speaker, listener = open_session(client), open_session(client)
    got: list[str] = []
    arrived = threading.Event()

    def on_sample(sample: object) -> None:
        got.append(sample.payload.to_string())  # type: ignore[attr-defined]
        arrived.set()

    sub = reliable_subscriber(listener, "router/test", on_sample)
    pub = reliable_publisher(speaker, "router/test")
    try:
        time.sleep(0.5)  # the routes through the router
        pub.put("before")
        assert arrived.wait(5.0), "nothing came through the router"
        router.send_signal(signal.SIGKILL)
        router.wait(timeout=5)
        pub.put("while it is down")
        router = _router(endpoint)
        give_up = time.monotonic() + 10.0
        while "while it is down" not in got and time.monotonic() < give_up:
            time.sleep(0.05)
        assert got == ["before", "while it is down"]
    finally:
        pub.undeclare()
        sub.undeclare()
        speaker.close()
        listener.close()
        router.send_signal(signal.SIGTERM)
        try:
            rc = router.wait(timeout=30)  # a clean stop on SIGTERM (slow on a busy machine)
        except subprocess.TimeoutExpired:
            router.kill()  # never leave a router behind the test
            router.wait()
            raise
        assert rc == 0


def test_a_bad_configuration_exits_2_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "router.json5"
    bad.write_text("{ this is not json5 ", encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "guide_agent", "router", "--zenoh-config", str(bad)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("guide-agent router: error:")
    assert "router.json5" in lines[0]


def test_free_ports_come_from_below_the_kernels_own_range() -> None:
    """A port the kernel hands out itself (to a connection, to a ``:0`` listener) can never be
    one ``free_port`` gave, and each is bindable when it is given."""
    import socket

    ephemeral_low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    ports = [free_port() for _ in range(50)]
    assert all(1024 <= p < ephemeral_low for p in ports), ports
    assert len(set(ports)) > 40  # drawn, not one port over and over
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", ports[-1]))
