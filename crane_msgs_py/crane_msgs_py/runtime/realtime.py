"""A real-time scheduling priority for the calling thread (Linux ``SCHED_FIFO``).

The hardware driver's device thread and the emulated board's loop ask for one: under CPU
contention a normal-priority thread can wait several milliseconds for a core, which the
driver's 20 ms command watchdog cannot spare. ``SCHED_FIFO`` needs ``CAP_SYS_NICE`` (root,
or ``rtprio`` in ``/etc/security/limits.conf``); without it the thread runs as before and
the caller reports why. The kernel's real-time throttling (``sched_rt_runtime_us``,
95 % by default) still keeps a runaway thread from locking up the machine.

It cannot help against the pauses of a virtual machine's host: then no thread of the
guest runs at all.
"""

from __future__ import annotations

import os

MAX_PRIORITY = 99
"""Highest ``SCHED_FIFO`` priority on Linux."""


def check_priority(value: object) -> str:
    """Reason ``value`` is not a usable priority (0: off, 1..99: ``SCHED_FIFO``), or ""."""
    if isinstance(value, bool) or not isinstance(value, int):
        return f"realtime priority must be an integer 0..{MAX_PRIORITY}, got {value!r}"
    if not 0 <= value <= MAX_PRIORITY:
        return f"realtime priority must be 0 (off) .. {MAX_PRIORITY}, got {value}"
    return ""


def _not_to_request(priority: int) -> str:
    """Why ``priority`` asks for no change ("" when it does); ValueError if it is invalid."""
    reason = check_priority(priority)
    if reason:
        raise ValueError(reason)
    if priority == 0:
        return "normal scheduling (realtime priority 0: off)"
    if not hasattr(os, "sched_setscheduler"):
        return "normal scheduling: this OS has no SCHED_FIFO"
    return ""


def _refused(priority: int) -> str:
    return (
        f"normal scheduling: SCHED_FIFO {priority} refused (needs CAP_SYS_NICE: root, "
        "or an rtprio limit in /etc/security/limits.conf)"
    )


def request_fifo(priority: int) -> tuple[bool, str]:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority`` (0: leave it alone).

    Returns (granted, a sentence for the log / diagnostics)."""
    skip = _not_to_request(priority)
    if skip:
        return False, skip
    try:
        # pid 0 is the calling thread on Linux: only this thread changes class.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return False, _refused(priority)
    except OSError as e:
        return False, f"normal scheduling: SCHED_FIFO {priority} failed: {e}"
    return True, f"SCHED_FIFO priority {priority}"


def request_fifo_for_process(priority: int) -> tuple[bool, str]:
    """Put every thread of this process under ``SCHED_FIFO`` at ``priority``, as
    ``chrt -f -a -p`` would: the middleware's receive threads and the executor as well as
    the caller. Threads started later inherit the class of the thread that starts them.

    Returns (granted, a sentence for the log / diagnostics); on a refusal no thread is
    left changed."""
    skip = _not_to_request(priority)
    if skip:
        return False, skip
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError as e:
        return False, f"normal scheduling: cannot list this process's threads: {e}"
    done: list[tuple[int, int, os.sched_param]] = []
    try:
        for tid in tids:
            try:
                before = (os.sched_getscheduler(tid), os.sched_getparam(tid))
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:
                continue  # the thread ended meanwhile
            done.append((tid, *before))
    except PermissionError:
        for tid, policy, param in done:  # all or nothing
            try:
                os.sched_setscheduler(tid, policy, param)
            except OSError:
                pass
        return False, _refused(priority)
    except OSError as e:
        return False, f"normal scheduling: SCHED_FIFO {priority} failed: {e}"
    return True, f"SCHED_FIFO priority {priority} (all {len(done)} threads)"


def current_policy() -> str:
    """The calling thread's scheduling class and priority, for a report."""
    if not hasattr(os, "sched_getscheduler"):
        return "unknown"
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
    return f"{names.get(policy, str(policy))} {os.sched_getparam(0).sched_priority}"


LOOP_PRIORITY = 40
"""Default ``realtime_priority`` of the control loop's processes (the controller, the
simulator): below the hardware driver's 50, so on the testbed the driver's device thread and
its watchdog still preempt the controller."""


def priority_param(who: str, default: int = LOOP_PRIORITY):
    """The read-only ``realtime_priority`` parameter of a node (``who``: "the controller's")."""
    from crane_msgs_py.runtime.schema import Param  # (schema is pure too; kept lazy here)

    return Param(
        "realtime_priority",
        default,
        "1",
        f"SCHED_FIFO priority of {who} threads (0: normal scheduling; refused without "
        "CAP_SYS_NICE: a warning, then normal scheduling)",
        0,
        MAX_PRIORITY,
        read_only=True,
    )


class ProcessScheduling:
    """What :func:`request_fifo_for_process` gave a node: for its log and /diagnostics.

    ``apply(priority, log)`` asks for the priority (all threads of the process, the
    middleware's as well as the executor's: the loop runs through all of them), logs the
    outcome (``log.warning`` when refused, ``log.info`` when granted; ``log`` is any object
    with those methods, e.g. an rclpy logger) and keeps it in :attr:`granted` and
    :attr:`status`.
    """

    def __init__(self) -> None:
        self.requested = 0
        self.granted = False
        self.status = "normal scheduling (not requested yet)"

    def apply(self, priority: int, log) -> bool:
        self.requested = priority
        self.granted, self.status = request_fifo_for_process(priority)
        if priority and not self.granted:
            log.warning(self.status)
        elif self.granted:
            log.info(self.status)
        return self.granted

    def diagnostics(self) -> list[tuple[str, str]]:
        """The key/value pairs for a DiagnosticStatus."""
        return [
            ("scheduling", self.status),
            ("realtime_priority", str(self.requested)),
            ("realtime_granted", str(self.granted)),
        ]
