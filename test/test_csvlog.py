"""The logger's pure core (crane_control.csvlog): columns, accounting, files, parameters.

No ROS here. The codec the logger decodes with is the contract's
(crane_msgs_py.controller_state), tested in test_controller_state.py.
"""

from __future__ import annotations

import errno
import io
import json
import math
import os
import subprocess
import sys
import threading
import time

import pandas as pd
import pytest
import yaml

from crane_control.csvlog.columns import Layout, format_rows
from crane_control.csvlog.files import (
    BackgroundSync,
    LineFile,
    RunFolderError,
    create_run_folder,
)
from crane_control.csvlog.pairing import SampleMatcher
from crane_control.csvlog.paramlog import (
    EVENTS_COLUMNS,
    ParamHistory,
    events_rows,
    format_value,
    params_yaml,
)
from crane_control.csvlog.runlog import RunLog
from crane_control.csvlog.samplecount import ControllerSampleCount
from crane_control.csvlog.seqtrack import SeqTracker
from crane_control.csvlog.settings import SCHEMA as LOGGER_SCHEMA
from crane_control.laws import LAW_IDS, LAW_NAMES
from crane_msgs_py.controller_state import CONTROLLER_STATE_HEADER as HEADER
from crane_msgs_py.runtime.schema import by_name, check_values

APDSMC = (*HEADER, "s_mps", "int_s_m", "P_hat_1_kg", "P_hat_2_n", "P_hat_3_ns2pm2")
LQR = HEADER
T0 = 1_700_000_000.0


def record(i, labels=APDSMC, seq=None, stamp=None, law="apdsmc", samples=None):
    """Values of a synthetic record number i (1 kHz stamps from T0); ``samples``: the
    controller's sample count (default: it answered every sample, seq + 1)."""
    st = T0 + i * 1e-3 if stamp is None else stamp
    seq = i if seq is None else seq
    samples = seq + 1 if samples is None else samples
    vals = [st, float(seq), float(samples), float(LAW_IDS[law]), 0.6 * i / (i + 100.0)]
    vals += [0.1 + i * 1e-4, -0.02 * math.sin(i / 50), 0.3, 0.6, 12.5 + i, 12.5 + i, 0.0]
    vals += [0.001 * k * i + 1.0 / 3.0 for k in range(len(labels) - len(HEADER))]
    return tuple(vals)


# --- columns and rows ----------------------------------------------------------------


def test_columns_have_units_time_first_and_the_law_name_instead_of_its_id():
    lay = Layout(APDSMC, HEADER)
    assert lay.columns == (
        "time_s",
        "stamp_s",
        "seq",
        "samples",
        "x_m",
        "x_dot_mps",
        "theta_rad",
        "theta_dot_radps",
        "target_m",
        "force_raw_n",
        "force_n",
        "saturated",
        "law",
        "s_mps",
        "int_s_m",
        "P_hat_1_kg",
        "P_hat_2_n",
        "P_hat_3_ns2pm2",
    )


def test_a_law_label_that_collides_with_a_logger_column_is_renamed():
    lay = Layout((*HEADER, "law", "time_s", "law_law"), HEADER)
    assert lay.columns[-3:] == ("law_law_2", "law_time_s", "law_law")
    assert len(set(lay.columns)) == len(lay.columns)


@pytest.mark.parametrize(
    "labels, reason",
    [
        (("x_m", *HEADER), "do not start"),
        ((*HEADER, "s_mps", "s_mps"), "twice"),
        ((*HEADER, "bad,name"), "snake_case"),
        ((*HEADER, "9lives"), "digit"),
    ],
)
def test_a_record_that_cannot_name_columns_is_refused(labels, reason):
    with pytest.raises(ValueError, match=reason):
        Layout(labels, HEADER)


def test_rows_round_trip_through_pandas_exactly_including_non_finite_values():
    lay = Layout(APDSMC, HEADER)
    vals = list(record(7))
    vals[-1], vals[-2], vals[-3] = math.nan, math.inf, 1e-300
    rows = [lay.row(0.007, tuple(vals), "apdsmc")]
    df = pd.read_csv(io.StringIO(lay.header_line + format_rows(lay, rows)))
    assert list(df.columns) == list(lay.columns)
    r = df.iloc[0]
    assert r["seq"] == 7 and df["seq"].dtype.kind == "i"
    assert r["law"] == "apdsmc"
    assert r["samples"] == 8 and df["samples"].dtype.kind == "i"
    assert r["x_m"] == vals[4]  # repr is the shortest exact form: bit-for-bit equal
    assert r["stamp_s"] == vals[0]
    assert math.isnan(r["P_hat_3_ns2pm2"]) and r["P_hat_2_n"] == math.inf
    assert r["P_hat_1_kg"] == 1e-300


# --- accounting ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "seqs, gaps, lost, resets",
    [
        ([0, 1, 2, 3], 0, 0, 0),
        ([5, 6, 7], 0, 0, 0),  # the logger started late: nothing lost while it ran
        ([0, 1, 5, 6], 1, 3, 0),
        ([0, 2, 4], 2, 2, 0),
        ([0, 1, 1, 2], 0, 0, 1),  # duplicate
        ([0, 1, 2, 0, 1], 0, 0, 1),  # restarted controller, its first record received
        ([0, 1, 2, 3, 1, 2], 1, 1, 1),  # restarted: its record 0 never arrived
        ([0, 1, 2, 6, 2, 3], 2, 5, 1),  # a gap, then a restart that lost two
    ],
)
def test_seq_jumps_are_counted_as_gaps_and_lost_records(seqs, gaps, lost, resets):
    t = SeqTracker()
    for k, s in enumerate(seqs):
        t.see(s, k * 1e-3)
    assert (t.gaps, t.lost, t.resets) == (gaps, lost, resets)
    assert len(t.listed) == gaps


def test_records_a_restarted_controller_numbered_before_the_first_received_are_lost():
    # kill -9 of the controller at seq 328259, a new one whose first 1117 records
    # (seq 0..1116) never reached the logger
    t = SeqTracker()
    for s in range(328250, 328260):
        t.see(s, 0.0)
    t.see(1117, 330.5)
    t.see(1118, 330.501)
    assert (t.lost, t.gaps, t.resets, t.last) == (1117, 1, 1, 1118)
    assert t.listed == [
        {"time_s": 330.5, "after_seq": 328259, "next_seq": 1117, "lost": 1117, "reset": True}
    ]
    assert t.new_notes == [
        "seq went back from 328259 to 1117 (controller restart?): lost the 1117 record(s) "
        "it numbered before (at time_s ~330.500)"
    ]


def _feed(m: SampleMatcher, events: str) -> SampleMatcher:
    for ev in events.split():
        kind, t = ev[0], float(ev[1:])
        (m.add_sample if kind == "s" else m.add_record)(t)
    m.finish()
    return m


@pytest.mark.parametrize(
    "events, expect",
    [
        ("s1 r1 s2 r2 s3 r3", dict(with_record=3)),
        ("r1 s1 r2 s2", dict(with_record=2)),  # record delivered before its sample
        ("s1 r1 s2 s3 r3", dict(with_record=2, without_record=1)),  # s2 skipped
        ("s1 s2 s3 r3 s4 r4", dict(with_record=2, before_first_record=2)),
        ("s1 r1 s2 s3", dict(with_record=1, after_last_record=2)),
        ("r1 s2 r2", dict(with_record=1, records_without=1, records_before_first=1)),
        ("s1 r1 s3 r3 s2", dict(with_record=2, without_record=1)),  # s2 arrives too late
        # the logger's joint_states matched late: r1, r2 never get a sample
        ("r1 r2 r3 s3 r4 s4", dict(with_record=2, records_without=2, records_before_first=2)),
        ("r1 r2", dict(records_without=2, records_before_first=2)),  # no sample at all
        ("s1 r1 r2 r3 s3", dict(with_record=2, records_without=1)),  # s2 lost mid-run
    ],
)
def test_plant_samples_are_paired_with_the_records_answering_them(events, expect):
    m = _feed(SampleMatcher(), events)
    c = m.counts()
    got = {
        "with_record": c["plant_samples_with_record"],
        "without_record": c["plant_samples_without_record"],
        "before_first_record": c["plant_samples_before_first_record"],
        "after_last_record": c["plant_samples_after_last_record"],
        "records_without": c["records_without_plant_sample"],
        "records_before_first": c["records_before_first_plant_sample"],
    }
    assert got == {k: expect.get(k, 0) for k in got}
    assert c["plant_samples"] == events.count("s")


def _records_and_samples(n: int, record_delay: int, sample_delay: int) -> list[tuple]:
    """Events of n 1 kHz steps, each record / sample delivered ``*_delay`` steps late."""
    ev = [(k + record_delay, 1, "r", k * 1e-3) for k in range(n)]
    ev += [(k + sample_delay, 0, "s", k * 1e-3) for k in range(n)]
    return sorted(ev)


@pytest.mark.parametrize("record_delay, sample_delay", [(3500, 0), (0, 3500), (0, 0)])
def test_a_stream_held_back_for_seconds_still_pairs_every_sample(record_delay, sample_delay):
    # A reliable reader that missed one message gets it, and everything after it, only
    # when the writer re-sends: Fast DDS waits for its heartbeat, 3 s by default.
    m = SampleMatcher()
    for _, _, kind, t in _records_and_samples(8000, record_delay, sample_delay):
        (m.add_sample if kind == "s" else m.add_record)(t)
    m.finish()
    c = m.counts()
    assert c["plant_samples_with_record"] == 8000, c
    assert c["records_without_plant_sample"] == 0 and c["plant_samples_without_record"] == 0
    assert m.plant_log_note() == ""


def test_records_before_the_first_plant_sample_make_the_plant_log_incomplete_and_say_why():
    # scripts/experiment --duration 5: the logger's joint_states subscription matched the
    # simulator 2.388 s after the controller's did
    m = SampleMatcher()
    late = 2388
    for k in range(5000):
        t = k * 1e-3
        if k >= late:
            m.add_sample(t)
        m.add_record(t)
        if k == late:
            assert m.records_without_sample == late  # settled as soon as it is certain
            assert len(m.early) == 0
    m.finish()
    c = m.counts()
    assert c["records_without_plant_sample"] == c["records_before_first_plant_sample"] == late
    assert c["plant_samples_with_record"] == 5000 - late
    assert m.new_notes == [
        "the first plant sample came after 2388 control record(s) (2.388 s of stamps): they "
        "have no plant sample (the logger's joint_states subscription matched the plant late)"
    ]
    assert m.plant_log_note() == (
        "plant log incomplete: 2388 of 5000 control records have no plant sample: 2388 "
        "before the logger's first plant sample (its joint_states subscription matched the "
        "plant after the controller's)"
    )


def test_a_stopped_controller_leaves_bounded_memory_and_counts_every_sample():
    m = SampleMatcher(horizon_s=2.0)
    m.add_sample(0.0)
    m.add_record(0.0)
    for k in range(1, 10001):  # 10 s of samples at 1 kHz, no record
        m.add_sample(k * 1e-3)
    assert len(m.pending) <= 2001
    m.finish()
    c = m.counts()
    assert c["plant_samples_after_last_record"] == 10000
    assert c["plant_samples_without_record"] == 0
    # The same, but the controller comes back at 10 s: the samples in between had no record.
    m = SampleMatcher(horizon_s=2.0)
    m.add_sample(0.0)
    m.add_record(0.0)
    for k in range(1, 10001):
        m.add_sample(k * 1e-3)
    m.add_record(10.0)
    m.finish()
    assert m.counts()["plant_samples_without_record"] == 9999
    assert m.counts()["plant_samples_with_record"] == 2
    # the default horizon keeps 10 s of 1 kHz samples at most
    m = SampleMatcher()
    m.add_record(0.0)
    for k in range(20001):
        m.add_sample(k * 1e-3)
    assert len(m.pending) <= 10001


# --- samples without a record, from the records' own counters ----------------------


@pytest.mark.parametrize(
    "records, expect",
    [
        # (seq, samples) of each logged record -> (samples, without, before_first)
        ([(0, 1), (1, 2), (2, 3)], (3, 0, 0)),  # every sample answered
        ([(0, 1), (1, 4), (2, 5)], (5, 2, 0)),  # two samples skipped (invalid, repeated)
        ([(0, 1), (3, 4), (4, 5)], (5, 0, 0)),  # two records lost: their samples had records
        ([(0, 1), (3, 6)], (6, 2, 0)),  # two records lost and two samples skipped
        ([(500, 520), (501, 521)], (2, 0, 519)),  # the logger started late
        ([(0, 1), (1, 2), (1, 2), (2, 3)], (3, 0, 0)),  # a duplicate record
        ([(0, 1), (1, 2), (0, 3), (1, 4)], (6, 2, 0)),  # a restart: 2 samples before its 1st
        ([(0, 1), (1, 2), (4, 5)], (5, 0, 0)),  # restart would look like a gap: no count
    ],
)
def test_samples_without_a_record_come_from_the_records_seq_and_samples(records, expect):
    c = ControllerSampleCount()
    for seq, samples in records:
        c.add(seq, samples)
    got = c.counts()
    assert (
        got["plant_samples"],
        got["plant_samples_without_record"],
        got["plant_samples_before_first_record"],
    ) == expect
    assert got["plant_samples_with_record"] == expect[0] - expect[1]
    assert got["records_without_plant_sample"] is None  # not known without the samples


def test_by_default_the_run_log_counts_skipped_samples_from_the_records_alone(tmp_path):
    log = _log(tmp_path)  # no add_sample at all: the logger subscribes to no samples
    samples = 0
    for i in range(100):
        samples += 3 if i in (40, 41) else 1  # the controller skipped 2 samples twice
        log.add_record(APDSMC, record(i, samples=samples))
    log.add_record(APDSMC, record(100, samples=math.nan))  # not a count: malformed
    log.add_record(APDSMC, record(101, samples=samples + 1.5))
    s = log.close(interrupted=False)
    assert s["plant_samples_from"] == "controller_state"
    assert (s["plant_samples"], s["plant_samples_without_record"]) == (104, 4)
    assert s["malformed_records"] == 2 and "samples" in s["malformed_reason"]
    assert s["plant_log_complete"] is True and s["plant_log_note"] == ""
    df = pd.read_csv(tmp_path / "run" / "log.csv")
    assert df["samples"].dtype.kind == "i" and df["samples"].iloc[-1] == 104
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == s


# --- the run folder ------------------------------------------------------------------


def _log(tmp_path, **kw) -> RunLog:
    return RunLog(tmp_path / "run", HEADER, LAW_NAMES, **kw)


class _SlowFsync:
    """os.fsync that blocks until released (or fails with ``error``), counting its calls."""

    def __init__(self, error: int | None = None) -> None:
        self.release = threading.Event()
        self.started = threading.Event()
        self.calls = 0
        self.error = error

    def __call__(self, fd: int) -> None:
        self.calls += 1
        self.started.set()
        assert self.release.wait(10.0)
        if self.error is not None:
            raise OSError(self.error, os.strerror(self.error))


def _wait_for(pred, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while not pred() and time.monotonic() < end:
        time.sleep(0.001)
    return pred()


def test_a_background_fsync_returns_at_once_and_skips_while_one_runs(tmp_path, monkeypatch):
    slow = _SlowFsync()
    monkeypatch.setattr(os, "fsync", slow)
    f = LineFile(tmp_path / "a.csv")
    sync = BackgroundSync()
    assert sync.request(f) is True  # returns although the fsync blocks
    assert slow.started.wait(10.0)
    assert sync.request(f) is False  # the previous one still runs: skipped
    os.close(f.fd)  # the file may close meanwhile: the thread syncs its own descriptor
    f.fd = -1
    slow.release.set()
    assert _wait_for(lambda: sync.done == 1)
    assert sync.failure is None and slow.calls == 1
    assert sync.request(LineFile(tmp_path / "b.csv")) is True  # free again
    sync.close()
    assert sync.done == 2


def test_a_failed_background_fsync_is_the_disk_error_and_stops_logging(tmp_path, monkeypatch):
    log = _log(tmp_path)
    log.add_record(APDSMC, record(0))
    log.flush()
    slow = _SlowFsync(error=errno.EIO)
    monkeypatch.setattr(os, "fsync", slow)
    log.sync_soon()
    slow.release.set()
    assert _wait_for(lambda: log._syncer.done == 1)
    notes = log.take_notes()
    assert [lvl for lvl, _ in notes] == ["error"] and "Input/output error" in notes[0][1]
    log.add_record(APDSMC, record(1))
    log.flush()
    monkeypatch.undo()
    s = log.close(interrupted=True)
    assert s["rows_written"] == 1 and s["rows_not_written"] == 1
    assert "log.csv failed: Input/output error" in s["disk_error"]


def test_one_row_per_record_time_strictly_increasing_and_a_summary(tmp_path):
    log = _log(tmp_path, plant_samples=True)  # pairs the plant's samples
    for i in range(250):
        log.add_sample(T0 + i * 1e-3)
        log.add_record(APDSMC, record(i))
    log.flush()
    for i in range(250, 300):
        log.add_record(APDSMC, record(i))
    s = log.close(interrupted=True, stop_reason="stopped")
    df = pd.read_csv(tmp_path / "run" / "log.csv")
    assert len(df) == 300 == s["rows_written"]
    assert df["time_s"].iloc[0] == 0.0
    assert (df["time_s"].diff().dropna() > 0).all()
    assert df["time_s"].tolist() == [round(i * 1e-3, 6) for i in range(300)]
    assert df["seq"].tolist() == list(range(300))
    assert set(df["law"]) == {"apdsmc"}
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved == s
    assert s["interrupted"] is True and s["lost_records"] == 0 and s["disk_error"] is None
    assert s["plant_samples_with_record"] == 250
    assert s["plant_samples_without_record"] == 0
    # the last 50 records came without their samples
    assert s["records_without_plant_sample"] == 50 and s["plant_log_complete"] is False
    assert s["plant_log_note"].startswith("plant log incomplete: 50 of 300 control records")


def test_the_run_log_warns_once_when_records_came_before_the_first_plant_sample(tmp_path):
    log = _log(tmp_path, plant_samples=True)  # pairs the plant's samples
    for i in range(300):
        if i >= 120:
            log.add_sample(T0 + i * 1e-3)
        log.add_record(APDSMC, record(i))
    notes = log.take_notes()
    assert [lvl for lvl, m in notes if "first plant sample came after 120" in m] == ["warn"]
    assert log.take_notes() == []
    s = log.close(interrupted=True)
    assert s["records_before_first_plant_sample"] == s["records_without_plant_sample"] == 120
    assert s["plant_log_complete"] is False and "120 before" in s["plant_log_note"]
    assert s["rows_written"] == 300  # the rows are all there: only the cross-check is short


def test_non_monotonic_stamps_lost_records_and_bad_records_are_counted_not_written(tmp_path):
    log = _log(tmp_path)
    for i in range(10):
        log.add_record(APDSMC, record(i))
    log.add_record(APDSMC, record(10, stamp=T0 + 9e-3))  # repeated stamp
    log.add_record(APDSMC, record(11, stamp=T0 + 5e-3))  # older stamp
    log.add_record(APDSMC, record(12, stamp=math.nan))
    log.add_record(APDSMC, record(13)[:-1])  # fewer values than labels
    log.add_record(APDSMC, record(17))  # seq 13..16 lost (13 arrived, but malformed)
    log.reject("truncated Float64MultiArray")
    s = log.close(interrupted=False)
    df = pd.read_csv(tmp_path / "run" / "log.csv")
    assert df["seq"].tolist() == [*range(10), 17]
    assert s["non_monotonic_dropped"] == 2
    assert s["malformed_records"] == 3
    assert s["records_received"] == 16
    assert s["gaps"] == 1 and s["lost_records"] == 5  # seq 12 (nan stamp) and 13 bad: 12-16
    assert s["rows_written"] == 11


def test_changed_labels_start_a_new_part_file_and_time_continues(tmp_path):
    log = _log(tmp_path)
    for i in range(100):
        log.add_record(APDSMC, record(i))
    for i in range(100, 150):
        log.add_record(LQR, record(i, LQR, law="lqr"))
    for i in range(150, 160):
        log.add_record(APDSMC, record(i))
    s = log.close(interrupted=False)
    run = tmp_path / "run"
    a, b, c = (pd.read_csv(run / n) for n in ("log.csv", "log.part2.csv", "log.part3.csv"))
    assert (len(a), len(b), len(c)) == (100, 50, 10)
    assert list(b.columns) == list(Layout(LQR, HEADER).columns)
    assert "P_hat_1_kg" in a.columns and "P_hat_1_kg" not in b.columns
    assert set(b["law"]) == {"lqr"}
    t = pd.concat([a, b, c])["time_s"]
    assert (t.diff().dropna() > 0).all() and t.iloc[-1] == 0.159
    assert [p["file"] for p in s["parts"]] == ["log.csv", "log.part2.csv", "log.part3.csv"]
    assert s["rows_written"] == 160


def test_duration_finishes_the_log_with_exactly_the_rows_of_that_span(tmp_path):
    log = _log(tmp_path, duration_s=0.5)
    for i in range(800):
        log.add_record(APDSMC, record(i))
        if i == 499:
            assert not log.finished
    assert log.finished
    s = log.close(interrupted=False, stop_reason="duration")
    assert s["rows_written"] == 500 and s["records_after_duration"] == 300
    df = pd.read_csv(tmp_path / "run" / "log.csv")
    assert df["time_s"].iloc[-1] == 0.499


def test_a_log_without_records_still_reads_as_an_empty_table(tmp_path):
    s = _log(tmp_path).close(interrupted=True)
    df = pd.read_csv(tmp_path / "run" / "log.csv")
    assert len(df) == 0 and df.columns[0] == "time_s" and "law" in df.columns
    assert s["rows_written"] == 0
    assert list(pd.read_csv(tmp_path / "run" / "events.csv").columns) == list(EVENTS_COLUMNS)


def test_an_existing_target_is_refused_and_left_untouched(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    (target / "log.csv").write_text("precious\n")
    with pytest.raises(RunFolderError, match="already exists"):
        _log(tmp_path)
    assert (target / "log.csv").read_text() == "precious\n"
    assert sorted(os.listdir(target)) == ["log.csv"]


def test_an_unwritable_path_is_refused_with_the_reason(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(RunFolderError, match="cannot create the run folder"):
        create_run_folder(blocker / "run")
    assert blocker.read_text() == "x"


def test_missing_parent_folders_are_created(tmp_path):
    p = create_run_folder(tmp_path / "runs" / "2024" / "a")
    assert p.is_dir()


class _FillingDisk:
    """os.write that accepts ``budget`` bytes in total, then fails with ENOSPC."""

    def __init__(self, budget: int) -> None:
        self.budget = budget

    def __call__(self, fd, data) -> int:
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = min(len(data), self.budget)
        self.budget -= n
        return os.write(fd, bytes(data[:n]))


def test_a_full_disk_stops_logging_once_and_leaves_whole_lines(tmp_path):
    log = _log(tmp_path)
    log._first_file._os_write = _FillingDisk(5000)
    for i in range(100):
        log.add_record(APDSMC, record(i))
    log.flush()
    notes = log.take_notes()
    assert [lvl for lvl, _ in notes] == ["error"]
    assert "No space left" in notes[0][1] and "logging stopped" in notes[0][1]
    for i in range(100, 200):
        log.add_record(APDSMC, record(i))
    log.flush()
    log.sync_soon()
    assert log.take_notes() == []  # reported once
    s = log.close(interrupted=True)
    raw = (tmp_path / "run" / "log.csv").read_bytes()
    assert 0 < len(raw) <= 5000 and raw.endswith(b"\n")
    df = pd.read_csv(tmp_path / "run" / "log.csv")
    assert len(df) == s["rows_written"] > 0
    assert df["seq"].tolist() == list(range(len(df)))
    assert s["rows_written"] + s["rows_not_written"] == 200
    assert "No space left" in s["disk_error"]


def test_a_real_file_size_limit_gives_whole_lines_and_one_error(tmp_path):
    # The kernel's limit (RLIMIT_FSIZE) in a child: a genuine short write, then EFBIG.
    code = f"""
import resource, signal, sys, json
sys.path[:0] = {sys.path!r}
from test_csvlog import APDSMC, HEADER, record
from crane_control.csvlog.runlog import RunLog
from crane_control.csvlog.samplecount import ControllerSampleCount
from crane_control.laws import LAW_NAMES
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
log = RunLog({str(tmp_path / "run")!r}, HEADER, LAW_NAMES)
for i in range(1000):
    log.add_record(APDSMC, record(i))
    if i % 100 == 99:
        log.flush()
notes = log.take_notes()
s = log.close(interrupted=False)
print(json.dumps([notes, s["rows_written"], s["rows_not_written"], s["disk_error"]]))
"""
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=os.path.dirname(__file__),
    )
    assert r.returncode == 0, r.stderr
    notes, written, not_written, err = json.loads(r.stdout)
    assert [lvl for lvl, _ in notes] == ["error"] and "too large" in err
    raw = (tmp_path / "run" / "log.csv").read_bytes()
    assert len(raw) <= 20000 and raw.endswith(b"\n")
    assert len(pd.read_csv(tmp_path / "run" / "log.csv")) == written
    assert written + not_written == 1000 and not_written > 0


def test_line_file_cuts_a_half_written_batch_back_to_its_last_full_line(tmp_path):
    f = LineFile(tmp_path / "x.csv")
    f.write("a,b\n")
    f._os_write = _FillingDisk(9)
    with pytest.raises(OSError):
        f.write("1,2\n3,4\n5,6\n")
    f.close()
    assert (tmp_path / "x.csv").read_text() == "a,b\n1,2\n3,4\n"
    assert f.lines_kept == 2


# --- parameters ----------------------------------------------------------------------


def test_params_yaml_is_a_ros_params_file_with_flat_names():
    text = params_yaml(
        {
            "/crane_controller": {
                "apdsmc.k_p": 50.0,
                "law": "apdsmc",
                "apdsmc.sigma": [20.0, 20.0, 20.0],
                "tag": "1.0",
                "empty": [],
                "unset": None,
                "n": 3,
                "on": True,
            },
            "/crane_logger": {"flush_period": 0.1},
        },
        missing=["crane_sim"],
    )
    data = yaml.safe_load(text)
    p = data["/crane_controller"]["ros__parameters"]
    assert p == {
        "apdsmc.k_p": 50.0,
        "law": "apdsmc",
        "apdsmc.sigma": [20.0, 20.0, 20.0],
        "tag": "1.0",
        "n": 3,
        "on": True,
    }
    assert data["/crane_logger"]["ros__parameters"] == {"flush_period": 0.1}
    assert "crane_sim" in text and "/crane_controller:empty" in text  # said, not dropped silently
    assert "apdsmc.sigma: [20.0, 20.0, 20.0]" in text


def test_events_give_every_change_its_old_value():
    h = ParamHistory()
    h.seed("/crane_controller", {"apdsmc.k_p": 50.0, "law": "apdsmc"})
    c1 = h.changes("/crane_controller", {}, {"apdsmc.k_p": 42.0}, [])
    c2 = h.changes("/crane_controller", {}, {"apdsmc.k_p": 40.0}, [])
    h.seed("/crane_controller", {"apdsmc.k_p": 50.0})  # a late snapshot does not win
    c3 = h.changes("/crane_controller", {"extra": [1.0, 2.0]}, {"apdsmc.k_p": 1.0}, ["law"])
    assert c1 == [("apdsmc.k_p", "changed", 50.0, 42.0)]
    assert c2 == [("apdsmc.k_p", "changed", 42.0, 40.0)]
    assert c3 == [
        ("extra", "new", None, [1.0, 2.0]),
        ("apdsmc.k_p", "changed", 40.0, 1.0),
        ("law", "deleted", "apdsmc", None),
    ]
    text = ",".join(EVENTS_COLUMNS) + "\n" + events_rows(1.25, T0, "/crane_controller", c3)
    df = pd.read_csv(io.StringIO(text), keep_default_na=False)
    assert df["new"].tolist() == ["[1.0, 2.0]", "1.0", ""]
    assert df["old"].tolist() == ["", "40.0", "apdsmc"]
    assert df["time_s"].tolist() == [1.25] * 3


@pytest.mark.parametrize(
    "value, text",
    [
        (0.1, "0.1"),
        (True, "true"),
        (3, "3"),
        ("a,b", "a,b"),
        ((1.0, 2.5), "[1.0, 2.5]"),
        (None, ""),
    ],
)
def test_parameter_values_are_written_unambiguously(value, text):
    assert format_value(value) == text


@pytest.mark.parametrize(
    "values, reason",
    [
        ({"flush_period": 0.1, "duration": 0.0, "fsync_period": 1.0}, ""),
        ({"snapshot_nodes": ("crane_driver",), "output_dir": "runs/a"}, ""),
        ({"flush_period": 0.0}, "flush_period must be >= 0.001 and <= 10 s, got 0.0"),
        ({"duration": -1.0}, "duration must be >= 0 and <= 1e+06 s, got -1.0"),
        ({"fsync_period": math.nan}, "fsync_period must be finite [s], got nan"),
        ({"snapshot_timeout": -2.0}, "snapshot_timeout must be >= 0 and <= 600 s, got -2.0"),
        ({"duration": 5}, "duration must be a floating-point number [s] (write 5.0), got 5"),
        ({"snapshot_nodes": "crane_sim"}, "snapshot_nodes must be a list of strings"),
    ],
)
def test_settings_are_validated_by_the_loggers_schema_with_a_reason(values, reason):
    got = check_values(by_name(LOGGER_SCHEMA), values)
    assert got.startswith(reason) if reason else got == "", got
