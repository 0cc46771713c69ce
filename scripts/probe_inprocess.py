"""Which work holds up the in-process bringup's control loop: every missed update, with the
long calls just before it.

Runs ``crane_control.bringup`` in this process for ``--seconds`` (the testbed and Table 1
parameter files, a run folder under ``runs/``), with the nodes' callbacks, the logger's
file work and Python's garbage collections timed. At the end it prints, per timed
function, its calls, mean, how many took over 300 µs and the longest; then each missed
update (a sample whose answer had not come when the next one went out) with the timed
calls that began in the 3 ms before it. The timing itself adds about a microsecond per
call. How the figures of docs/performance.md ("In-process: what delays the loop") were
found.

``--trace`` lists, before each miss, every timed call of the 1.5 ms before it (not only
the long ones) and the simulator's samples and answers on one time line, with each
answer's arrival as the simulator computed it: how the answers that came in time but were
counted as missed were found (docs/performance.md, session 10).

Usage: scripts/probe_inprocess [--seconds 30] [--output-dir DIR] [--realtime-priority 40]
       [--trace]
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
import threading
import time
from collections import defaultdict

from crane_control import bringup
from crane_control.controller_node import ControllerNode
from crane_control.csvlog.files import LineFile
from crane_control.csvlog.runlog import RunLog
from crane_control.logger_node import CraneLogger
from crane_control.scenarios import GAINS_FILE, TESTBED_FILE
from crane_control.tools.checkout import ROOT
from crane_msgs_py.runtime.domain import hold_domain_or_exit
from crane_sim import pacing
from crane_sim.sim_node import CraneSimNode

TIMED = {
    CraneLogger: ("_on_record", "_on_flush", "_publish_diagnostics", "_snapshot_step"),
    ControllerNode: ("_on_joint_state", "_publish_diagnostics"),
    CraneSimNode: ("_pace", "_publish_diagnostics"),
    RunLog: ("flush", "sync_soon", "write_snapshot"),
    LineFile: ("write",),
}
LONG_US = 300.0  # counted as long
NEAR_US = 150.0  # listed before a miss
BEFORE_NS = 3_000_000  # how far before a miss calls are listed
TRACE_BEFORE_NS = 1_500_000  # --trace: every call of this long before a miss
TRACE_AFTER_NS = 200_000  # --trace: and of this long after it (the late answer)


class Probe:
    def __init__(self, trace: bool = False) -> None:
        self.trace = trace
        self.near_us = 0.0 if trace else NEAR_US
        self.before_ns = TRACE_BEFORE_NS if trace else BEFORE_NS
        self.stats: dict[str, list[float]] = defaultdict(lambda: [0, 0.0, 0, 0.0])
        self.calls: list[tuple[int, int, str]] = []  # (start, end, name) of calls > NEAR_US
        self.misses: list[int] = []
        self.stopping = False  # the simulator's final sample is not a paced one
        self._gc_start: dict[int, int] = {}

    def note(self, key: str, start: int, end: int) -> None:
        us = (end - start) / 1e3
        s = self.stats[key]
        s[0] += 1
        s[1] += us
        s[2] += us > LONG_US
        s[3] = max(s[3], us)
        if us > self.near_us:
            self.calls.append((start, end, f"{key}[{threading.current_thread().name}]"))

    def time_method(self, cls, name: str) -> None:
        f = getattr(cls, name)
        key = f"{cls.__name__}.{name}"
        clock, note = time.perf_counter_ns, self.note

        def timed(*a, **k):
            t = clock()
            try:
                return f(*a, **k)
            finally:
                note(key, t, clock())

        setattr(cls, name, timed)

    def on_gc(self, phase: str, info: dict) -> None:
        g = info["generation"]
        if phase == "start":
            self._gc_start[g] = time.perf_counter_ns()
        else:
            self.note(f"gc generation {g}", self._gc_start[g], time.perf_counter_ns())

    def watch_misses(self) -> None:
        """Count the missed updates as the simulator's LOOP_TIMING does: its paced samples,
        not the final one of its shutdown."""
        published = pacing.AnswerTiming.published
        shutdown = CraneSimNode.on_shutdown
        misses = self.misses

        answered = pacing.AnswerTiming.answered
        clock = time.perf_counter_ns

        def counting(timing, mono_ns, late_ns=None):
            before = timing.missed
            published(timing, mono_ns, late_ns)
            if self.trace:
                t = clock()
                self.calls.append((t, t, "sample published"))
            if timing.missed > before and not self.stopping:
                misses.append(clock())

        def answering(timing, mono_ns):
            sent = timing._pending_ns
            answered(timing, mono_ns)
            t, now = clock(), time.monotonic_ns()
            taken = "kept" if timing._pending_ns is None else "dropped as older than its sample"
            ago = f"arrived {(now - mono_ns) / 1e3:.0f} us ago"
            of = "" if sent is None else f", its sample sent {(now - sent) / 1e3:.0f} us ago"
            self.calls.append((t, t, f"answer taken: {ago}{of}; {taken}"))

        def stopping(node) -> None:
            self.stopping = True
            shutdown(node)

        pacing.AnswerTiming.published = counting
        if self.trace:
            pacing.AnswerTiming.answered = answering
        CraneSimNode.on_shutdown = stopping

    def report(self) -> None:
        print(f"{'function':44s} {'calls':>8s} {'mean us':>8s} {'>300us':>7s} {'max us':>8s}")
        for key, (n, total, long_, top) in sorted(self.stats.items(), key=lambda kv: -kv[1][2]):
            print(f"{key:44s} {n:8d} {total / max(n, 1):8.1f} {long_:7d} {top:8.0f}")
        t0 = self.misses[0] if self.misses else 0
        print(f"\n{len(self.misses)} missed updates")
        for m in self.misses:
            if self.trace:
                print(f"  {(m - t0) / 1e9:8.3f} s:")
                for a, b, k in sorted(self.calls):
                    if m - self.before_ns <= a <= m + TRACE_AFTER_NS:
                        took = f"{(b - a) / 1e3:6.0f} us" if b > a else " " * 9
                        print(f"    {(a - m) / 1e3:+8.0f} us {took}  {k}")
                continue
            near = [
                f"{k} {(b - a) / 1e3:.0f} us, {(m - a) / 1e3:.0f} us before"
                for a, b, k in self.calls
                if m - self.before_ns <= a <= m
            ]
            print(f"  {(m - t0) / 1e9:8.3f} s: " + ("; ".join(near) or "no long call"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=30.0, help="[s] of the run (30)")
    p.add_argument("--output-dir", help="the logger's run folder (runs/probe-inprocess-<time>)")
    p.add_argument(
        "--trace",
        action="store_true",
        help="before each miss, every call, sample and answer on one time line",
    )
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        help="the nodes' realtime_priority (0, normal scheduling; scripts/bench runs 40)",
    )
    a = p.parse_args()
    hold_domain_or_exit("scripts/probe_inprocess")
    probe = Probe(trace=a.trace)
    for cls, names in TIMED.items():
        for name in names:
            probe.time_method(cls, name)
    gc.callbacks.append(probe.on_gc)
    probe.watch_misses()
    run = a.output_dir or ROOT / "runs" / time.strftime("probe-inprocess-%Y%m%d-%H%M%S")
    args = [
        "bringup",
        "--ros-args",
        "--params-file",
        str(ROOT / "params" / TESTBED_FILE),
        "--params-file",
        str(ROOT / "params" / GAINS_FILE),
        "-p",
        f"crane_logger:output_dir:={run}",
        "-p",
        f"realtime_priority:={a.realtime_priority}",
    ]
    timer = threading.Timer(a.seconds, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        rc = bringup.main(args)
    finally:
        timer.cancel()
    probe.report()
    return rc


if __name__ == "__main__":
    sys.exit(main())
