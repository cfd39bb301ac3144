"""Serving the kiosk app with uvicorn on a thread of its own."""

from __future__ import annotations

import logging
import socket
import threading
import time

import uvicorn
from starlette.types import ASGIApp

log = logging.getLogger(__name__)

#: Largest websocket message accepted from a page (the biggest is an Ask: a few hundred bytes).
WS_MAX_BYTES = 64 * 1024


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on (host, port); OSError (e.g. the port is in use) as it is."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


class KioskServer:
    """uvicorn serving ``app`` on ``host:port`` until :meth:`stop`.

    On its own thread so that the process's signals stay with ``guide_agent/signals.py`` (uvicorn
    on the main thread would take SIGINT/SIGTERM over and re-raise them after its shutdown, before
    the Zenoh session is closed). The listening socket is bound here, before the thread starts, so
    a port in use is an OSError at once and port 0 gives a free port whose number is known.
    """

    def __init__(self, app: ASGIApp, *, host: str = "127.0.0.1", port: int = 0) -> None:
        self.host = host
        self.sock = bind(host, port)
        self.port = int(self.sock.getsockname()[1])
        config = uvicorn.Config(
            app,
            log_level="warning",
            access_log=False,
            lifespan="on",
            ws_max_size=WS_MAX_BYTES,
            ws_ping_interval=10.0,
            ws_ping_timeout=20.0,
        )
        self._server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def start(self, *, timeout_s: float = 10.0) -> KioskServer:
        """Serve on a thread; return once it accepts connections (RuntimeError if it fails)."""
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": [self.sock]}, name="kiosk-http", daemon=True
        )
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self._server.started:
            if not self._thread.is_alive():
                raise RuntimeError("the kiosk's web server stopped while starting (see the log)")
            if time.monotonic() > deadline:
                raise RuntimeError(f"the kiosk's web server did not start within {timeout_s:g} s")
            time.sleep(0.02)
        log.info("kiosk at %s/ (operator: %s/operator)", self.url, self.url)
        return self

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self, *, timeout_s: float = 10.0) -> None:
        """Close the websockets, run the app's shutdown, stop the thread."""
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            if self._thread.is_alive():
                log.warning("the kiosk's web server did not stop within %.0f s", timeout_s)
            self._thread = None
        self.sock.close()

    def __enter__(self) -> KioskServer:
        return self.start()

    def __exit__(self, *_: object) -> None:
        self.stop()
