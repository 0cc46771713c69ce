"""End to end: ``fake_testbed`` <-> ``driver`` (over UDP and over a pty) <-> a force publisher
in this test, and with ``apdsmc`` as the controller.

Real processes on a private ROS_DOMAIN_ID with localhost discovery (conftest.py); UDP on
127.0.0.1 only. Timing is asserted with tolerant bounds (these machines pause up to
~150 ms): the driver's watchdogs are set to 0.5 s here and the board's own to 2 s, so a
pause trips nothing by accident. The precise figures with the default 20 ms watchdog
come from ``scripts/measure_driver_failsafe``.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import math
import os
import socket
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

import pytest

from crane_control.tools.failsafe_rig import wait as wait_for
from crane_control.tools.lifecycle_client import LifecycleClient
from crane_control.tools.lifecycle_client import arm as lifecycle_arm

from helpers import NodeProcess, executable

pytestmark = [pytest.mark.node, pytest.mark.timeout(90)]

COUNTS_PER_RADIAN = 16384 / (2 * math.pi)
TEST_TIMEOUTS = ("-p", "command_timeout:=0.5", "-p", "device_timeout:=0.5")
AUTOSTART = ("-p", "autostart:=true")  # configured at start (inactive); activate arms
BOARD_TIMEOUTS = ("--link-timeout", "2.0", "--command-hold", "2.0")


# --- the emulated board -----------------------------------------------------------------


class Testbed:
    """``fake_testbed`` as a child process, with its control channel and its record."""

    __test__ = False

    def __init__(self, tmp: Path, args: tuple[str, ...], pty: bool = False) -> None:
        self.info_file = tmp / "testbed-info.json"
        self.record = tmp / "testbed-record.csv"
        self.pty_link = tmp / "ttyCRANE"
        argv = [
            str(executable("crane_sim", "fake_testbed")),
            "--info-file",
            str(self.info_file),
            "--record",
            str(self.record),
            *BOARD_TIMEOUTS,
            *args,
        ]
        if pty:
            argv += ["--pty-link", str(self.pty_link)]
        self.proc = NodeProcess(argv, tmp / "fake_testbed.log")
        deadline = time.monotonic() + 15.0
        while not self.info_file.exists():
            if not self.proc.alive() or time.monotonic() > deadline:
                pytest.fail(f"fake_testbed did not start:\n{self.proc.output()}")
            time.sleep(0.02)
        self.info = json.loads(self.info_file.read_text())
        self._offset, self._header, self._rows = 0, None, []
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)

    def control(self, text: str) -> dict:
        for _ in range(10):  # the board may be stalled for a moment; UDP may be lost
            self.sock.sendto(text.encode(), ("127.0.0.1", self.info["control_port"]))
            try:
                reply = json.loads(self.sock.recv(65536))
            except TimeoutError:
                continue
            assert reply["ok"], reply
            return reply
        pytest.fail(f"fake_testbed does not answer {text!r}:\n{self.proc.output()}")

    def status(self) -> dict:
        return self.control("status")

    def rows(self) -> list[dict[str, float]]:
        """Every complete row of the record so far (read on from where the last call
        stopped: a rig that runs for minutes has a long record)."""
        try:
            with open(self.record, "rb") as f:
                f.seek(self._offset)
                data = f.read()
        except FileNotFoundError:
            return self._rows
        end = data.rfind(b"\n") + 1
        self._offset += end
        for line in data[:end].decode().splitlines():
            values = line.split(",")
            if self._header is None:
                self._header = values
            elif len(values) == len(self._header):
                self._rows.append(dict(zip(self._header, map(float, values), strict=True)))
        return self._rows

    def first_zero_after(self, t: float, timeout: float = 3.0) -> dict[str, float]:
        """The first period at or after host time ``t`` in which the board applied 0 N
        (waits for the record, which is flushed every 50 ms)."""
        deadline = time.monotonic() + timeout
        while True:
            for row in self.rows():
                if row["t_mono_s"] >= t and row["force_applied_n"] == 0.0:
                    return row
            if time.monotonic() > deadline:
                pytest.fail(f"the record shows no 0 N after t={t:.3f}")
            time.sleep(0.05)

    def stop(self) -> None:
        self.sock.close()
        self.proc.stop()


# --- the test's own node: a force publisher, a joint_states and /diagnostics listener -------


class Harness:
    """An rclpy node spun in a background thread, so the force publisher never stalls
    while the test talks to the board or waits."""

    def __init__(self, context, listen: bool = True) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import Trigger

        from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS
        from crane_msgs_py.runtime.executor import BackgroundSpin
        from crane_msgs_py.topics import DIAGNOSTICS, FORCE_COMMAND, JOINT_STATES

        self._Float64, self._Trigger = Float64, Trigger
        self.node = rclpy.create_node("driver_test_harness", context=context)
        self.samples: deque = deque(maxlen=20000)
        self.n_samples = 0
        self.diag: dict[str, str] = {}
        self.statuses: dict[str, dict[str, str]] = {}  # every node's, by status name
        self.diag_level = -1
        self.n_diag = 0
        self.diag_history: deque = deque(maxlen=1000)  # (level, message, values)
        self.force: float | None = None  # published every 5 ms while not None
        self._pub = self.node.create_publisher(Float64, FORCE_COMMAND, CONTROL_QOS)
        if listen:  # 1 kHz of joint_states costs this process ~15 % of a core
            self.node.create_subscription(JointState, JOINT_STATES, self._on_js, CONTROL_QOS)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, DIAGNOSTICS_QOS)
        self.node.create_timer(0.005, self._tick)
        self.clients = {
            n: self.node.create_client(Trigger, f"/crane_driver/{n}")
            for n in ("arm", "disarm", "reset", "emergency_stop")
        }
        self.params = AsyncParameterClient(self.node, "crane_driver")
        self.lc = LifecycleClient(self.node)
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self._spin = BackgroundSpin(self.executor)

    def _tick(self) -> None:
        if self.force is not None:
            self.publish(self.force)

    def publish(self, value: float) -> None:
        self._pub.publish(self._Float64(data=value))

    def _on_js(self, msg) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.samples.append((t, *msg.position, *msg.velocity, msg.effort[0], list(msg.name)))
        self.n_samples += 1

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            self.statuses[st.name] = {kv.key: kv.value for kv in st.values}
            if st.name.startswith("crane_driver"):
                self.diag = {kv.key: kv.value for kv in st.values}
                self.diag_level = ord(st.level) if isinstance(st.level, bytes) else st.level
                self.diag_history.append((self.diag_level, st.message, self.diag))
                self.n_diag += 1

    def call(self, name: str, timeout: float = 10.0) -> tuple[bool, str]:
        client = self.clients[name]
        if not client.wait_for_service(timeout_sec=timeout):
            pytest.fail(f"service /crane_driver/{name} not available")
        fut = client.call_async(self._Trigger.Request())
        if not wait_for(fut.done, timeout):
            pytest.fail(f"/crane_driver/{name} did not answer")
        r = fut.result()
        return r.success, r.message

    def arm(self) -> tuple[bool, str]:
        """Arm through the life cycle: activate if inactive, ~/arm if already active."""
        return lifecycle_arm(self.lc, self.call)

    def set_param(self, name: str, value) -> tuple[bool, str]:
        from rclpy.parameter import Parameter

        assert self.params.wait_for_services(timeout_sec=10.0)
        fut = self.params.set_parameters([Parameter(name, value=value)])
        assert wait_for(fut.done, 10.0)
        r = fut.result().results[0]
        return r.successful, r.reason

    def fresh_diag(self, timeout: float = 5.0) -> dict[str, str]:
        """The next /diagnostics record (they come at ~1 Hz)."""
        n = self.n_diag
        assert wait_for(lambda: self.n_diag > n, timeout), "no /diagnostics from the driver"
        return self.diag

    def close(self) -> None:
        if not self._spin.stop():  # never tear down under a spinning executor
            raise RuntimeError("the harness's spin thread did not stop; left as it is")
        self.executor.shutdown()
        self.node.destroy_node()


class Rig:
    __test__ = False

    def __init__(self, testbed: Testbed, driver: NodeProcess, harness: Harness) -> None:
        self.tb, self.driver, self.h = testbed, driver, harness

    def wait_samples(self, n: int = 200, timeout: float = 20.0) -> None:
        start = self.h.n_samples
        if not wait_for(lambda: self.h.n_samples >= start + n, timeout):
            pytest.fail(
                f"no joint_states from the driver (got {self.h.n_samples - start}):\n"
                f"{self.driver.output()}"
            )

    def applied(self) -> float:
        return self.tb.status()["applied_force"]

    def wait_applied(self, value: float, timeout: float = 5.0, tol: float = 1e-3) -> float:
        """Wait until the board applies ``value``; returns when it did [monotonic s]."""
        ok = wait_for(lambda: abs(self.applied() - value) <= tol, timeout, 0.02)
        assert ok, (
            f"board applies {self.applied()} N, expected {value} N\n{self.tb.status()}\n"
            f"{self.driver.output()}"
        )
        return time.monotonic()

    def arm_and_drive(self, force: float) -> None:
        self.h.force = force
        self.wait_samples(50)
        # the driver arms only after a force_command of the last 500 ms: under load its
        # reader can match our writer after our reader matched its samples
        matched = wait_for(lambda: self.h._pub.get_subscription_count() >= 1, 20.0)
        assert matched, f"the driver never subscribed to force_command:\n{self.driver.output()}"
        time.sleep(0.1)
        ok, msg = self.h.arm()
        assert ok, f"{msg}\n{self.driver.output()}"
        self.wait_applied(force)

    def wait_fault(self, name: str, timeout: float = 5.0) -> dict[str, str]:
        def has_it():
            return name in self.h.diag.get("faults", "")

        assert wait_for(has_it, timeout), f"{name} not reported: {self.h.diag}"
        return self.h.diag


def build_rig(
    tmp: Path,
    made: list,
    start_driver,
    context,
    board: tuple[str, ...] = (),
    driver: tuple[str, ...] = (),
    pty: bool = False,
    samples: bool = True,
    timeouts: tuple[str, ...] = TEST_TIMEOUTS,
) -> Rig:
    """Board emulator, driver (configured, inactive) and the test's harness, linked over UDP
    or a pty. ``start_driver(*ros_args)`` starts the driver executable (a test's
    ``start_node``, or a process of a fixture that outlives one test); the testbed and the
    harness are appended to ``made``, for :func:`close_rig`."""
    tb = Testbed(tmp, board, pty)
    made.append(tb)
    if pty:
        link = ("-p", "transport:=serial", "-p", f"serial_port:={tb.pty_link}")
    else:
        link = ("-p", "transport:=udp", "-p", f"udp_port:={tb.info['udp_port']}")
    drv = start_driver(*link, *AUTOSTART, *timeouts, *driver)
    h = Harness(context, listen=samples)
    made.append(h)
    r = Rig(tb, drv, h)
    if samples:
        r.wait_samples()
    return r


def close_rig(made: list) -> None:
    """Close what :func:`build_rig` made (and what else is in ``made``), newest first."""
    for m in reversed(made):
        (m.close if isinstance(m, Harness) else m.stop)()


@pytest.fixture
def rig(tmp_path, start_node, ros_context):
    made: list = []

    def make(*board: str, **kw) -> Rig:
        def start_driver(*args: str) -> NodeProcess:
            return start_node("crane_control", "driver", *args)

        return build_rig(tmp_path, made, start_driver, ros_context, board, **kw)

    yield make
    close_rig(made)


# --- the contract -----------------------------------------------------------------------------


def test_joint_states_carry_the_boards_counts_in_si_with_the_board_clocks_spacing(rig):
    r = rig(
        "--hold", "--x0", "0.3", "--theta0", "0.05",
        "--trolley-zero-counts", "123456", "--trolley-sign", "-1",
        "--swing-zero-counts", "-777", "--swing-sign", "-1", "--counts-per-metre", "40000",
        driver=(
            "-p", "trolley_zero_counts:=123456", "-p", "trolley_sign:=-1",
            "-p", "swing_zero_counts:=-777", "-p", "swing_sign:=-1",
            "-p", "counts_per_metre:=40000.0",
        ),
    )  # fmt: skip
    r.wait_samples(500)
    samples = list(r.h.samples)[-400:]
    for _t, x, th, xd, thd, f, names in samples:
        assert names == ["trolley", "payload_swing"]
        assert x == pytest.approx(0.3, abs=1 / 40000)
        assert th == pytest.approx(0.05, abs=1 / COUNTS_PER_RADIAN)
        assert xd == 0.0 and thd == 0.0 and f == 0.0
    stamps = [s[0] for s in samples]
    steps = sorted(b - a for a, b in itertools.pairwise(stamps))
    assert all(d > 0 for d in steps)  # strictly increasing
    assert steps[len(steps) // 2] == pytest.approx(1e-3, abs=5e-6)  # the board's 1 kHz
    assert abs(stamps[-1] - time.time()) < 5.0  # on the host clock


def test_a_positive_force_moves_the_trolley_to_plus_x_whatever_the_wiring(rig):
    # The board counts backwards and its motor is wired the other way round; the
    # driver is told so, and the controller's sign convention holds.
    wiring = ("--trolley-sign", "-1", "--force-sign", "-1", "--trolley-zero-counts", "5000")
    r = rig(
        *wiring,
        driver=(
            "-p",
            "trolley_sign:=-1",
            "-p",
            "force_sign:=-1",
            "-p",
            "trolley_zero_counts:=5000",
        ),
    )
    r.arm_and_drive(12.0)
    time.sleep(0.4)
    moving = list(r.h.samples)[-100:]
    assert all(s[5] == pytest.approx(12.0) for s in moving)  # effort = applied F, SI sign
    assert min(s[3] for s in moving) > 0.05  # the estimated velocity is positive
    assert r.h.call("disarm")[0]
    assert wait_for(lambda: abs(r.tb.status()["x_dot"]) < 1e-4, 5.0)
    time.sleep(0.2)  # the last samples arrive
    st = r.tb.status()
    assert st["x"] > 0.05
    assert r.h.samples[-1][1] == pytest.approx(st["x"], abs=1e-4)  # 10 counts; still creeping


def test_a_disarmed_driver_never_sends_a_nonzero_command(rig):
    r = rig()
    r.h.force = 20.0
    for bad in (math.nan, math.inf, -30.0):
        time.sleep(0.3)
        r.h.publish(bad)
    time.sleep(1.0)
    st = r.tb.status()
    assert st["commands"] > 300  # the driver kept sending, at the board's rate
    assert st["max_abs_command"] == 0.0
    assert st["nonzero_commands_disarmed"] == 0
    assert not st["armed"] and st["arms"] == 0
    assert all(row["force_applied_n"] == 0.0 for row in r.tb.rows())
    diag = r.h.fresh_diag()
    assert diag["mode"] == "disarmed" and diag["faults"] == "none"
    assert int(diag["nonfinite_commands"]) >= 2


def test_arm_is_refused_without_a_controller_and_then_follows_the_command(rig):
    r = rig()
    ok, msg = r.h.call("arm")  # inactive: ~/arm is the active state's
    assert not ok and "activate" in msg
    ok, msg = r.h.arm()  # activate arms, refused without a controller: stays inactive
    assert not ok and r.h.lc.get_state() == "inactive"
    assert wait_for(lambda: "start the controller before arming" in r.driver.output(), 5.0)
    assert r.tb.status()["max_abs_command"] == 0.0
    r.arm_and_drive(3.0)
    assert r.h.fresh_diag()["mode"] == "armed"
    ok, _ = r.h.call("disarm")
    assert ok
    r.wait_applied(0.0)
    assert not r.tb.status()["armed"]


# --- command gaps, frames, limits, parameters -------------------------------------------------


def test_a_command_gap_gives_zero_force_stays_armed_and_drives_again_when_commands_resume(rig):
    # a 0.5 s gap against a 50 ms command_timeout and a 3 s grace: margins a pause of this
    # machine does not cross (an extra short gap from a pause is counted, nothing more)
    r = rig(timeouts=("-p", "command_timeout:=0.05", "-p", "command_grace:=3.0",
                      "-p", "device_timeout:=0.5"))  # fmt: skip
    r.arm_and_drive(3.0)
    t_gap = time.monotonic()
    r.h.force = None
    r.tb.first_zero_after(t_gap, timeout=5.0)  # 0 N on the board during the gap
    time.sleep(0.5)
    assert r.tb.status()["armed"]
    r.h.force = 3.0
    r.wait_applied(3.0)  # applied again, without a reset or an arm
    diag = r.h.fresh_diag()
    why = f"{list(r.h.diag_history)[-3:]}\n{r.driver.output()}"
    assert diag["faults"] == "none" and diag["mode"] == "armed", why
    assert int(diag["command_gaps"]) >= 1 and int(diag["watchdog_trips"]) == 0, why
    assert any(level == 1 and "0 N" in message for level, message, _ in r.h.diag_history), (
        why
    )  # WARN while (or after) the gap
    log = r.driver.output()
    assert "command gap: no force_command" in log and "force_command again after" in log


def test_corrupted_and_dropped_frames_are_counted_and_never_become_a_state(rig):
    r = rig("--hold", "--x0", "0.25", "--theta0", "0.03")
    n0 = r.h.n_samples
    r.tb.control("drop 30")
    r.tb.control("corrupt 200")
    r.tb.control("garbage 50")  # one junk datagram
    assert wait_for(lambda: r.tb.status()["frames"]["corrupt"] >= 200, 5.0)
    assert wait_for(lambda: int(r.h.diag.get("bad_checksums", 0)) >= 200, 5.0), r.h.diag
    diag = r.h.fresh_diag()
    assert int(diag["bad_checksums"]) == 200  # one datagram, one frame, one count
    assert int(diag["bad_headers"]) == 1
    assert int(diag["dropped_frames"]) >= 230  # the dropped and the corrupt ones
    assert diag["faults"] == "none"
    got = list(r.h.samples)[-(r.h.n_samples - n0) :]
    assert len(got) > 200
    assert all(abs(s[1] - 0.25) <= 1e-5 and abs(s[2] - 0.03) <= 1 / COUNTS_PER_RADIAN for s in got)


def test_travel_limit_blocks_outward_force_and_passes_inward_force(rig):
    r = rig("--hold", "--x0", "1.07", driver=("-p", "travel_max:=1.05"))
    r.arm_and_drive(-4.0)  # inward: passes
    r.h.force = 4.0  # outward: blocked
    r.wait_applied(0.0)
    time.sleep(0.2)
    assert r.applied() == 0.0 and r.tb.status()["armed"]
    assert int(r.h.fresh_diag()["travel_blocked_outputs"]) > 0


def test_parameters_are_validated_and_applied_live(rig):
    r = rig()
    ok, reason = r.h.set_param("travel_min", 2.0)
    assert not ok and "travel_min must be < travel_max" in reason
    ok, reason = r.h.set_param("transport", "serial")
    assert not ok
    r.arm_and_drive(10.0)
    ok, reason = r.h.set_param("counts_per_metre", 5000.0)
    assert not ok and "disarm before changing calibration" in reason
    ok, reason = r.h.set_param("max_force", 2.5)
    assert ok, reason
    r.wait_applied(2.5)


def _fifo_threads(pid: int) -> list[tuple[int, int]]:
    """(policy, rt_priority) of each SCHED_FIFO thread of process ``pid`` (/proc stat)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # the thread ended meanwhile
        rt_priority, policy = int(fields[37]), int(fields[38])  # stat fields 40 and 41
        if policy == os.SCHED_FIFO:
            out.append((policy, rt_priority))
    return out


def test_the_driver_runs_at_realtime_priority_and_says_so(rig):
    r = rig()
    ok, _ = r.h.set_param("realtime_priority", 10)
    assert not ok  # read-only: chosen at start
    sched = r.h.fresh_diag()["scheduling"]
    fifo = _fifo_threads(r.driver.pid)
    n_threads = len(list(Path(f"/proc/{r.driver.pid}/task").iterdir()))
    if sched.startswith("SCHED_FIFO priority 50"):
        # every thread: the device thread, the executor and the middleware's receivers
        assert fifo == [(os.SCHED_FIFO, 50)] * n_threads
    else:  # no CAP_SYS_NICE: it says why, warns, and runs normally
        assert "SCHED_FIFO 50 refused" in sched, sched
        assert "refused" in r.driver.output()
        assert fifo == []


def test_the_emulated_board_runs_its_loop_at_the_priority_asked_for(tmp_path):
    bad = subprocess.run(
        [str(executable("crane_sim", "fake_testbed")), "--realtime-priority", "200"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert bad.returncode == 2 and "realtime priority must be 0 (off) .. 99" in bad.stderr
    tb = Testbed(tmp_path, ("--realtime-priority", "20"))
    try:
        how = tb.info["scheduling"]
        if how == "SCHED_FIFO priority 20":
            assert _fifo_threads(tb.proc.pid) == [(os.SCHED_FIFO, 20)]
        else:
            assert "SCHED_FIFO 20 refused" in how, how
    finally:
        tb.stop()


def test_shutdown_sends_zero_and_disarm_before_the_board_watchdog_would(rig):
    r = rig()
    r.arm_and_drive(3.0)
    r.driver.signal(2)  # SIGINT
    r.wait_applied(0.0, timeout=10.0)
    st = r.tb.status()
    # zeroed and disarmed by the driver itself, not by the board's own link watchdog
    assert not st["armed"] and not st["host_timeout"] and st["disarms"] >= 1
    assert r.driver.wait(10.0) == 0


def test_serial_transport_over_a_pty_resyncs_and_drives(rig):
    r = rig("--no-udp", pty=True)
    r.wait_samples(300)
    r.tb.control("garbage 700")
    r.tb.control("corrupt 100")
    assert wait_for(lambda: int(r.h.diag.get("bad_checksums", 0)) >= 100, 5.0), r.h.diag
    diag = r.h.fresh_diag()
    assert int(diag["bad_checksums"]) >= 100  # plus any false sync inside the corruption
    assert int(diag["garbage_bytes"]) >= 700
    assert diag["faults"] == "none"
    assert (
        500 < float(diag["loop_rate_hz"]) < 1500
    )  # ~1 kHz (a stall shifts counts between reports)
    assert r.tb.status()["pty_rx"]["frames_ok"] > 500  # the driver's frames, over the pty
    r.arm_and_drive(3.0)
    r.h.force = None
    r.wait_applied(0.0, timeout=10.0)
    r.wait_fault("command_timeout")


def test_a_missing_serial_port_stops_the_driver_with_a_clear_message(start_node, tmp_path):
    p = start_node(
        "crane_control", "driver", *AUTOSTART, "-p", f"serial_port:={tmp_path / 'no-such-tty'}"
    )
    assert p.wait(30.0) == 2
    assert "cannot open serial port" in p.output()


# --- the closed loop with the real controller -------------------------------------------------


def _apdsmc_unavailable() -> str:
    exe = executable("crane_control", "apdsmc")
    if not exe.exists():
        return f"{exe} is not installed yet"
    if importlib.util.find_spec("crane_control.controller_node") is None:
        return "crane_control.controller_node (the apdsmc executable's module) is not written yet"
    return ""


def _arm_once_commands_flow(r: Rig, ctl: NodeProcess) -> None:
    """The controller answers every sample; arm once its commands flow."""
    assert wait_for(lambda: r.tb.status()["commands"] > 500, 30.0), r.driver.output()
    deadline = time.monotonic() + 20.0
    while True:
        ok, msg = r.h.arm()
        if ok or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert ok, f"{msg}\n{ctl.output()}"
    # accepted is "ARM sent": the board arms when the frame arrives (the driver resends it
    # until the board confirms, and faults after ARM_CONFIRM_TIMEOUT)
    assert wait_for(lambda: r.tb.status()["armed"], 5.0), r.driver.output()


@pytest.mark.slow
@pytest.mark.timeout(180)
@pytest.mark.skipif(bool(_apdsmc_unavailable()), reason=_apdsmc_unavailable() or "available")
def test_apdsmc_through_driver_and_emulator_brings_the_trolley_to_0_6_m(rig, start_node):
    # Watchdogs at 0.5 s (as in every test here): a stall of this loaded machine must not
    # end the run (0.2 s tripped once, at a 201 ms command gap). And the controller
    # integrates sample gaps up to 0.2 s (its default skips gaps over 20 ms): a stall then
    # no longer drops a piece of the integral of theta, whose loss moves the final position
    # (x settles at p_d + gamma * integral of theta). The driver's stamps come from the
    # board's clock, so the gap's dt is exact. Measured here: 0.597-0.632 m with the
    # default max_gap, 0.608-0.619 m with 0.2-0.5 s, on a loaded 2-core machine. This test
    # does not listen to joint_states itself, to leave the CPU to the loop.
    r = rig(samples=False)
    ctl = start_node("crane_control", "apdsmc", "-p", "max_gap:=0.2")
    _arm_once_commands_flow(r, ctl)

    def arrived() -> bool:
        st = r.tb.status()
        return not st["armed"] or (abs(st["x"] - 0.6) <= 0.02 and abs(st["theta"]) < 0.017)

    # however slow the machine: wait for the arrival (or a disarm), then check
    wait_for(arrived, 90.0)
    st = r.tb.status()
    why = f"{r.h.statuses}\n{r.driver.output()}\n{ctl.output()}"
    assert st["armed"], why
    assert st["x"] == pytest.approx(0.6, abs=0.02), why
    assert abs(st["theta"]) < math.radians(1.0)


# --- live tuning: new nodes joining must not stall the armed loop ------------------------------

JOINER = """
import json, sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

rclpy.init()
node = rclpy.create_node("live_tuning_joiner_" + sys.argv[1])
heard = []
node.create_subscription(DiagnosticArray, "/diagnostics", heard.append, 10)
ex = SingleThreadedExecutor()
ex.add_node(node)
end = time.monotonic() + 1.5
nodes = []
while time.monotonic() < end:  # listen, and list the graph as ros2 node/topic list do
    ex.spin_once(timeout_sec=0.05)
    nodes = node.get_node_names_and_namespaces()
    node.get_topic_names_and_types()
client = AsyncParameterClient(node, "/crane_controller")
ok = False
if client.wait_for_services(timeout_sec=10.0):
    fut = client.set_parameters([Parameter("apdsmc.k_p", value=50.0)])
    ex.spin_until_future_complete(fut, timeout_sec=10.0)
    ok = fut.done() and fut.result().results[0].successful
print(json.dumps({"set": ok, "nodes": len(nodes)}))
node.destroy_node()
rclpy.shutdown()
"""

JOINS = 4
JOIN_SPACING_S = 1.0
"""Between two joiners' starts [s]: longer than the stall (333 ms), so that no two joins
share one."""


@pytest.mark.timeout(240)
@pytest.mark.skipif(bool(_apdsmc_unavailable()), reason=_apdsmc_unavailable() or "available")
def test_nodes_joining_and_live_tuning_do_not_stall_the_armed_driver(rig, start_node, tmp_path):
    # A new participant (a /diagnostics listener, `ros2 param set`) could freeze the driver
    # for 333 ms: Fast DDS's shared-memory port health check under the participant's send
    # lock, with rclpy's publish waiting on that lock while holding the GIL, so the device
    # thread stopped too (docs/driver.md). The board's link watchdog here is 0.25 s: longer
    # than a pause of this VM (up to ~150 ms), shorter than that freeze, which it trips
    # (device_disarmed). The driver runs its default command_timeout (20 ms) and a
    # command_grace of 1 s: the middleware may still hold the controller's commands back
    # for 333 ms, which is a command gap (0 N, counted), not a latched fault. Its device_timeout
    # stays at 0.5 s (frames come over the pty, not the middleware; a pause of this VM
    # would trip 50 ms). One busy process loads the machine meanwhile, and every joiner is
    # a fresh process: a new participant.
    r = rig(
        "--no-udp",
        "--link-timeout",
        "0.25",
        # a board is hardware of its own, which the host's load never starves: its
        # emulator runs above the driver (it tripped its 0.25 s watchdog, starved, while
        # both of the suite's workers and the busy process ran)
        "--realtime-priority",
        "60",
        pty=True,
        # a 1 s grace: the stall (333 ms) stretched by a loaded machine (525 ms seen with
        # the suite's other worker busy too) is still a gap; a latched fault means more
        timeouts=("-p", "device_timeout:=0.5", "-p", "command_grace:=1.0"),
        samples=False,
    )
    ctl = start_node("crane_control", "apdsmc", "-p", "stale_timeout:=0.8", "-p", "max_gap:=0.5")
    burner = NodeProcess([sys.executable, "-c", "while True: pass"], tmp_path / "burner.log")
    joiners: list[subprocess.Popen] = []
    try:
        _arm_once_commands_flow(r, ctl)
        # side by side, each started JOIN_SPACING_S after the last: every join is a moment
        # of its own for the stall, and the joiners' start-ups (seconds each) overlap
        for i in range(JOINS):
            if i:
                time.sleep(JOIN_SPACING_S)
            joiners.append(
                subprocess.Popen(
                    [sys.executable, "-c", JOINER, str(i)],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                )
            )
        for j in joiners:
            out, err = j.communicate(timeout=60)
            assert j.returncode == 0, err[-2000:]
            assert json.loads(out.strip().splitlines()[-1])["set"], out
        time.sleep(0.5)
        diag = r.h.fresh_diag()
    finally:
        for j in joiners:
            if j.poll() is None:
                j.kill()
                j.communicate()
        burner.stop()
    why = f"{diag}\n{r.driver.output()}\n{ctl.output()}"
    gaps = [(d["command_gaps"], d["command_gap_max_ms"]) for _, _, d in r.h.diag_history]
    print(f"command gaps (total, longest in the report [ms]) per report: {gaps}")
    assert diag["faults"] == "none" and diag["mode"] == "armed", why
    assert diag.get("publish_dropped", "0") == "0" == diag.get("publish_errors", "0"), why
    assert r.tb.status()["armed"], why
    assert "stale input" not in ctl.output(), why


# --- the parameters on the live node (in-process, on a private pty) ---------------------------


def _driver_on_a_pty(ros_context, **values):
    """A DriverNode built in this process on a fresh pty of its own; (node, pty fds)."""
    from rclpy.parameter import Parameter

    from crane_control.driver_node import DriverNode

    master, slave = os.openpty()
    overrides = {"serial_port": os.ttyname(slave), "realtime_priority": 0, **values}
    try:
        node = DriverNode(
            context=ros_context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
    except BaseException:
        os.close(master)
        os.close(slave)
        raise
    return node, (master, slave)


def _stop_driver(node, fds) -> None:
    try:
        node.on_shutdown()
        node.destroy_node()
    finally:
        for fd in fds:
            os.close(fd)


def test_every_declared_driver_parameter_is_the_schemas_with_its_descriptor(ros_context):
    from crane_control.driver_config import SCHEMA
    from crane_msgs_py.runtime.paramnames import RCLPY_PARAMETERS
    from crane_msgs_py.runtime.params import declared, descriptor, ros_value, value_of

    node, fds = _driver_on_a_pty(ros_context)
    try:
        assert declared(node) - RCLPY_PARAMETERS == {p.name for p in SCHEMA}
        for p in SCHEMA:
            assert node.describe_parameter(p.name) == descriptor(p), p.name
            if p.name not in ("serial_port", "realtime_priority"):  # given above
                assert value_of(node.get_parameter(p.name)) == ros_value(p), p.name
        sign = node.describe_parameter("trolley_sign").integer_range[0]
        assert (sign.from_value, sign.to_value, sign.step) == (-1, 1, 2)  # rqt: -1 or +1
        assert node.describe_parameter("transport").read_only
        assert not node.describe_parameter("command_grace").read_only
    finally:
        _stop_driver(node, fds)


@pytest.mark.parametrize(
    "values, reason",
    [
        ({"trolley_sign": 0}, "parameter 'trolley_sign': trolley_sign must be -1 or 1, got 0"),
        ({"command_grace": -0.5}, "command_grace must be >= 0 and <= 10 s, got -0.5"),
        ({"serial_port": ""}, "serial_port must not be empty"),
        ({"travel_min": 1.0, "travel_max": 0.5}, "travel_min must be < travel_max"),
    ],
)
def test_a_bad_start_value_stops_the_driver_with_the_schemas_reason(ros_context, values, reason):
    from crane_msgs_py.runtime.executor import StartupError

    with pytest.raises(StartupError) as e:
        _stop_driver(*_driver_on_a_pty(ros_context, **values))
    assert reason in str(e.value)
