"""The controller's record batching (crane_control.record_batch) and the shared scheduling
helper (crane_msgs_py.runtime.realtime.ProcessScheduling): pure, no rclpy."""

from __future__ import annotations

import os

import pytest

from crane_control.record_batch import MAX_BATCH, RecordBatcher
from crane_msgs_py.controller_state import RecordDecoder
from crane_msgs_py.runtime import realtime
from crane_msgs_py.runtime.realtime import ProcessScheduling
from crane_msgs_py.runtime.realtime import request_fifo_for_process as real_request

LABELS = ("stamp_s", "seq", "a_m")


def rec(k):
    return (k * 1e-3, float(k), k / 7.0)


def collect(size):
    sent = []
    b = RecordBatcher(sent.append, size)
    b.set_labels(LABELS)
    return b, sent


def decoded(sent):
    d = RecordDecoder()
    return [r for buf in sent for r in d.records(buf)[1]]


@pytest.mark.parametrize("size", [1, 2, 10, MAX_BATCH])
def test_every_record_goes_out_in_order_one_message_per_batch(size):
    b, sent = collect(size)
    for k in range(25):
        b.add(rec(k))
    assert len(sent) == 25 // size and b.pending == 25 % size
    b.flush()
    assert decoded(sent) == [rec(k) for k in range(25)]
    assert b.messages == len(sent) == -(-25 // size)
    b.flush()  # nothing pending: nothing sent
    assert b.messages == len(sent)


def test_a_label_change_sends_the_old_sets_records_first():
    b, sent = collect(10)
    for k in range(3):
        b.add(rec(k))
    b.set_labels(("stamp_s", "seq"))
    b.add((1.0, 3.0))
    b.flush()
    d = RecordDecoder()
    assert [d.records(buf) for buf in sent] == [
        (LABELS, tuple(rec(k) for k in range(3))),
        (("stamp_s", "seq"), ((1.0, 3.0),)),
    ]


def test_a_record_of_the_wrong_length_is_refused_and_the_batch_kept():
    b, sent = collect(2)
    b.add(rec(0))
    with pytest.raises(ValueError, match="3 labels but 2 values"):
        b.add((1.0, 2.0))
    b.add(rec(1))
    assert decoded(sent) == [rec(0), rec(1)]


@pytest.mark.parametrize("size", [0, MAX_BATCH + 1])
def test_a_batch_size_out_of_range_is_refused(size):
    with pytest.raises(ValueError, match="record batch must be"):
        RecordBatcher(lambda _b: None, size)


@pytest.fixture(autouse=True)
def _real_request(monkeypatch):
    """The real request (conftest stubs it for the test process; os is patched below)."""
    monkeypatch.setattr(realtime, "request_fifo_for_process", real_request)


class _Log:
    def __init__(self):
        self.lines = []

    def warning(self, m):
        self.lines.append(("warn", m))

    def info(self, m):
        self.lines.append(("info", m))


def test_scheduling_refused_is_a_warning_and_normal_scheduling(monkeypatch):
    def refuse(*_a):
        raise PermissionError

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    s, log = ProcessScheduling(), _Log()
    assert s.apply(40, log) is False
    assert log.lines and log.lines[0][0] == "warn" and "refused" in log.lines[0][1]
    assert dict(s.diagnostics()) == {
        "scheduling": s.status,
        "realtime_priority": "40",
        "realtime_granted": "False",
    }


def test_scheduling_granted_is_logged_and_reported(monkeypatch):
    calls = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda tid, pol, par: calls.append(tid))
    s, log = ProcessScheduling(), _Log()
    assert s.apply(40, log) is True
    assert calls and log.lines[0][0] == "info" and "SCHED_FIFO priority 40" in s.status
    assert dict(s.diagnostics())["realtime_granted"] == "True"


def test_priority_zero_asks_nothing_and_logs_nothing(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", lambda *_a: pytest.fail("asked"))
    s, log = ProcessScheduling(), _Log()
    assert s.apply(0, log) is False and log.lines == [] and "normal" in s.status


def test_the_parameter_is_read_only_in_range_and_below_the_drivers():
    p = realtime.priority_param("the controller's")
    assert p.read_only and (p.lo, p.hi) == (0, realtime.MAX_PRIORITY)
    from crane_control.driver_config import DEFAULT_REALTIME_PRIORITY

    assert 0 < p.default < DEFAULT_REALTIME_PRIORITY
