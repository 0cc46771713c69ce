"""The dashboard's HTTP and WebSocket server: ``websockets``' asyncio server in its own thread.

No rclpy here. The node hands messages over from its own thread (:meth:`DashboardServer.
broadcast`, :meth:`DashboardServer.send_to`: they only schedule work on the server's event
loop and return), and gets each page's checked request through ``on_request``, called in
the server's thread (it must only queue it). So a slow page never blocks the ROS executor:
each client has a sender task that sends replies in order and, of the messages that are
only worth their latest value (``state``), just the newest one; a client too slow for that
loses the older states, not the loop.

Plain HTTP requests get the page from memory: three fixed files, no path is ever looked
up on disk. The ``Host`` header must be the server's own address (a DNS-rebinding page
gets 421) and a WebSocket handshake's ``Origin`` must be the page's (403 otherwise).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import threading
from collections import deque
from collections.abc import Callable, Mapping

from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from crane_control.dashboard.protocol import (
    MAX_REQUEST_BYTES,
    allowed_hosts,
    dumps,
    error_message,
    origin_allowed,
    parse_request,
)

WS_PATH = "/ws"

FIFO_LIMIT = 512
"""Replies queued for one client before it is deemed stuck and closed (1008)."""

Static = Mapping[str, tuple[bytes, str]]
"""{path: (body, content type)} of the page."""

SECURITY_HEADERS = (
    ("Cache-Control", "no-store"),
    ("X-Content-Type-Options", "nosniff"),
    ("X-Frame-Options", "DENY"),
    ("Content-Security-Policy", "default-src 'self'; connect-src 'self'; frame-ancestors 'none'"),
)


class _Client:
    def __init__(self, cid: int, ws: ServerConnection) -> None:
        self.id = cid
        self.ws = ws
        self.fifo: deque[str] = deque()
        self.latest: dict[str, str] = {}
        self.wake = asyncio.Event()
        self.sent = 0

    def push(self, text: str) -> bool:
        if len(self.fifo) >= FIFO_LIMIT:
            return False
        self.fifo.append(text)
        self.wake.set()
        return True

    def offer(self, key: str, text: str) -> None:
        self.latest[key] = text
        self.wake.set()


class DashboardServer:
    """Serves ``static`` and ``/ws`` on ``host:port`` (0: a free port, see :attr:`port`)."""

    def __init__(
        self,
        host: str,
        port: int,
        static: Static,
        on_request: Callable[[int, dict], None],
    ) -> None:
        self.host = host
        self.port = port
        self._static = dict(static)
        self._on_request = on_request
        self._clients: dict[int, _Client] = {}
        self._sticky: dict[str, str] = {}
        self._closing: set[asyncio.Future] = set()
        self._ids = itertools.count(1)
        self._hosts: frozenset[str] = frozenset()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Future | None = None
        self._ready = threading.Event()
        self._error = ""
        self.errors_sent = 0
        self.refused_handshakes = 0
        self._thread = threading.Thread(target=self._run, name="dashboard-server", daemon=True)

    # -- from any thread --

    def start(self, timeout: float = 10.0) -> None:
        """Binds and starts serving; raises OSError with the reason when it cannot."""
        self._thread.start()
        if not self._ready.wait(timeout):
            raise OSError(f"the server did not start within {timeout:g} s")
        if self._error:
            raise OSError(self._error)

    def stop(self, timeout: float = 5.0) -> None:
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and self._thread.is_alive():
            loop.call_soon_threadsafe(lambda: stop.done() or stop.set_result(None))
            self._thread.join(timeout)

    def broadcast(self, text: str, sticky: str = "", latest: str = "") -> None:
        """Send ``text`` to every page. ``sticky``: also to every page that connects later
        (the latest text per key). ``latest``: only the newest text per key counts (a page
        busy sending gets the newest, not all)."""
        self._call(self._broadcast, text, sticky, latest)

    def remember(self, key: str, text: str) -> None:
        """Make ``text`` the sticky message ``key`` for pages that connect later, sending it
        to none now."""
        self._call(self._sticky.__setitem__, key, text)

    def send_to(self, client: int, text: str) -> None:
        """Send ``text`` to one page (a reply), in order with its other replies."""
        self._call(self._send_to, client, text)

    @property
    def clients(self) -> int:
        return len(self._clients)

    def _call(self, fn, *args) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:  # the loop closed meanwhile (shutting down)
                pass

    # -- the server's thread --

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except Exception as e:  # pragma: no cover - reported to start() or lost at exit
            self._error = self._error or f"dashboard server failed: {e}"
            self._ready.set()

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = self._loop.create_future()
        log = logging.getLogger("crane_dashboard.websockets")
        log.setLevel(logging.CRITICAL)
        try:
            server = await serve(
                self._handler,
                self.host,
                self.port,
                process_request=self._process_request,
                compression=None,  # loopback: deflate would only cost CPU
                max_size=MAX_REQUEST_BYTES,
                server_header=None,
                logger=log,
            )
        except OSError as e:
            self._error = f"cannot serve on {self.host}:{self.port}: {e.strerror or e}"
            self._ready.set()
            return
        self.port = server.sockets[0].getsockname()[1]
        self._hosts = allowed_hosts(self.host, self.port)
        self._ready.set()
        try:
            await self._stop
        finally:
            server.close()
            await server.wait_closed()

    def _process_request(self, connection: ServerConnection, request: Request):
        if request.headers.get("Host", "") not in self._hosts:
            return connection.respond(421, "unknown Host: open the dashboard by its own address\n")
        path = request.path.split("?", 1)[0]
        if path == WS_PATH:
            if not origin_allowed(request.headers.get("Origin"), self._hosts):
                self.refused_handshakes += 1
                return connection.respond(403, "Origin is not the dashboard's page\n")
            return None  # the WebSocket handshake goes on
        entry = self._static.get(path)
        if entry is None or request.headers.get("Upgrade"):
            return connection.respond(404, "not found\n")
        body, ctype = entry
        headers = Headers(
            [("Content-Type", ctype), ("Content-Length", str(len(body))), *SECURITY_HEADERS]
        )
        return Response(200, "OK", headers, body)

    async def _handler(self, ws: ServerConnection) -> None:
        client = _Client(next(self._ids), ws)
        self._clients[client.id] = client
        for text in self._sticky.values():
            client.push(text)
        sender = asyncio.create_task(self._sender(client))
        try:
            async for message in ws:
                request, reason = parse_request(message)
                if request is None:
                    self.errors_sent += 1
                    client.push(dumps(error_message(reason)))
                else:
                    self._on_request(client.id, request)
        except ConnectionClosed:
            pass
        finally:
            self._clients.pop(client.id, None)
            sender.cancel()

    async def _sender(self, client: _Client) -> None:
        ws = client.ws
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                while client.fifo or client.latest:
                    if client.fifo:
                        text = client.fifo.popleft()
                    else:
                        key = next(iter(client.latest))
                        text = client.latest.pop(key)
                    await ws.send(text)
                    client.sent += 1
        except ConnectionClosed:
            pass

    def _broadcast(self, text: str, sticky: str, latest: str) -> None:
        if sticky:
            self._sticky[sticky] = text
        for c in list(self._clients.values()):
            if latest:
                c.offer(latest, text)
            elif not c.push(text):
                self._drop(c)

    def _send_to(self, cid: int, text: str) -> None:
        c = self._clients.get(cid)
        if c is not None and not c.push(text):
            self._drop(c)

    def _drop(self, c: _Client) -> None:
        self._clients.pop(c.id, None)
        task = asyncio.ensure_future(c.ws.close(1008, "too slow: replies piled up"))
        self._closing.add(task)
        task.add_done_callback(self._closing.discard)
