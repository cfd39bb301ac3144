"""The kiosk's web application (Starlette): the pages, their websockets, a state route."""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar
from urllib.parse import quote

import segno
import zenoh
from pydantic import BaseModel, ValidationError
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import (
    FileResponse,
    HTMLResponse,
    JSONResponse,
    PlainTextResponse,
    Response,
)
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from guide_agent.kiosk.auth import TokenGate, route_key
from guide_agent.kiosk.bridge import Bridge
from guide_agent.kiosk.desk import RESET_AFTER_S, TASK_TIMEOUT_S, Desk
from guide_agent.kiosk.floorplan import FloorMap
from guide_agent.kiosk.limits import MESSAGES_DROPPED_MAX, BodyLimit, message_bucket
from guide_agent.kiosk.models import (
    KIOSK_IN,
    AnswerIn,
    AskIn,
    ErrorOut,
    Notice,
    RouteLinks,
    WsMessage,
)
from guide_agent.kiosk.routemap import RouteSheet, map_svg, phone_page
from guide_agent.kiosk.suggest import Places
from guide_agent.kiosk.watch import WORLD_HZ, Watch
from guide_msgs.keys import Keys
from svp.errors import condense

log = logging.getLogger(__name__)

STATIC = Path(__file__).resolve().parent / "static"
#: Messages queued for one page before it counts as stuck and is closed.
QUEUE_LIMIT = 512
#: What a page that floods the kiosk with messages is told (once) before they are dropped.
TOO_MANY_MESSAGES = "Too many messages from this page: some were ignored. Please slow down."

W = TypeVar("W", bound=WsMessage)


@dataclass(frozen=True, kw_only=True)
class KioskSettings:
    """What the app is made of beside the session (command.py fills it from the options)."""

    keys: Keys
    places: Places | None = None
    floor: FloorMap | None = None
    token: str | None = None
    visitor_id: str = "visitor"
    reset_after_s: float = RESET_AFTER_S
    task_timeout_s: float = TASK_TIMEOUT_S
    #: where a phone on the building's network reaches this kiosk (None: no QR code)
    public_url: str | None = None


class PageLink(Generic[W]):
    """One open page: what is sent to it is queued and written by one task, in order."""

    def __init__(self, ws: WebSocket) -> None:
        self.ws = ws
        self.queue: asyncio.Queue[W | None] = asyncio.Queue()
        self.closed = False
        self._close_code, self._close_reason = 1000, ""
        self._writer = asyncio.create_task(self._write())

    def send(self, message: W) -> None:
        if self.closed:
            return
        if self.queue.qsize() >= QUEUE_LIMIT:
            log.warning("a page is not reading its messages: closing it")
            self.close()
            return
        self.queue.put_nowait(message)

    def close(self, *, code: int = 1000, reason: str = "") -> None:
        """Close the page once what is queued for it is written (with ``code``)."""
        if not self.closed:
            self.closed = True
            self._close_code, self._close_reason = code, reason
            self.queue.put_nowait(None)

    async def _write(self) -> None:
        try:
            while (message := await self.queue.get()) is not None:
                await self.ws.send_text(message.to_json())
        except Exception as exc:  # the page went away mid-write
            log.debug("page writer stopped: %s", exc)
        with contextlib.suppress(Exception):
            await self.ws.close(code=self._close_code, reason=self._close_reason)

    async def finish(self) -> None:
        self.close()
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._writer, timeout=2.0)


class StateOut(BaseModel):
    robot: str
    ready: bool
    busy: bool
    visitors: int
    operators: int


def create_app(*, session: zenoh.Session, settings: KioskSettings) -> Starlette:
    """The app; its lifespan opens the Zenoh bridge on ``session`` (which stays the caller's).

    Routes:

    * ``GET /`` — the visitor page (``static/kiosk.html``);
    * ``GET /operator`` — the operator page (``static/operator.html``);
    * ``GET /static/...`` — their scripts and styles;
    * ``GET /api/state`` — ``{"robot", "ready", "busy", "visitors", "operators"}`` (JSON);
    * ``GET /route/{request_id}`` — the route told for that request, for a phone: the map and the
      steps as text; ``/route/{request_id}/map.svg`` the map (role img, "Route map"), and with a
      public URL ``/route/{request_id}/qr.png`` the QR code of the phone page's public address;
    * ``WS /ws/kiosk`` — a visitor page (messages in ``guide_agent/kiosk/models.py``);
    * ``WS /ws/operator`` — an operator page.

    The Zenoh bridge, the desk and the watch are made in the app's lifespan, on the server's event
    loop; a ticker there sends poses to operators at 10 Hz and lets the desk give up on requests
    that never got a result. Every route and websocket goes through the token gate (auth.py).
    """
    state: dict[str, object] = {}

    @contextlib.asynccontextmanager
    async def lifespan(_app: Starlette) -> AsyncIterator[None]:
        loop = asyncio.get_running_loop()
        bridge = Bridge(session=session, keys=settings.keys, loop=loop)
        desk = Desk(
            route_links=links,
            places=settings.places,
            send_request=bridge.send_request,
            send_answer=bridge.send_answer,
            ready=bridge.ready,
            visitor_id=settings.visitor_id,
            reset_after_s=settings.reset_after_s,
            task_timeout_s=settings.task_timeout_s,
        )
        watch = Watch(robot_id=settings.keys.robot, floor=settings.floor, places=settings.places)
        bridge.start(desk=desk, watch=watch)
        state.update(desk=desk, watch=watch, bridge=bridge)
        ticker = asyncio.create_task(_tick(desk, watch))
        log.info("kiosk serving %s", settings.keys.prefix)
        try:
            yield
        finally:
            ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await ticker
            bridge.stop()

    def links(request_id: str) -> RouteLinks:
        """The route's pages, with the key that opens them alone on a kiosk with a token."""
        q = "" if settings.token is None else f"?key={route_key(settings.token, request_id)}"
        base = f"/route/{quote(request_id, safe='')}"
        return RouteLinks(
            map_url=f"{base}/map.svg{q}",
            page_url=f"{base}{q}",
            qr_url=None if settings.public_url is None else f"{base}/qr.png{q}",
        )

    def sheet_of(request: Request) -> RouteSheet | None:
        return desk().sheets.get(str(request.path_params["request_id"]))

    async def route_page(request: Request) -> Response:
        sheet = sheet_of(request)
        if sheet is None:
            return PlainTextResponse("404: no route told for that request here\n", 404)
        page = phone_page(sheet, map_url=links(sheet.request_id).map_url)
        return HTMLResponse(page, headers={"Cache-Control": "no-store"})

    async def route_map(request: Request) -> Response:
        sheet = sheet_of(request)
        if sheet is None:
            return PlainTextResponse("404: no route told for that request here\n", 404)
        plan = settings.floor.plan if settings.floor is not None else None
        return Response(map_svg(sheet, plan), media_type="image/svg+xml")

    async def route_qr(request: Request) -> Response:
        sheet = sheet_of(request)
        if sheet is None or settings.public_url is None:
            return PlainTextResponse("404: no route told for that request here\n", 404)
        url = settings.public_url.rstrip("/") + links(sheet.request_id).page_url
        out = io.BytesIO()
        segno.make(url, error="m").save(out, kind="png", scale=6, border=2)
        return Response(out.getvalue(), media_type="image/png")

    def desk() -> Desk:
        d = state["desk"]
        assert isinstance(d, Desk)
        return d

    def watch() -> Watch:
        w = state["watch"]
        assert isinstance(w, Watch)
        return w

    async def kiosk_page(_request: Request) -> Response:
        return FileResponse(STATIC / "kiosk.html", headers={"Cache-Control": "no-store"})

    async def operator_page(_request: Request) -> Response:
        return FileResponse(STATIC / "operator.html", headers={"Cache-Control": "no-store"})

    async def api_state(_request: Request) -> Response:
        d, w = desk(), watch()
        out = StateOut(
            robot=settings.keys.robot,
            ready=d.ready(),
            busy=d.task is not None,
            visitors=len(d.pages),
            operators=len(w.viewers),
        )
        return JSONResponse(out.model_dump())

    async def kiosk_ws(ws: WebSocket) -> None:
        await ws.accept()
        page: PageLink[WsMessage] = PageLink(ws)
        d = desk()
        d.join(page)
        rate, dropped = message_bucket(), 0
        try:
            while (text := await _receive_text(ws, page)) is not None:
                if not rate.take():  # a flood: no person types this fast
                    dropped += 1
                    if dropped == 1:
                        page.send(Notice(message=TOO_MANY_MESSAGES))
                    if dropped > MESSAGES_DROPPED_MAX:
                        log.warning("a visitor page sent a flood of messages: closing it")
                        page.close(code=1008, reason="too many messages")
                        break
                    continue
                try:
                    msg = KIOSK_IN.validate_json(text)
                except ValidationError as exc:
                    page.send(ErrorOut(message=condense(exc, where="message")[:300]))
                    continue
                if isinstance(msg, AskIn):
                    d.ask(page, msg)
                elif isinstance(msg, AnswerIn):
                    d.answer(page, msg)
                else:
                    d.suggest(page, msg)
        finally:
            d.leave(page)
            await page.finish()

    async def operator_ws(ws: WebSocket) -> None:
        await ws.accept()
        page: PageLink[WsMessage] = PageLink(ws)
        w = watch()
        w.join(page)
        try:
            while await _receive_text(ws, page) is not None:
                pass  # the operator page only listens
        finally:
            w.leave(page)
            await page.finish()

    return Starlette(
        routes=[
            Route("/", kiosk_page),
            Route("/operator", operator_page),
            Route("/api/state", api_state),
            Route("/route/{request_id}", route_page),
            Route("/route/{request_id}/map.svg", route_map),
            Route("/route/{request_id}/qr.png", route_qr),
            WebSocketRoute("/ws/kiosk", kiosk_ws),
            WebSocketRoute("/ws/operator", operator_ws),
            Mount("/static", StaticFiles(directory=STATIC), name="static"),
        ],
        middleware=[Middleware(BodyLimit), Middleware(TokenGate, token=settings.token)],
        lifespan=lifespan,
    )


async def _receive_text(ws: WebSocket, page: PageLink[WsMessage]) -> str | None:
    """The next text frame (None once the page is gone); a binary frame gets an error."""
    while True:
        try:
            message = await ws.receive()
        except (WebSocketDisconnect, RuntimeError):
            return None
        if message["type"] == "websocket.disconnect":
            return None
        if message.get("text") is not None:
            return str(message["text"])
        page.send(ErrorOut(message="messages are JSON text, not binary"))


async def _tick(desk: Desk, watch: Watch) -> None:
    period_s = 1.0 / WORLD_HZ
    n = 0
    while True:
        await asyncio.sleep(period_s)
        n += 1
        try:
            watch.flush_world()
            if n % int(WORLD_HZ) == 0:
                desk.expire()
        except Exception:
            log.exception("kiosk ticker")
