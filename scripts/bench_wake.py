"""The price of a wake-up on this machine: a process that only sleeps to 1 kHz deadlines.

No ROS, no work: the main thread sleeps until the next 1 ms deadline, again and again, the
way the simulator's main thread waits for its next step. What that costs in CPU is what
the machine charges for waking a thread 1000 times a second, before any middleware or
Python callback. ``scripts/bench`` runs it first (phase ``wake``) and divides every
process's CPU by this price (``docs/performance.md``: a 1 kHz node's threads wake 3-5
thousand times a second, so on a machine where a wake-up costs tens of µs the CPU goals are
mostly spent before the suite's own code runs).

    python bench_wake.py --duration 10        # prints one line: WAKE {json}
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time


def _usage() -> tuple[float, int]:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime, r.ru_nvcsw


def measure(duration: float, rate: float = 1000.0) -> dict[str, float]:
    """Sleep to ``rate`` Hz deadlines for ``duration`` s; CPU share and wake-ups."""
    period = round(1e9 / rate)
    sleep, now_ns = time.sleep, time.monotonic_ns
    cpu0, sw0 = _usage()
    t0 = now_ns()
    deadline, end = t0 + period, t0 + round(duration * 1e9)
    late = 0
    while deadline < end:
        wait = deadline - now_ns()
        if wait > 0:
            sleep(wait * 1e-9)
        else:
            late += 1
        deadline += period
    elapsed = (now_ns() - t0) * 1e-9
    cpu1, sw1 = _usage()
    wakeups = sw1 - sw0
    cpu_s = cpu1 - cpu0
    return {
        "duration_s": round(elapsed, 3),
        "rate_hz": rate,
        "cpu_pct": 100.0 * cpu_s / elapsed,
        "wakeups_per_s": wakeups / elapsed,
        "us_per_wakeup": 1e6 * cpu_s / wakeups if wakeups else float("nan"),
        "deadlines_missed": late,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=10.0, help="[s] (10)")
    p.add_argument("--rate", type=float, default=1000.0, help="[Hz] (1000)")
    a = p.parse_args(argv)
    if a.duration <= 0 or a.rate <= 0:
        p.error("--duration and --rate must be > 0")
    print("WAKE " + json.dumps(measure(a.duration, a.rate)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
