"""A TCP proxy on loopback that delays and cuts the connections through it: Wi-Fi at its worst,
for the delivery tests and the chaos soak (``tools/soak.py --chaos``)."""

from __future__ import annotations

import asyncio
import random
import threading

from guide_agent.net.transport import free_port


class LossyProxy:
    """A TCP proxy on loopback that delays every chunk by ``delay_s`` each way and cuts every
    connection through it at random, every ``cut_every_s`` (uniform range): Wi-Fi at its
    worst, between a remote screen and the router. Runs its own asyncio loop in a thread."""

    def __init__(
        self,
        *,
        upstream_port: int,
        delay_s: float = 0.1,
        cut_every_s: tuple[float, float] = (2.0, 5.0),
        seed: int = 7,
    ) -> None:
        self.port = free_port()
        self.upstream_port = upstream_port
        self.delay_s = delay_s
        self.cut_every_s = cut_every_s
        self.cuts = 0
        self._random = random.Random(seed)
        self._writers: set[asyncio.StreamWriter] = set()
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)
        self._thread.start()
        assert self._ready.wait(5.0)

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._serve())

    async def _serve(self) -> None:
        server = await asyncio.start_server(self._connect, "127.0.0.1", self.port)
        self._stopping = asyncio.Event()
        self._ready.set()
        cutter = asyncio.ensure_future(self._cut_at_random())
        await self._stopping.wait()
        cutter.cancel()
        server.close()
        self._cut()
        others = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in others:
            task.cancel()
        await asyncio.gather(*others, return_exceptions=True)  # the loop closes clean

    async def _connect(self, down_r: asyncio.StreamReader, down_w: asyncio.StreamWriter) -> None:
        try:
            up_r, up_w = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        except OSError:
            down_w.close()
            return
        self._writers |= {down_w, up_w}
        try:
            await asyncio.gather(self._pipe(down_r, up_w), self._pipe(up_r, down_w))
        except asyncio.CancelledError:  # the proxy closes: the connection ends with it
            return

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """Forward in order, each chunk ``delay_s`` after it was read."""
        queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

        async def send() -> None:
            while True:
                due, chunk = await queue.get()
                await asyncio.sleep(max(0.0, due - self._loop.time()))
                if not chunk:
                    break
                writer.write(chunk)
                await writer.drain()

        sender = asyncio.ensure_future(send())
        try:
            while chunk := await reader.read(65536):
                queue.put_nowait((self._loop.time() + self.delay_s, chunk))
        except OSError:
            pass
        queue.put_nowait((self._loop.time() + self.delay_s, b""))
        try:
            await sender
        except OSError:
            pass
        writer.close()
        self._writers.discard(writer)

    async def _cut_at_random(self) -> None:
        while True:
            await asyncio.sleep(self._random.uniform(*self.cut_every_s))
            if self._writers:
                self.cuts += 1
                self._cut()

    def _cut(self) -> None:
        for writer in list(self._writers):
            transport = writer.transport
            transport.abort()  # a reset, not a polite close: the link is just gone
        self._writers.clear()

    def cut_now(self) -> None:
        """Cut every connection through the proxy now (returns once they are cut)."""
        done = threading.Event()

        def cut() -> None:
            self.cuts += 1
            self._cut()
            done.set()

        self._loop.call_soon_threadsafe(cut)
        assert done.wait(5.0), "the proxy's loop did not run the cut"

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._stopping.set)
        self._thread.join(timeout=5.0)
