"""The dashboard's HTTP/WebSocket server on its own (no ROS): what it serves, whom it
refuses, malformed input, three clients, the newest state only for a busy page."""

from __future__ import annotations

import asyncio
import http.client
import json
import threading

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from crane_control.dashboard.server import DashboardServer

STATIC = {"/": (b"<html>page</html>", "text/html; charset=utf-8")}


@pytest.fixture
def server():
    got: list[tuple[int, dict]] = []
    lock = threading.Lock()

    def on_request(client, request):
        with lock:
            got.append((client, request))

    s = DashboardServer("127.0.0.1", 0, STATIC, on_request)
    s.start()
    s.got = got
    yield s
    s.stop()


def _get(server, path, host=None):
    c = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
    c.request("GET", path, headers={"Host": host or f"127.0.0.1:{server.port}"})
    r = c.getresponse()
    return r.status, r.read(), dict(r.getheaders())


def test_the_page_is_served_and_nothing_else(server):
    status, body, headers = _get(server, "/")
    assert status == 200 and body == b"<html>page</html>"
    assert headers["Content-Type"].startswith("text/html")
    assert "default-src 'self'" in headers["Content-Security-Policy"]
    for path in ("/etc/passwd", "/../setup.py", "/static/index.html", "/%2e%2e/x"):
        assert _get(server, path)[0] == 404, path


def test_another_host_header_is_refused(server):
    """A DNS-rebinding page reaches the server under its own name: 421."""
    assert _get(server, "/", host=f"evil.example:{server.port}")[0] == 421


def _ws(server, origin="own"):
    if origin == "own":
        origin = f"http://127.0.0.1:{server.port}"
    return connect(
        f"ws://127.0.0.1:{server.port}/ws", origin=origin, open_timeout=5, max_queue=None
    )


async def _recv_json(ws, timeout=5.0):
    return json.loads(await asyncio.wait_for(ws.recv(), timeout))


@pytest.mark.parametrize("origin", [None, "http://evil.example", "http://localhost:1"])
def test_a_websocket_from_another_origin_is_refused(server, origin):
    async def go():
        with pytest.raises(InvalidStatus) as e:
            async with _ws(server, origin):
                pass
        return e.value.response.status_code

    assert asyncio.run(go()) == 403
    assert server.refused_handshakes == 1


def test_malformed_json_gets_an_error_and_the_server_goes_on(server):
    async def go():
        async with _ws(server) as ws:
            await ws.send("{oops")
            err = await _recv_json(ws)
            await ws.send(b"\x01\x02")
            err2 = await _recv_json(ws)
            await ws.send('{"type": "refresh"}')
            await asyncio.sleep(0.2)
        async with _ws(server) as ws:  # a new page is served as before
            await ws.send("[]")
            err3 = await _recv_json(ws)
        return err, err2, err3

    err, err2, err3 = asyncio.run(go())
    assert err["type"] == "error" and "malformed JSON" in err["reason"]
    assert "binary" in err2["reason"] and "JSON object" in err3["reason"]
    assert [r for _, r in server.got] == [{"type": "refresh"}]


def test_three_clients_at_once_each_get_the_broadcasts_and_their_own_replies(server):
    server.broadcast('{"type": "hello"}', sticky="hello")

    async def go():
        async with _ws(server) as a, _ws(server) as b, _ws(server) as c:
            pages = (a, b, c)
            hellos = [await _recv_json(ws) for ws in pages]
            for i, ws in enumerate(pages):
                await ws.send(json.dumps({"type": "refresh", "id": i}))
            for _ in range(100):
                if len(server.got) == 3:
                    break
                await asyncio.sleep(0.05)
            for client, request in server.got:
                server.send_to(client, json.dumps({"type": "reply", "id": request["id"]}))
            server.broadcast('{"type": "state", "x": 1}', latest="state")
            got = [[await _recv_json(ws), await _recv_json(ws)] for ws in pages]
            return hellos, got

    hellos, got = asyncio.run(go())
    assert hellos == [{"type": "hello"}] * 3
    for i, msgs in enumerate(got):
        assert {"type": "reply", "id": i} in msgs and {"type": "state", "x": 1} in msgs


def test_a_busy_page_gets_the_newest_state_not_every_one(server):
    """A page that does not read: 2000 states of 50 kB (100 MB) are offered while it does
    not, far more than the socket buffers hold; it then gets the states that fitted and the
    newest, in order, not all 2000."""
    pad = "x" * 50_000

    async def go():
        url = f"ws://127.0.0.1:{server.port}/ws"
        origin = f"http://127.0.0.1:{server.port}"
        async with connect(url, origin=origin, max_queue=1, max_size=None) as ws:
            await asyncio.sleep(0.3)  # the server knows the client
            for i in range(2000):  # this loop blocks the client: it reads nothing meanwhile
                server.broadcast(json.dumps({"type": "state", "i": i, "pad": pad}), latest="state")
            server.broadcast('{"type": "end"}')
            seen = []
            try:
                while True:
                    m = await _recv_json(ws, 3.0)
                    if m["type"] == "state":
                        seen.append(m["i"])
            except TimeoutError:
                pass
            return seen

    seen = asyncio.run(go())
    assert seen and seen[-1] == 1999 and len(seen) < 1000, (len(seen), seen[:20])
    assert seen == sorted(seen)


def test_a_port_in_use_is_one_line(server):
    other = DashboardServer("127.0.0.1", server.port, STATIC, lambda c, r: None)
    with pytest.raises(OSError, match=f"cannot serve on 127.0.0.1:{server.port}"):
        other.start()
