"""The real-time priority the driver's device thread (and the emulated board) ask for."""

from __future__ import annotations

import os
import threading

import pytest

from crane_msgs_py.runtime.realtime import (
    check_priority,
    current_policy,
    request_fifo,
    request_fifo_for_process,
)


@pytest.mark.parametrize("bad", [-1, 100, 2.5, True, "50", None])
def test_a_priority_outside_0_to_99_is_refused_with_the_reason(bad):
    assert "realtime priority must be" in check_priority(bad)
    with pytest.raises(ValueError, match="realtime priority must be"):
        request_fifo(bad)


def test_priority_0_leaves_scheduling_alone():
    before = current_policy()
    granted, how = request_fifo(0)
    assert not granted and "off" in how
    assert current_policy() == before


def test_sched_fifo_changes_the_calling_thread_only():
    seen: dict[str, object] = {}

    def worker() -> None:
        seen["result"] = request_fifo(7)
        seen["policy"] = current_policy()

    t = threading.Thread(target=worker)
    t.start()
    t.join(5.0)
    granted, how = seen["result"]
    if not granted:  # an unprivileged user: the refusal must say why and change nothing
        assert "refused" in how and "CAP_SYS_NICE" in how
        assert seen["policy"].startswith("SCHED_OTHER")
        pytest.skip(f"no CAP_SYS_NICE here: {how}")
    assert how == "SCHED_FIFO priority 7"
    assert seen["policy"] == "SCHED_FIFO 7"
    assert current_policy() == "SCHED_OTHER 0"  # this (the main) thread is untouched
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_a_whole_process_goes_under_sched_fifo_and_new_threads_inherit_it():
    import subprocess
    import sys

    code = """
import os, threading
from crane_msgs_py.runtime.realtime import request_fifo_for_process, current_policy
threading.Thread(target=lambda: threading.Event().wait(2), daemon=True).start()
granted, how = request_fifo_for_process(9)
seen = []
t = threading.Thread(target=lambda: seen.append(current_policy()))
t.start(); t.join()
def policy(tid):
    try:
        return os.sched_getscheduler(tid)
    except ProcessLookupError:  # a thread that just ended can still be listed
        return None
pols = {policy(int(x)) for x in os.listdir('/proc/self/task')} - {None}
print(granted, '|', how, '|', current_policy(), '|', seen[0], '|', sorted(pols))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=30, check=True
    ).stdout.strip()
    granted, how, main, child, pols = (f.strip() for f in out.split("|"))
    if granted != "True":
        assert "refused" in how and pols == f"[{os.SCHED_OTHER}]", out
        pytest.skip(f"no CAP_SYS_NICE here: {how}")
    assert how.startswith("SCHED_FIFO priority 9 (all ")
    assert main == "SCHED_FIFO 9" and child == "SCHED_FIFO 9"
    assert pols == f"[{os.SCHED_FIFO}]"


def test_priority_0_for_a_process_changes_nothing():
    before = current_policy()
    assert request_fifo_for_process(0) == (False, "normal scheduling (realtime priority 0: off)")
    assert current_policy() == before
