"""The dashboard against a running simulator and controller (processes, lock-step): the /ws
wire with a plain WebSocket client, then the page in a real browser (Debian's chromium,
driven by playwright)."""

from __future__ import annotations

import asyncio
import json
import re
import time
from pathlib import Path

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from crane_control.tools.browser import CHROMIUM, launch

from helpers import ROOT, NodeProcess, executable

pytestmark = [pytest.mark.system]

PARAMS = ROOT / "params"


def _start(name: str, package: str, exe: str, args: list[str], folder: Path) -> NodeProcess:
    return NodeProcess(
        [str(executable(package, exe)), "--ros-args", *args], folder / f"{name}.log"
    )


@pytest.fixture(scope="module")
def crane(tmp_path_factory):
    """sim (real time) + apdsmc + dashboard (a free port); yields the page's URL."""
    folder = tmp_path_factory.mktemp("dashboard")
    testbed = ["--params-file", str(PARAMS / "testbed.yaml")]
    procs = [
        _start("dashboard", "crane_control", "dashboard", ["-p", "port:=0"], folder),
        _start(
            "controller",
            "crane_control",
            "apdsmc",
            [*testbed, "--params-file", str(PARAMS / "table1.yaml")],
            folder,
        ),
        # real time, as a user runs it: lock-step would step flat out for the whole module
        # (two processes busy, at SCHED_FIFO, taking both cores from the other tests)
        _start("sim", "crane_sim", "sim", testbed, folder),
    ]
    try:
        url = None
        deadline = time.monotonic() + 30
        while url is None and time.monotonic() < deadline:
            m = re.search(r"dashboard on (http://127\.0\.0\.1:\d+/)", procs[0].output())
            url = m.group(1) if m else None
            assert all(p.alive() for p in procs), [p.output()[-800:] for p in procs]
            time.sleep(0.1)
        assert url, procs[0].output()
        yield url
    finally:
        for p in reversed(procs):
            p.stop()


def _ws(url: str, origin: str | None = None):
    origin = origin or url.rstrip("/")
    # max_queue=None: a test page that reads only now and then must not stop reading
    # the socket (websockets' client then waits close_timeout for the closing handshake)
    return connect(
        url.replace("http://", "ws://") + "ws", origin=origin, open_timeout=10, max_queue=None
    )


class Page:
    """One WebSocket client; keeps every message it has received (``seen``)."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.seen: list[dict] = []

    async def send(self, msg: dict | str) -> int:
        """Sends; returns the index from which an answer is to be looked for."""
        mark = len(self.seen)
        await self.ws.send(msg if isinstance(msg, str) else json.dumps(msg))
        return mark

    async def until(self, pred, since: int = 0, timeout: float = 20.0) -> dict:
        """The first message from index ``since`` on that satisfies ``pred``."""
        for m in self.seen[since:]:
            if pred(m):
                return m
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no such message within {timeout} s")
            m = json.loads(await asyncio.wait_for(self.ws.recv(), left))
            self.seen.append(m)
            if pred(m):
                return m


def _type(kind: str, **fields):
    return lambda m: m["type"] == kind and all(m.get(k) == v for k, v in fields.items())


def _services(graph: dict) -> dict[str, list[str]]:
    """Node name -> its services, of a ``graph`` message."""
    return {g["node"]: g["services"] for g in graph["nodes"]}


def test_the_wire_against_the_running_nodes(crane):
    kp = {"node": "/crane_controller", "name": "apdsmc.k_p"}

    async def go():
        out = {}
        async with _ws(crane) as wa, _ws(crane) as wb, _ws(crane) as wc:
            a, b, c = Page(wa), Page(wb), Page(wc)
            table = await a.until(_type("parameters", node="/crane_controller"))
            out["k_p"] = next(p for p in table["params"] if p["name"] == "apdsmc.k_p")
            # the services of a node are discovered after the node itself (seconds under
            # load): the page gets them with a later look at the graph
            await a.until(
                lambda m: (
                    m["type"] == "graph"
                    and "kick" in _services(m).get("/crane_sim", ())
                    and "reset" in _services(m).get("/crane_controller", ())
                )
            )
            for page in (a, b, c):  # three pages at once, each with live states
                await page.until(lambda m: m["type"] == "state" and m["x"] is not None)
            mark, t0 = len(b.seen), time.monotonic()
            await b.until(lambda m: time.monotonic() - t0 > 2.0, since=mark)
            # per second of the plant's time (real time): a late read of the socket
            # bunches the arrivals, not the stamps
            ts = [m["t"] for m in b.seen[mark:] if m["type"] == "state"]
            out["rate"] = (len(ts) - 1) / (ts[-1] - ts[0])
            out["error"] = await a.until(_type("error"), await a.send("{not json"))
            mark_c = len(c.seen)
            i = await a.send({"type": "set_parameter", **kp, "value": 45})
            out["ok"] = await a.until(_type("parameter_result"), i)
            out["seen_by_c"] = await c.until(_type("parameter_value", **kp), mark_c)
            i = await a.send({"type": "set_parameter", **kp, "value": -5.0})
            out["refused"] = await a.until(_type("parameter_result"), i)
            i = await a.send({"type": "set_parameter", "node": "/rosout", "name": "x",
                              "value": 1})  # fmt: skip
            out["foreign"] = await a.until(_type("parameter_result"), i)
            i = await a.send({"type": "call_service", "node": "/crane_sim", "service": "kick"})
            out["kick"] = await a.until(_type("service_result"), i)
            i = await a.send({"type": "call_service", "node": "/crane_sim",
                              "service": "set_parameters"})  # fmt: skip
            out["not_trigger"] = await a.until(_type("service_result"), i)
        with pytest.raises(InvalidStatus):
            async with _ws(crane, origin="http://evil.example"):
                pass
        return out

    out = asyncio.run(go())
    assert out["k_p"]["unit"] == "N/m" and (out["k_p"]["min"], out["k_p"]["max"]) == (0.0, 1e4)
    assert 0 < out["rate"] <= 60.0 * 1.2, out["rate"]  # <= 60 a second (the 1 kHz decimated)
    assert "malformed JSON" in out["error"]["reason"]
    assert out["ok"]["successful"] and out["seen_by_c"]["value"] == 45.0
    assert not out["refused"]["successful"] and "out of range" in out["refused"]["reason"]
    assert out["refused"]["value"] == 45.0  # what the node keeps
    assert not out["foreign"]["successful"] and "only crane nodes" in out["foreign"]["reason"]
    assert out["kick"]["successful"], out["kick"]
    assert not out["not_trigger"]["successful"]


def _chromium() -> None:
    """Debian's chromium, which ``scripts/setup --test`` installs when it is root with
    apt-get (scripts/test does); otherwise the test skips and says why."""
    if not CHROMIUM.exists():
        pytest.skip(
            "BROWSER TEST SKIPPED: /usr/bin/chromium is missing (scripts/test installs it "
            "when it runs as root with apt-get; else run: sudo apt-get install -y chromium)"
        )


def _node_value(name: str) -> object:
    """``name`` of /crane_controller, asked of the node itself (not through the dashboard)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter_client import AsyncParameterClient

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("dashboard_test_probe", context=ctx)
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        client = AsyncParameterClient(node, "crane_controller")
        assert client.wait_for_services(10.0)
        fut = client.get_parameters([name])
        ex.spin_until_future_complete(fut, timeout_sec=10.0)
        value = fut.result().values[0].double_value
        ex.shutdown()
        node.destroy_node()
        return value
    finally:
        ctx.try_shutdown()


@pytest.mark.timeout(300)
def test_the_page_in_a_real_browser(crane, tmp_path):
    _chromium()  # or a loud skip
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = launch(pw, tmp_path / "profile")  # a fresh --user-data-dir
        try:
            page = browser.new_page()
            # generous: on a loaded 2-core VM a frame of the page can take a second
            page.set_default_timeout(60_000)
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(crane)

            def row(name: str):
                return page.locator(f'.param[data-node="/crane_controller"][data-param="{name}"]')

            row("apdsmc.k_p").wait_for()
            page.wait_for_function("document.getElementById('readout').textContent !== ''")
            target = row("target_position")
            target.locator("input.slider").fill("0.2")  # a slider move: input + change
            page.wait_for_function(
                "r => r.querySelector('.msg').textContent === 'set'", arg=target.element_handle()
            )
            assert _node_value("target_position") == 0.2  # on the node itself
            picture = page.locator("#crane")  # the picture only: a screenshot costs seconds here
            first = picture.screenshot(path=str(tmp_path / "a.png"))
            page.wait_for_timeout(300)
            second = picture.screenshot(path=str(tmp_path / "b.png"))
            assert first != second, (
                "the picture did not move (the trolley travels to 0.2 m); the page's state: "
                + page.evaluate("JSON.stringify(latest)")
            )

            kp = row("apdsmc.k_p")
            kept = _node_value("apdsmc.k_p")
            field = kp.locator("input.field")
            field.fill("-5")
            field.press("Enter")
            refused = kp.locator(".msg.refused")
            refused.wait_for()
            assert "out of range" in refused.text_content()  # the node's own reason
            page.wait_for_function(
                "([f, v]) => Number(f.value) === v", arg=[field.element_handle(), kept]
            )  # snapped back to what the node keeps
            assert _node_value("apdsmc.k_p") == kept
            assert not errors, errors
        finally:
            browser.close()
