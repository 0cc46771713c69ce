"""CPU time, wake-ups and resident memory of processes, and the machine's CPU, from /proc
(Linux; pure, no rclpy). ``scripts/bench``, ``scripts/soak`` and
``scripts/measure_sim_rate`` read their figures with these."""

from __future__ import annotations

import os
import time

CLK_TCK = os.sysconf("SC_CLK_TCK")


def _stat_fields(path: str) -> list[str]:
    with open(path) as f:
        return f.read().rsplit(")", 1)[1].split()


def cpu_seconds(pid: int, tid: int | None = None) -> float:
    """User + system CPU time [s] of a process (or one of its threads)."""
    path = f"/proc/{pid}/stat" if tid is None else f"/proc/{pid}/task/{tid}/stat"
    f = _stat_fields(path)
    return (int(f[11]) + int(f[12])) / CLK_TCK


def wakeups(pid: int) -> int:
    """Voluntary context switches of all threads of a process so far: how often one of
    them went to sleep and was woken again (on a VM each costs tens of us of CPU)."""
    total = 0
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return 0
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/status") as f:
                for line in f:
                    if line.startswith("voluntary_ctxt_switches:"):
                        total += int(line.split()[1])
                        break
        except OSError:
            pass  # the thread ended
    return total


def rss_kb(pid: int) -> int:
    """Resident memory of a process [kB] (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def machine_ticks() -> tuple[int, int, int]:
    """(total, busy, steal) jiffies of all CPUs from /proc/stat."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    idle = v[3] + v[4]
    steal = v[7] if len(v) > 7 else 0
    total = sum(v[:8])
    return total, total - idle - steal, steal


class CpuWindow:
    """CPU share [% of one core] of some processes, and of the machine, over a window.

    ``cpu_main_thread_pct`` is the main thread (the executor: Python callbacks and rclpy),
    the rest is Fast DDS's receive and event threads and the events executor's timer thread;
    ``wakeups_per_s`` counts how often a thread of the process slept and was woken.
    """

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self.t0 = time.monotonic()
        self.c0 = {n: (cpu_seconds(p), cpu_seconds(p, p)) for n, p in pids.items()}
        self.w0 = {n: wakeups(p) for n, p in pids.items()}
        self.m0 = machine_ticks()
        self.load0 = os.getloadavg()

    def close(self) -> dict[str, object]:
        el = time.monotonic() - self.t0
        out: dict[str, object] = {"window_s": round(el, 2)}
        cpu, main = {}, {}
        for n, p in self.pids.items():
            tot0, main0 = self.c0[n]
            cpu[n] = 100.0 * (cpu_seconds(p) - tot0) / el
            main[n] = 100.0 * (cpu_seconds(p, p) - main0) / el
        out["wakeups_per_s"] = {n: (wakeups(p) - self.w0[n]) / el for n, p in self.pids.items()}
        m1 = machine_ticks()
        dt_ = max(1, m1[0] - self.m0[0])
        out["cpu_pct"] = cpu
        out["cpu_main_thread_pct"] = main
        out["machine"] = {
            "busy_pct_of_all_cores": 100.0 * (m1[1] - self.m0[1]) / dt_,
            "steal_pct": 100.0 * (m1[2] - self.m0[2]) / dt_,
            "loadavg_1min_start": self.load0[0],
            "loadavg_1min_end": os.getloadavg()[0],
        }
        return out
