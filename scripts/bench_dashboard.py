"""scripts/bench_dashboard: what the dashboard costs, and whether the loop notices it.

    scripts/bench_dashboard                      # 30 s per phase: without, ws, browser
    scripts/bench_dashboard --duration 60 --phases without,ws --json dash.json
    scripts/bench_dashboard --phases without,ws,without,ws    # repeated: the load drifts

Every phase runs ``sim`` + ``apdsmc`` (testbed and Table I parameters, real time at
1 kHz) for ``--duration`` seconds after a warm-up; the trolley keeps moving (the
simulator is kicked every 2 s through its ``~/kick`` service). Missed updates come from
the simulator's ``LOOP_TIMING`` line (an answer that had not arrived when the next sample
was published), CPU from ``/proc/PID/stat``.

``without``
    the loop alone;
``ws``
    the loop + ``dashboard`` + one WebSocket client in this process that reads every
    message (states per second counted);
``browser``
    the loop + ``dashboard`` + the page in headless Debian chromium (playwright), skipped
    with a note when ``/usr/bin/chromium`` is missing. The page's frame rate
    (requestAnimationFrame callbacks per second, the page's own counter) is reported.

Figures go to stdout (and ``--json``); node logs to ``runs/bench-dashboard-<date-time>/``.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import json
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

from crane_control.scenarios import GAINS_FILE, TESTBED_FILE
from crane_control.tools.browser import CHROMIUM, launch
from crane_control.tools.checkout import INSTALL, PARAMS, ROOT
from crane_control.tools.procs import Proc, executable, json_line, stop_all, wait_for
from crane_control.tools.procstat import CpuWindow
from crane_msgs_py.runtime.domain import hold_domain_or_exit

PHASES = ("without", "ws", "browser")
WARMUP_S = 3.0
START_TIMEOUT_S = 60.0
KICK_PERIOD_S = 2.0


KICK = json.dumps({"type": "call_service", "node": "/crane_sim", "service": "kick"})


class WsReader:
    """One page's worth of WebSocket traffic, read in a thread; kicks the simulator."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.counts: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self._thread.start()

    async def _run(self) -> None:
        from websockets.asyncio.client import connect

        ws_url = self.url.replace("http://", "ws://") + "ws"
        async with connect(ws_url, origin=self.url.rstrip("/"), max_queue=None) as ws:
            next_kick = time.monotonic() + KICK_PERIOD_S
            while not self._stop.is_set():
                try:
                    m = json.loads(await asyncio.wait_for(ws.recv(), 0.2))
                    self.counts[m["type"]] = self.counts.get(m["type"], 0) + 1
                except TimeoutError:
                    pass
                if time.monotonic() >= next_kick:
                    next_kick += KICK_PERIOD_S
                    await ws.send(
                        '{"type": "call_service", "node": "/crane_sim", "service": "kick"}'
                    )

    def snapshot(self) -> dict[str, int]:
        return dict(self.counts)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


def _loop_procs(out: Path, phase: str) -> list[Proc]:
    testbed = ["--params-file", str(PARAMS / TESTBED_FILE)]
    gains = ["--params-file", str(PARAMS / GAINS_FILE)]
    ctl = [executable(INSTALL, "crane_control", "apdsmc"), "--ros-args", *testbed, *gains]
    sim = [executable(INSTALL, "crane_sim", "sim"), "--ros-args", *testbed]
    return [
        Proc("controller", ctl, out / f"{phase}-controller.log"),
        Proc("sim", sim, out / f"{phase}-sim.log"),
    ]


def _url(dash: Proc) -> str | None:
    m = re.search(r"dashboard on (http://\S+/)", dash.log.read_text(errors="replace"))
    return m.group(1) if m else None


def _browser_session(url: str, stop: threading.Event, fps: list[float]) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
        b = launch(pw, profile)
        page = b.new_page()
        page.goto(url)
        while not stop.wait(1.0):
            v = page.evaluate("document.body.dataset.fps")
            if v:
                fps.append(float(v))
        b.close()


def run_phase(out: Path, phase: str, duration: float, tag: str = "") -> dict:
    """One phase; ``tag`` names its log files (default: the phase)."""
    tag = tag or phase
    procs = _loop_procs(out, tag)
    dash = reader = None
    browser_thread = None
    stop_browser = threading.Event()
    fps: list[float] = []
    if phase != "without":
        dash = Proc(
            "dashboard",
            [executable(INSTALL, "crane_control", "dashboard"), "--ros-args", "-p", "port:=0"],
            out / f"{tag}-dashboard.log",
        )
        procs.insert(0, dash)
    try:
        if dash is not None:
            wait_for(lambda: _url(dash) is not None, START_TIMEOUT_S, procs, "the dashboard")
            url = _url(dash)
            reader = WsReader(url) if phase == "ws" else None
            if phase == "browser":
                args = (url, stop_browser, fps)
                browser_thread = threading.Thread(target=_browser_session, args=args, daemon=True)
                browser_thread.start()
        time.sleep(WARMUP_S if phase != "browser" else WARMUP_S + 10.0)  # chromium starts
        win = CpuWindow({p.name: p.p.pid for p in procs})
        c0 = reader.snapshot() if reader else {}
        end = time.monotonic() + duration
        while time.monotonic() < end:
            dead = [p for p in procs if not p.alive()]
            if dead:
                raise RuntimeError(f"{dead[0].name} exited:\n{dead[0].tail()}")
            time.sleep(0.1)
        res = win.close()
        if reader is not None:
            c1 = reader.snapshot()
            res["ws_msgs_per_s"] = {
                k: (c1.get(k, 0) - c0.get(k, 0)) / res["window_s"] for k in c1
            }  # fmt: skip
    finally:
        if reader is not None:
            reader.close()
        stop_browser.set()
        if browser_thread is not None:
            browser_thread.join(20.0)
        rcs = stop_all([procs[-1], *procs[:-1]])  # the simulator first: LOOP_TIMING
    timing = json_line(procs[-1].log, "LOOP_TIMING")
    for k in ("missed_updates", "missed_pct", "judged", "samples", "rtt_p50_us", "rtt_p99_us"):
        res[k] = timing.get(k)
    res["exit_status"] = rcs
    if fps:
        res["page_fps_median"] = sorted(fps)[len(fps) // 2]
        res["page_fps_min"] = min(fps)
    return res


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(
        prog="scripts/bench_dashboard", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--duration", type=float, default=30.0, help="[s] per phase (30)")
    p.add_argument(
        "--phases", default=",".join(PHASES), help=f"comma-separated subset of {PHASES}"
    )
    p.add_argument("--json", type=Path, help="write the figures here")
    a = p.parse_args(argv)
    phases = [s.strip() for s in a.phases.split(",") if s.strip()]
    bad = [s for s in phases if s not in PHASES]
    if bad or a.duration <= 0:
        p.error(f"unknown phase(s) {bad}" if bad else "--duration must be > 0")
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        sys.exit("bench_dashboard: run it through scripts/bench_dashboard (localhost discovery)")
    if "browser" in phases and not CHROMIUM.exists():
        print(f"bench_dashboard: NOTE: {CHROMIUM} missing: the browser phase is skipped")
        phases = [ph for ph in phases if ph != "browser"]
    hold_domain_or_exit("scripts/bench_dashboard")
    stamp = dt.datetime.now()
    out = ROOT / "runs" / f"bench-dashboard-{stamp:%Y%m%d-%H%M%S}"
    out.mkdir(parents=True)
    data: dict = {"meta": {"date": stamp.isoformat(timespec="seconds"),
                           "command": "scripts/bench_dashboard " + " ".join(argv),
                           "cpus": os.cpu_count(), "logs": str(out)}}  # fmt: skip
    keys = []  # a phase may be repeated (without,ws,without,ws): the load drifts
    for i, phase in enumerate(phases):
        key = phase if phase not in keys else f"{phase}#{phases[:i].count(phase) + 1}"
        keys.append(key)
        print(f"  {key} ...", flush=True)
        data[key] = run_phase(out, phase, a.duration, tag=f"{i}-{phase}")
    print()
    print("| phase | dashboard CPU % of a core | main thread % | sim missed updates | missed % "
          "| states/s to the page | page fps | machine busy % | load 1 min |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for phase in keys:
        r = data[phase]
        cpu = r["cpu_pct"].get("dashboard")
        main_ = r["cpu_main_thread_pct"].get("dashboard")
        st = r.get("ws_msgs_per_s", {}).get("state")
        m = r["machine"]
        print(
            f"| {phase} | {'' if cpu is None else f'{cpu:.1f}'} | "
            f"{'' if main_ is None else f'{main_:.1f}'} | {r['missed_updates']} | "
            f"{r['missed_pct'] if r['missed_pct'] is None else round(r['missed_pct'], 3)} | "
            f"{'' if st is None else f'{st:.1f}'} | {r.get('page_fps_median', '')} | "
            f"{m['busy_pct_of_all_cores']:.0f} | {m['loadavg_1min_start']:.1f} |"
        )
    if a.json:
        a.json.write_text(json.dumps(data, indent=2, default=str) + "\n")
    (out / "bench_dashboard.json").write_text(json.dumps(data, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
