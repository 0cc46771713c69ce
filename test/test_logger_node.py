"""The installed ``logger`` executable, fed with synthetic records from this process.

Each test starts ``crane_control logger`` as a child process (private ROS_DOMAIN_ID,
localhost discovery: conftest.py), publishes ``controller_state`` and ``joint_states`` the
way the controller and the plant do (through the contract's encoders), and reads the run
folder back with pandas. Issue 8 rows 13-16 are the tests named after them.
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from crane_control.laws import LAW_IDS
from crane_control.tools.graph import MATCH_SETTLE_S
from crane_msgs_py.controller_state import CONTROLLER_STATE_HEADER, RecordEncoder
from crane_msgs_py.convert import JointStateWriter, stamp_to_seconds
from crane_msgs_py.qos import DIAGNOSTICS_QOS, LOGGING_QOS, RECORD_QOS
from crane_msgs_py.topics import CONTROLLER_STATE, DIAGNOSTICS, JOINT_STATES

from helpers import NodeProcess, executable

pytestmark = [pytest.mark.node, pytest.mark.timeout(30)]

APDSMC = (
    *CONTROLLER_STATE_HEADER,
    "s_mps",
    "int_s_m",
    "P_hat_1_kg",
    "P_hat_2_n",
    "P_hat_3_ns2pm2",
)
LQR = tuple(CONTROLLER_STATE_HEADER)
BASE_NS = 1_700_000_000 * 10**9
"""Stamp of sample 0 [ns]; sample i is i ms later."""


def values_of(
    i: int, labels=APDSMC, seq: int | None = None, law: str = "apdsmc", samples: int | None = None
) -> list:
    """The record number i as a controller would publish it (stamp_s: sample i's stamp;
    ``samples``: the samples it has received, by default i + 1)."""
    stamp = stamp_to_seconds_ns(BASE_NS + i * 1_000_000)
    seq = i if seq is None else seq
    samples = i + 1 if samples is None else samples
    v = [stamp, float(seq), float(samples), float(LAW_IDS[law]), 0.6 * i / (i + 500.0)]
    v += [0.2 * math.exp(-i / 800), 0.05 * math.sin(i / 90), 0.01, 0.6, 30.0 - i / 100, 29.5, 1.0]
    v += [k + i / 7.0 for k in range(len(labels) - len(CONTROLLER_STATE_HEADER))]
    return v


def stamp_to_seconds_ns(ns: int) -> float:
    from builtin_interfaces.msg import Time

    return stamp_to_seconds(Time(sec=ns // 10**9, nanosec=ns % 10**9))


class Feeder:
    """Publishes the plant's samples and the controller's records, paced like the loop."""

    def __init__(self, ctx, name: str = "feeder") -> None:
        import rclpy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self.node = rclpy.create_node(name, context=ctx)
        self.records = self.node.create_publisher(Float64MultiArray, CONTROLLER_STATE, RECORD_QOS)
        self.samples = self.node.create_publisher(JointState, JOINT_STATES, LOGGING_QOS)
        self.encoders: dict[tuple[str, ...], RecordEncoder] = {}
        self.jw = JointStateWriter()
        self.published = 0
        self.samples_sent = 0  # what the records' samples entry counts
        self.last_i = -1

    def wait_for(self, proc: NodeProcess, timeout: float = 20.0, samples: bool = False) -> None:
        """Until the logger's readers are matched (``samples``: its plant_samples reader too)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.records.get_subscription_count() and (
                not samples or self.samples.get_subscription_count()
            ):
                # That is the publishers' side of the match; the logger's readers may match
                # a moment later: a loaded machine lost samples 300-302 of a run so
                # (scripts/experiment waits as long)
                time.sleep(MATCH_SETTLE_S)
                return
            assert proc.alive(), f"logger exited early:\n{proc.output()}"
            time.sleep(0.02)
        pytest.fail(f"the logger never subscribed:\n{proc.output()}")

    def step(self, i, labels=APDSMC, seq=None, law="apdsmc", record=True, sample=True):
        if sample:
            self.samples.publish(self.jw.write(BASE_NS + i * 1_000_000, 0.0, 0.0, 0.0, 0.0, 0.0))
            self.samples_sent += 1
        if record:
            enc = self.encoders.get(labels)
            if enc is None:
                enc = self.encoders[labels] = RecordEncoder(labels)
            self.records.publish(enc.encode(values_of(i, labels, seq, law, self.samples_sent)))
            self.published += 1
        self.last_i = i

    def run(self, steps, rate: float = 1000.0, stop=None, every=None, burst: int = 10) -> None:
        """Publish ``steps`` (ints, or kwargs dicts with "i") at ``rate`` [Hz], ``burst``
        steps at a time; ``stop()`` ends early, ``every()`` is called after each burst (to
        spin an executor)."""
        t0 = time.monotonic()
        for k, s in enumerate(steps):
            kw = s if isinstance(s, dict) else {"i": s}
            self.step(**kw)
            if k % burst == burst - 1:
                if every is not None:
                    every()
                if stop is not None and stop():
                    return
                d = t0 + (k + 1) / rate - time.monotonic()
                if d > 0:
                    time.sleep(d)


def start_logger(start_node, run: Path, *params: str) -> NodeProcess:
    args = ["-p", f"output_dir:={run}", "-p", "snapshot_timeout:=0.5"]
    for p in params:
        args += ["-p", p]
    return start_node("crane_control", "logger", *args)


def csv_rows(path: Path) -> int:
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def wait_until(pred, timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return pred()


def stop(proc: NodeProcess, sig=signal.SIGINT, timeout: float = 5.0) -> tuple[int | None, float]:
    t = time.monotonic()
    proc.signal(sig)
    rc = proc.wait(timeout)
    return rc, time.monotonic() - t


def summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


# --- rows, columns, accounting ----------------------------------------------------------


@pytest.mark.parametrize("plant_samples", [False, True], ids=["from_records", "paired"])
def test_one_row_per_published_record_with_units_and_increasing_time(
    start_node, ros_context, tmp_path, plant_samples
):
    run = tmp_path / "run"
    proc = start_logger(start_node, run, f"plant_samples:={str(plant_samples).lower()}")
    f = Feeder(ros_context)
    f.wait_for(proc, samples=plant_samples)
    n = 1500
    unanswered = {200, 201, 777, 1300, 1499}  # samples the "controller" did not answer
    sent = [i for i in range(n) if i not in unanswered]
    seq_of = {i: k for k, i in enumerate(sent)}  # seq counts the records actually published
    f.run({"i": i, "record": i in seq_of, "seq": seq_of.get(i)} for i in range(n))
    published = len(sent)
    assert wait_until(lambda: csv_rows(run / "log.csv") >= published, 10), proc.output()
    rc, _ = stop(proc)
    assert rc == 0, proc.output()

    df = pd.read_csv(run / "log.csv")
    assert list(df.columns) == [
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
    ]
    assert len(df) == published
    assert df["time_s"].iloc[0] == 0.0 and (df["time_s"].diff().dropna() > 0).all()
    assert df["time_s"].tolist() == [round(i * 1e-3, 6) for i in sent]
    assert set(df["law"]) == {"apdsmc"}
    # Every value as published, bit for bit (repr is exact).
    expect = pd.DataFrame([values_of(i, seq=seq_of[i]) for i in sent], columns=APDSMC)
    for col in ("stamp_s", "x_m", "theta_rad", "force_n", "P_hat_3_ns2pm2"):
        assert df[col].tolist() == expect[col].tolist(), col
    assert df["seq"].tolist() == list(range(published))
    assert df["samples"].tolist() == [i + 1 for i in sent]

    s = summary(run)
    assert s["rows_written"] == published and s["lost_records"] == 0 and s["gaps"] == 0
    # 1499 is the last sample: after the last record, so not counted as unanswered; the
    # records alone do not know it
    assert s["plant_samples_without_record"] == len(unanswered) - 1
    if plant_samples:
        assert s["plant_samples_from"] == "joint_states"
        assert s["plant_samples"] == n and s["plant_samples_after_last_record"] == 1
    else:
        assert s["plant_samples_from"] == "controller_state"
        assert s["plant_samples"] == n - 1 and s["plant_samples_after_last_record"] is None
    assert s["interrupted"] is True and s["disk_error"] is None


def test_a_lost_record_is_a_counted_gap_and_a_law_switch_opens_a_new_part(
    start_node, ros_context, tmp_path
):
    run = tmp_path / "run"
    proc = start_logger(start_node, run)
    f = Feeder(ros_context)
    f.wait_for(proc)
    steps: list[dict] = []
    seq = 0
    for i in range(600):
        if i in (300, 301, 302):  # the controller published these, the logger never got them
            seq += 1
            steps.append({"i": i, "record": False})
            continue
        if i >= 500:
            steps.append({"i": i, "seq": seq, "labels": LQR, "law": "lqr"})
        else:
            steps.append({"i": i, "seq": seq})
        seq += 1
    # A repeated stamp (i = 599 again): dropped and counted.
    steps.append({"i": 599, "seq": seq, "labels": LQR, "law": "lqr", "sample": False})
    f.run(steps)
    assert wait_until(lambda: csv_rows(run / "log.part2.csv") >= 100, 10), proc.output()
    rc, _ = stop(proc)
    assert rc == 0, proc.output()

    a, b = pd.read_csv(run / "log.csv"), pd.read_csv(run / "log.part2.csv")
    assert len(a) == 497 and len(b) == 100
    assert "P_hat_1_kg" in a.columns and "P_hat_1_kg" not in b.columns
    assert set(b["law"]) == {"lqr"} and b["time_s"].iloc[0] == 0.5
    assert a["seq"].diff().max() == 4  # the gap is visible in the rows too
    s = summary(run)
    assert s["gaps"] == 1 and s["lost_records"] == 3
    assert s["gap_list"] == [{"time_s": 0.303, "after_seq": 299, "next_seq": 303, "lost": 3}]
    assert s["non_monotonic_dropped"] == 1
    # the three lost records answered their samples: the records' counters say so, and
    # they count as lost records only
    assert s["plant_samples_without_record"] == 0
    assert s["rows_written"] == 597 == s["records_received"] - 1
    assert "lost 3 record(s)" in proc.output()


# --- issue 8, row 13: target exists or is unwritable ---------------------------------------


def test_an_existing_target_is_a_clear_error_and_nothing_is_overwritten(start_node, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "log.csv").write_text("an earlier run\n")
    proc = start_logger(start_node, run)
    assert proc.wait(20) == 2, proc.output()
    out = proc.output()
    assert "error:" in out and "already exists" in out and str(run) in out
    assert (run / "log.csv").read_text() == "an earlier run\n"
    assert sorted(os.listdir(run)) == ["log.csv"]


def test_an_unwritable_path_is_a_clear_error_at_start(start_node, tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("x")
    proc = start_logger(start_node, blocker / "run")
    assert proc.wait(20) == 2, proc.output()
    out = proc.output()
    assert "error: cannot create the run folder" in out and "Traceback" not in out
    assert blocker.read_text() == "x"


# --- issue 8, row 14: SIGINT / SIGTERM ---------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_run_leaves_complete_files_marked_interrupted(
    sig, start_node, ros_context, tmp_path
):
    run = tmp_path / "run"
    proc = start_logger(start_node, run)
    f = Feeder(ros_context)
    f.wait_for(proc)
    f.run(range(800))
    assert wait_until(lambda: csv_rows(run / "log.csv") >= 800, 10), proc.output()
    sent_at = [0.0]

    def signal_once_then_watch() -> bool:
        if not sent_at[0]:
            sent_at[0] = time.monotonic()
            proc.signal(sig)
        return not proc.alive()

    f.run(range(800, 5000), stop=signal_once_then_watch)  # still publishing during the stop
    rc = proc.wait(5)
    took = time.monotonic() - sent_at[0]
    assert rc == 0, proc.output()
    print(f"{signal.Signals(sig).name}: stopped in {took:.3f} s")

    raw = (run / "log.csv").read_bytes()
    assert raw.endswith(b"\n")
    df = pd.read_csv(run / "log.csv")
    s = summary(run)
    assert s["interrupted"] is True and s["stop_reason"] == "stopped"
    assert len(df) == s["rows_written"] >= 800
    assert not df.iloc[-1].isna().any()  # the last row is whole
    assert df["seq"].tolist() == list(range(len(df)))
    assert list(pd.read_csv(run / "events.csv").columns)[:3] == ["time_s", "stamp_s", "node"]
    assert "ros__parameters" in (run / "params.yaml").read_text()


# --- issue 8, row 15: SIGKILL ------------------------------------------------------------


@pytest.mark.parametrize("sim_time", ["false", "true"], ids=["wall_time", "use_sim_time"])
def test_sigkill_loses_at_most_about_one_flush_interval(
    sim_time, start_node, ros_context, tmp_path
):
    # With use_sim_time and no /clock, ROS time stands still: the flush must not depend on it.
    run = tmp_path / "run"
    flush = 0.1
    proc = start_logger(start_node, run, f"flush_period:={flush}", f"use_sim_time:={sim_time}")
    f = Feeder(ros_context)
    f.wait_for(proc)
    f.run(range(1500))
    proc.signal(signal.SIGKILL)
    assert proc.wait(5) is not None
    last_published = f.last_i * 1e-3

    raw = (run / "log.csv").read_bytes()
    complete = raw[: raw.rfind(b"\n") + 1]
    assert len(raw) - len(complete) < 400  # at most the start of one row after the last newline
    df = pd.read_csv(io.StringIO(complete.decode()))
    assert df["seq"].tolist() == list(range(len(df)))
    missing_s = last_published - df["time_s"].iloc[-1]
    print(f"SIGKILL: {missing_s:.3f} s of rows missing, {len(raw) - len(complete)} bytes cut")
    # One flush interval, plus delivery and a VM pause of up to ~150 ms.
    assert missing_s <= flush + 0.3, f"{missing_s:.3f} s of rows lost"
    assert not (run / "summary.json").exists()  # a killed logger cannot claim a clean end


# --- issue 8, row 16: disk full ----------------------------------------------------------


def test_a_full_disk_is_reported_once_logging_stops_and_the_node_keeps_running(
    ros_context, tmp_path
):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor

    run = tmp_path / "run"
    limit = 64 * 1024
    # A file-size limit on the logger's process: writes past it fail with EFBIG (the logger
    # ignores SIGXFSZ itself), as they would with ENOSPC on a full disk.
    wrapper = (
        "import os, resource, sys; "
        f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit})); "
        "os.execv(sys.argv[1], sys.argv[1:])"
    )
    exe = str(executable("crane_control", "logger"))
    argv = [sys.executable, "-c", wrapper, exe, "--ros-args", "-p", f"output_dir:={run}"]
    argv += ["-p", "snapshot_timeout:=0.5", "-p", "diagnostics_period:=0.2"]
    proc = NodeProcess(argv, tmp_path / "logger.log")
    try:
        f = Feeder(ros_context)
        statuses: list = []
        f.node.create_subscription(
            DiagnosticArray,
            DIAGNOSTICS,
            lambda m: statuses.extend(s for s in m.status if s.name.startswith("crane_logger")),
            DIAGNOSTICS_QOS,
        )
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(f.node)

        def spin():
            ex.spin_once(timeout_sec=0)

        f.wait_for(proc)
        n = 2500
        f.run(range(n), every=spin)

        def all_accounted() -> bool:
            spin()
            for st in reversed(statuses):
                kv = {k.key: k.value for k in st.values}
                return int(kv["rows_written"]) + int(kv["rows_not_written"]) == n
            return False

        assert wait_until(all_accounted, 10, 0.005), proc.output()
        assert proc.alive(), proc.output()
        errors = [s for s in statuses if s.level == DiagnosticStatus.ERROR]
        assert errors and "too large" in errors[0].message
        out = proc.output()
        assert out.count("logging stopped") == 1, out
        assert "Traceback" not in out

        rc, _ = stop(proc)
        assert rc == 0, proc.output()
        raw = (run / "log.csv").read_bytes()
        assert len(raw) <= limit and raw.endswith(b"\n")
        df = pd.read_csv(run / "log.csv")
        s = summary(run)
        assert "too large" in s["disk_error"]
        assert len(df) == s["rows_written"] > 100
        assert s["rows_written"] + s["rows_not_written"] == n
        assert df["seq"].tolist() == list(range(len(df)))
    finally:
        proc.stop()


# --- parameters: snapshot and events -----------------------------------------------------


@pytest.mark.timeout(120)
def test_the_parameter_snapshot_reloads_and_a_live_change_lands_in_events(
    start_node, ros_context, tmp_path
):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    ctl = rclpy.create_node("crane_controller", context=ros_context)
    ctl.declare_parameter("apdsmc.k_p", 50.0)
    ctl.declare_parameter("law", "apdsmc")
    ctl.declare_parameter("apdsmc.sigma", [20.0, 20.0, 20.0])
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(ctl)

    def spin_until(pred, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not pred():
            ex.spin_once(timeout_sec=0.02)
        return pred()

    run = tmp_path / "run"
    proc = start_node(
        "crane_control",
        "logger",
        "-p",
        f"output_dir:={run}",
        "-p",
        "snapshot_nodes:=[crane_controller, crane_nobody]",
        "-p",
        # the wait for crane_nobody, which never comes: long enough for the discovery of
        # crane_controller on a loaded machine (seconds), not a figure
        "snapshot_timeout:=5.0",
    )
    assert spin_until(lambda: (run / "params.yaml").exists(), 40), proc.output()
    text = (run / "params.yaml").read_text()
    data = yaml.safe_load(text)
    p = data["/crane_controller"]["ros__parameters"]
    assert p["apdsmc.k_p"] == 50.0 and p["law"] == "apdsmc"
    assert p["apdsmc.sigma"] == [20.0, 20.0, 20.0]
    assert data["/crane_logger"]["ros__parameters"]["output_dir"] == str(run)
    assert "crane_nobody" in text

    # It is a params file ROS reads back (rcl's own parser, via --params-file).
    ctx2 = Context()
    rclpy.init(context=ctx2, args=["--ros-args", "--params-file", str(run / "params.yaml")])
    try:
        again = rclpy.create_node(
            "crane_controller",
            context=ctx2,
            automatically_declare_parameters_from_overrides=True,
        )
        assert again.get_parameter("apdsmc.k_p").value == 50.0
        assert list(again.get_parameter("apdsmc.sigma").value) == [20.0, 20.0, 20.0]
        assert again.get_parameter("law").value == "apdsmc"
        again.destroy_node()
    finally:
        ctx2.try_shutdown()

    assert spin_until(lambda: ctl.count_subscribers("/parameter_events") >= 1, 10)
    ctl.set_parameters([Parameter("apdsmc.k_p", value=42.0)])

    def change_logged() -> bool:
        return "apdsmc.k_p,changed" in (run / "events.csv").read_text()

    assert spin_until(change_logged, 10), (run / "events.csv").read_text() + proc.output()
    rc, _ = stop(proc)
    assert rc == 0
    ev = pd.read_csv(run / "events.csv", dtype=str, keep_default_na=False)
    row = ev[(ev["name"] == "apdsmc.k_p") & (ev["change"] == "changed")].iloc[0]
    assert (row["node"], row["old"], row["new"]) == ("/crane_controller", "50.0", "42.0")
    s = summary(run)
    assert s["params_snapshot"]["missing"] == ["crane_nobody"]
    assert s["parameter_changes"] >= 1
    ctl.destroy_node()


# --- finishing by itself -----------------------------------------------------------------


def test_duration_ends_the_run_by_itself_not_interrupted(start_node, ros_context, tmp_path):
    run = tmp_path / "run"
    proc = start_logger(start_node, run, "duration:=0.5")
    f = Feeder(ros_context)
    f.wait_for(proc)
    f.run(range(3000), stop=lambda: not proc.alive())
    assert proc.wait(5) == 0, proc.output()
    s = summary(run)
    assert s["interrupted"] is False and s["stop_reason"] == "duration"
    df = pd.read_csv(run / "log.csv")
    assert len(df) == 500 == s["rows_written"]
    assert df["time_s"].iloc[-1] == 0.499


# --- keeping up ----------------------------------------------------------------------------


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.slow
def test_keeps_up_with_1khz_and_rides_out_stalls_without_losing_a_record(
    start_node, ros_context, tmp_path
):
    run = tmp_path / "run"
    proc = start_logger(start_node, run)
    f = Feeder(ros_context)
    f.wait_for(proc)
    f.run(range(300))
    busy_s = cpu_s = 0.0
    for start in range(300, 4300, 1000):
        c0, t0 = _cpu_seconds(proc.pid), time.monotonic()
        f.run(range(start, start + 1000), burst=1)  # one step per millisecond, as the plant
        busy_s += time.monotonic() - t0
        cpu_s += _cpu_seconds(proc.pid) - c0
        # A 150 ms stall of the logger (as the VM does now and then): the deep queue of
        # LOGGING_QOS must carry it without losing a record.
        proc.signal(signal.SIGSTOP)
        time.sleep(0.15)
        proc.signal(signal.SIGCONT)
    assert wait_until(lambda: csv_rows(run / "log.csv") >= 4300, 10), proc.output()
    rc, _ = stop(proc)
    assert rc == 0
    s = summary(run)
    assert s["rows_written"] == 4300 and s["lost_records"] == 0
    assert s["plant_samples_without_record"] == 0
    # CPU is a benchmark figure (scripts/bench), not an assertion: printed for the record.
    load = cpu_s / busy_s
    print(f"logger CPU at {4000 / busy_s:.0f} steps/s: {100 * load:.1f} % of a core")
