"""Issue 8 (reliability): the rows of the fault table that no component test checks.

Each test is named after its row and the claim. The rows checked by the component tests
(test_controller_node.py, test_loop.py, test_sim_node.py, test_plant.py, test_laws.py,
test_logger_node.py, test_csvlog.py, test_driver_node.py) are not repeated here;
``docs/safety.md`` maps every row to its test ids.

The node tests run the installed executables as processes (private ROS_DOMAIN_ID,
localhost discovery: conftest.py) and watch them from an rclpy node spun in a background
thread of this process, so the watcher keeps receiving and acknowledging while the test
waits. Bounds are in plant time (sample stamps) where the claim is about the plant, and
wall-clock bounds have room for the ~150 ms pauses of a loaded 2-core VM.
"""

from __future__ import annotations

import json
import math
import resource
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from crane_control.laws import APDSMCLaw
from crane_control.loop import ControlLoop
from crane_control.simulate import lockstep_stamp_ns, simulate
from crane_control.tools.lifecycle_client import LifecycleClient
from crane_control.tools.lifecycle_client import arm as lifecycle_arm
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_sim.model import CraneParams, PlantState

from helpers import ROOT, NodeProcess, executable

START_TIMEOUT = 30.0  # [s] node processes starting on a loaded machine
SIM_COMMAND_TIMEOUT = 0.05  # [s] crane_sim's default command_timeout (docs/sim.md)
SIM_DT = 1e-3  # [s] crane_sim's default step (rate 1000 Hz): one sample per plant step
SIGNALS = pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"]
)


# --- the watcher: an rclpy node in this process, spun in a background thread ----------------


class Watcher:
    """Records what the nodes publish and plays the missing parts (a plant, a controller).

    Callbacks run in the spin thread and only append to lists; the test thread reads them.
    """

    def __init__(self, ctx, name: str = "reliability_watcher") -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray

        from crane_msgs_py.controller_state import RecordDecoder
        from crane_msgs_py.convert import JointStateWriter
        from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS, LOGGING_QOS
        from crane_msgs_py.runtime.executor import BackgroundSpin, make_executor
        from crane_msgs_py.topics import (
            CONTROLLER_STATE,
            DIAGNOSTICS,
            FORCE_COMMAND,
            JOINT_STATES,
        )

        self._Float64 = Float64
        self.node = rclpy.create_node(name, context=ctx)
        # (stamp [s], effort [N], x [m]) of every joint_states sample
        self.states: list[tuple[float, float, float]] = []
        self.forces: list[float] = []  # every force_command [N]
        self.records: list[tuple[float, float]] = []  # (stamp_s, seq) of controller_state
        # (monotonic receive time [s], level, message, key -> value) per status name
        self.diags: list[tuple[float, str, int, str, dict[str, str]]] = []
        self._decoder = RecordDecoder()
        # deep queues (the logger's depth): a stall of this process loses nothing
        self.node.create_subscription(JointState, JOINT_STATES, self._on_state, LOGGING_QOS)
        self.node.create_subscription(
            Float64, FORCE_COMMAND, lambda m: self.forces.append(m.data), LOGGING_QOS
        )
        self.node.create_subscription(
            Float64MultiArray, CONTROLLER_STATE, self._on_record, LOGGING_QOS, raw=True
        )
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, DIAGNOSTICS_QOS)
        self.force_pub = self.node.create_publisher(Float64, FORCE_COMMAND, CONTROL_QOS)
        self.state_pub = self.node.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        self._writer = JointStateWriter()
        # play a controller: publish ``force`` every 5 ms while it is not None
        self.force: float | None = None
        # play a plant: publish a sample at rest every 5 ms while ``plant`` is True
        self.plant = False
        self._k = 0
        self.node.create_timer(0.005, self._tick)
        self.ex = make_executor("events", context=ctx)
        self.ex.add_node(self.node)
        self._spin = BackgroundSpin(self.ex)

    def _on_state(self, m) -> None:
        st = m.header.stamp
        self.states.append((st.sec + st.nanosec * 1e-9, m.effort[0], m.position[0]))

    def _on_record(self, raw: bytes) -> None:
        labels, records = self._decoder.records(raw)  # the controller sends batches
        i, j = labels.index("stamp_s"), labels.index("seq")
        self.records.extend((values[i], values[j]) for values in records)

    def _on_diag(self, msg) -> None:
        now = time.monotonic()
        for st in msg.status:
            level = ord(st.level) if isinstance(st.level, bytes) else int(st.level)
            self.diags.append(
                (now, st.name, level, st.message, {v.key: v.value for v in st.values})
            )

    def _tick(self) -> None:
        if self.force is not None:
            self.force_pub.publish(self._Float64(data=float(self.force)))
        if self.plant:
            self.publish_sample(0.0)

    def publish_sample(self, x: float) -> None:
        """One joint_states sample at rest at ``x`` [m], stamped 1 ms after the last one."""
        self._k += 1
        self.state_pub.publish(self._writer.write(lockstep_stamp_ns(self._k, 1e-3), x, 0, 0, 0, 0))

    def statuses(self, prefix: str, since: float = -math.inf):
        """The /diagnostics statuses whose name starts with ``prefix``, received after
        ``since`` [monotonic s]: (time, level, message, values)."""
        return [
            (t, lv, msg, kv)
            for t, n, lv, msg, kv in list(self.diags)
            if n.startswith(prefix) and t > since
        ]

    def call_trigger(self, service: str, timeout: float = 10.0) -> tuple[bool, str]:
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        try:
            assert wait_for(client.service_is_ready, timeout), f"{service} is not available"
            fut = client.call_async(Trigger.Request())
            assert wait_for(fut.done, timeout), f"{service} did not answer"
            r = fut.result()
            return r.success, r.message
        finally:
            self.node.destroy_client(client)

    def set_parameter(self, node: str, name: str, value, timeout: float = 10.0):
        """Set one parameter through the node's ~/set_parameters service (what
        ``ros2 param set`` calls); returns its SetParametersResult."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, node)
        assert wait_for(client.services_are_ready, timeout), f"no parameter service on {node}"
        fut = client.set_parameters([Parameter(name, value=value)])
        assert wait_for(fut.done, timeout), f"{node} did not answer"
        return fut.result().results[0]

    def close(self) -> None:
        self.force = None
        self.plant = False
        if not self._spin.stop():  # never tear down under a spinning executor
            raise RuntimeError("the watcher's spin thread did not stop; left as it is")
        self.ex.shutdown()
        self.node.destroy_node()


@pytest.fixture
def watcher(ros_context, start_node):
    made: list[Watcher] = []

    def make() -> Watcher:
        w = Watcher(ros_context)
        made.append(w)
        return w

    yield make
    start_node.stop_all()  # nothing sends to the watcher's subscriptions as they go
    for w in made:
        w.close()


def wait_for(predicate: Callable[[], object], timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


def up(proc: NodeProcess, predicate: Callable[[], object], what: str) -> None:
    """Wait for a node to come up (``predicate``), failing with its output if it does not."""
    ok = wait_for(lambda: predicate() or not proc.alive(), START_TIMEOUT)
    assert ok and proc.alive() and predicate(), f"{what}:\n{proc.output()[-3000:]}"


def timed_stop(proc: NodeProcess, sig: int, timeout: float = 10.0) -> tuple[int | None, float]:
    """Send ``sig`` to the node and wait for its exit; returns (status, seconds it took).

    A thread blocked in wait() notes the exit the moment it happens, so the figure does
    not depend on how often this (possibly loaded) test process polls."""
    done: list[float] = []

    def waiter() -> None:
        try:
            proc.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return
        done.append(time.monotonic())

    th = threading.Thread(target=waiter, daemon=True)
    th.start()
    t0 = time.monotonic()
    proc.signal(sig)
    th.join(timeout + 1.0)
    if not done:
        return None, math.inf
    return proc.wait(1.0), done[0] - t0


def settled(items: list, quiet: float = 0.3, timeout: float = 5.0) -> None:
    """Wait until nothing has been added to ``items`` for ``quiet`` seconds (what was in
    flight when a node stopped has arrived; this process may lag behind a moment)."""
    deadline = time.monotonic() + timeout
    n, since = len(items), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.02)
        if len(items) != n:
            n, since = len(items), time.monotonic()
        elif time.monotonic() - since >= quiet:
            return


def sim_samples_after(w: Watcher, t: float) -> list[tuple[float, float, float]]:
    return [s for s in list(w.states) if s[0] > t]


# --- row 5: stale input is reported within ~10 ms, not seconds later ---------------------------


@pytest.mark.system
@pytest.mark.timeout(60)
def test_row05_when_the_plant_stops_the_controller_reports_stale_input_about_stale_timeout_later(
    start_node, watcher
):
    # test_controller_node checks that stale input is never reported before stale_timeout
    # and that the gap is not integrated; this checks that the report is prompt: with the
    # default stale_timeout (10 ms: "within 10 ms of the expected sample" at 1 kHz) the
    # detection comes ~10 ms after the last sample, not at the 1 Hz diagnostics. The
    # controller measures the age itself when it detects (the urgent /diagnostics), so
    # this process's own pauses do not enter; the median over 9 stops tolerates pauses
    # of the controller process.
    proc = start_node("crane_control", "controller", "-p", "law:=pd")
    w = watcher()
    up(
        proc,
        lambda: w.state_pub.get_subscription_count() and w.force_pub.get_subscription_count(),
        "controller did not subscribe",
    )
    assert wait_for(lambda: w.statuses("crane_controller"), START_TIMEOUT), proc.output()
    n_forces = len(w.forces)
    for _ in range(9):
        for _ in range(20):  # 20 samples 1 ms apart, then the plant "stops" for 0.3 s
            w.publish_sample(0.0)
            time.sleep(0.001)
        time.sleep(0.3)
    time.sleep(0.2)
    assert len(w.forces) > n_forces, "the controller never answered"
    ages: dict[int, float] = {}
    for _, _, _, kv in w.statuses("crane_controller"):
        if kv.get("stale_input") == "True" and int(kv["stale_episodes"]) > 0:
            ep, age = int(kv["stale_episodes"]), float(kv["last_sample_age_s"])
            ages[ep] = min(age, ages.get(ep, math.inf))
    print(f"stale input detected after {sorted(ages.values())} s")
    assert len(ages) >= 7, f"stale episodes reported: {ages}"
    assert min(ages.values()) >= 0.0095, "reported before stale_timeout (10 ms) had passed"
    median = statistics.median(ages.values())
    assert median <= 0.03, f"stale input reported {1e3 * median:.0f} ms after the last sample"


# --- row 6: the controller dies ----------------------------------------------------------------


@pytest.mark.system
@pytest.mark.timeout(90)
@pytest.mark.parametrize("pause", [0.0, 1.0], ids=["running", "sim-paused-1s-at-the-kill"])
def test_row06_when_the_controller_dies_the_sim_applies_zero_after_command_timeout_and_says_so(
    start_node, watcher, pause
):
    # Paused: the simulator is stopped (SIGSTOP) for ``pause`` seconds while it holds the
    # last command, as a loaded VM once did; it then skips the backlog and its stamps jump
    # by the pause, but the plant holds the command for command_timeout of plant time.
    sim = start_node("crane_sim", "sim")  # realtime, command_timeout 0.05 s (default)
    ctl = start_node("crane_control", "apdsmc")
    w = watcher()
    # the real controller moves the real (simulated) trolley
    up(ctl, lambda: len(w.records) > 500, "no control steps from the controller")
    up(
        sim,
        lambda: sum(1 for s in w.states[-200:] if s[2] > 0.0 and s[1] != 0.0) > 100,
        "the trolley does not move under the controller's force",
    )
    t_kill, t_kill_wall = time.monotonic(), time.time()
    ctl.signal(signal.SIGKILL)
    if pause:  # within the hold (the simulator has taken the last command by now)
        time.sleep(0.02)
        sim.signal(signal.SIGSTOP)
        time.sleep(pause)
        sim.signal(signal.SIGCONT)
    assert ctl.wait(5.0) == -signal.SIGKILL
    # the simulator says so on /diagnostics
    assert wait_for(
        lambda: any(
            "command timeout" in m and kv.get("command_timeout") == "true"
            for _, _, m, kv in w.statuses("crane_sim", since=t_kill)
        ),
        10.0,
    ), f"no 'command timeout' on /diagnostics: {w.statuses('crane_sim')[-1:]}"
    _, level, message, kv = next(
        s for s in w.statuses("crane_sim", since=t_kill) if "command timeout" in s[2]
    )
    assert level == 1 and "applying 0 N" in message, message  # WARN
    assert kv["applied_force_n"] == "0"

    # In plant time: the controller's last command is held for command_timeout, then the
    # applied force is 0 and stays 0. Each sample's effort is the force of the step that
    # produced it: while the controller runs it changes every step, so the run of equal
    # efforts before the final zeros is the last command, held. Plant time is counted in
    # samples, one step each, not read from the stamps: after a pause of the simulator
    # longer than max_catch_up the plant stands still while the stamps jump by the pause.
    def zero_run() -> tuple[list, int]:
        st = list(w.states)
        i = len(st)
        while i > 0 and st[i - 1][1] == 0.0:
            i -= 1
        return st, i

    def zero_for(seconds: float) -> bool:
        st, i = zero_run()
        return 0 < i < len(st) and st[-1][0] - st[i][0] >= seconds

    assert wait_for(lambda: zero_for(0.3), 10.0), "the simulator did not go on at 0 N"
    st, i = zero_run()
    zero_from, last_force = st[i][0], st[i - 1][1]
    j = i - 1
    while j > 0 and st[j - 1][1] == last_force:
        j -= 1
    held = (i - j) * SIM_DT
    print(
        f"last command {last_force:.3f} N held for {1e3 * held:.1f} ms, then 0 N "
        f"(stamps {1e3 * (zero_from - st[j][0]):.0f} ms apart); "
        f"zero {1e3 * (zero_from - t_kill_wall):.0f} ms after the kill"
    )
    assert last_force != 0.0
    # The claim is in plant time (held for command_timeout, checked below). Against the
    # wall clock only a loose bound: a VM pause after the kill shifts the stamps (the sim
    # re-synchronises them after a backlog), and full-suite runs saw ~1 s.
    assert zero_from - t_kill_wall < 5.0, "zero force more than 5 s after the controller died"
    assert held >= SIM_COMMAND_TIMEOUT - 0.002, f"zero after {held:.3f} s, before the timeout"
    assert held <= SIM_COMMAND_TIMEOUT + 0.3, f"zero only after {held:.3f} s"
    assert sim.alive()


@pytest.mark.system
def test_a_controller_killed_and_started_again_gets_samples_and_drives_again(start_node, watcher):
    # A crashed controller can simply be started again. Once, after many kills on a loaded
    # machine, each restarted controller was matched yet got nothing from the running driver
    # (docs/driver.md); not explained, and not reliably reproduced by four restarts here.
    # The nodes run over Fast DDS shared memory (LOCALHOST discovery: rmw_fastrtps picks it).
    start_node("crane_sim", "sim")
    w = watcher()
    for k in range(4):
        ctl = start_node("crane_control", "apdsmc")
        n = len(w.records)
        up(ctl, lambda n=n: len(w.records) > n + 300, f"start {k + 1}: no control steps")
        ctl.signal(signal.SIGKILL)
        assert ctl.wait(5.0) == -signal.SIGKILL


# --- row 9: an adaptive estimate diverges --------------------------------------------------


P_HAT = ("P_hat_1_kg", "P_hat_2_n", "P_hat_3_ns2pm2")


def test_row09_a_diverging_adaptive_estimate_stays_within_p_hat_limit_and_finite():
    # An adversarial closed loop on the pure model: a plant far from the nominal one
    # (4 kg payload, 15 N Coulomb friction, 0.5 m cable), a violently fast update law
    # (sigma = 1e-3, 20 000 times Table I's rate), a start in mid-swing. Without the
    # projection the estimates run away (shown first); with p_hat_limit they stay in
    # their box and every force is finite and within max_force.
    plant = CraneParams(payload_mass=4.0, friction_coulomb=15.0, cable_length=0.5)
    start = PlantState(0.0, 0.5, 0.3, -1.0)
    fast = {"sigma": [1e-3] * 3}
    free = simulate(APDSMCLaw({**fast, "p_hat_limit": [1e6] * 3}), plant, 10.0, start=start)
    assert max(float(abs(free.record[k]).max()) for k in P_HAT) > 100.0  # it does diverge
    limit = (5.0, 3.0, 1.0)
    tr = simulate(APDSMCLaw({**fast, "p_hat_limit": list(limit)}), plant, 10.0, start=start)
    for k, lim in zip(P_HAT, limit, strict=True):
        p = tr.record[k]
        assert all(math.isfinite(v) for v in p), k
        assert float(abs(p).max()) <= lim, k
        assert float(abs(p).max()) == lim, f"{k} never reached its limit: not a test of it"
    assert all(math.isfinite(f) and abs(f) <= 100.0 for f in tr.force)


def test_row09_huge_or_non_finite_samples_never_push_p_hat_beyond_its_limit_nor_make_it_nan():
    # The controller accepts any finite sample, however absurd: products like |x_dot|
    # x_dot * s overflow to inf, their sums to nan. Fed through the loop the node runs,
    # P_hat stays in its box and finite, and every command is finite and within max_force.
    limit = (2.0, 2.0, 2.0)
    loop = ControlLoop(APDSMCLaw({"sigma": [1e-6] * 3, "p_hat_limit": list(limit)}))
    huge = [1e-300, 1.0, 1e100, 1e154, 1e200, 1e308, math.nan, math.inf]
    values = [sign * v for v in huge for sign in (1.0, -1.0)]
    k, largest = 0, 0.0
    for i, v in enumerate(values):
        for j, st in enumerate(
            (
                PlantState(0.1, v, 0.05, -v),
                PlantState(v, v, v, v),
                PlantState(0.0, 0.3, v, 0.5),
                PlantState(-v, 1.0, 0.02, v),
                PlantState(0.2, values[(i + 3) % len(values)], -v, values[(i + 5) % len(values)]),
            )
        ):
            k += 1 + j % 3  # dt of 1, 2 and 3 ms
            r = loop.step(st, lockstep_stamp_ns(k, 1e-3))
            p_hat = loop.law.p_hat
            assert all(math.isfinite(p) for p in p_hat), (st, p_hat)
            assert all(abs(p) <= lim for p, lim in zip(p_hat, limit, strict=True)), (st, p_hat)
            largest = max(largest, *(abs(p) for p in p_hat))
            assert math.isfinite(r.force) and abs(r.force) <= loop.max_force, (st, r.force)
    assert largest == 2.0  # the inputs did push it to the bound


def test_one_absurd_but_finite_sample_does_not_pin_the_force_at_max_force():
    # Not a row of issue 8, next to rows 1 and 9: an encoder glitch reports theta = 1e300
    # rad once. The node validates the sample (crane_state_from_joint_state) and runs the
    # loop, as here. P_hat stays bounded (row 9), the force within max_force (row 8), but
    # APD-SMC's integral of theta becomes ~1e297 and the force stays at +max_force: on
    # the pure model the trolley runs off to 238 m in 18 s.
    from crane_msgs_py.state import state_from_arrays
    from crane_sim.model import REST, rk4_step

    loop, plant, s = ControlLoop(APDSMCLaw()), CraneParams(), REST
    names = ("trolley", "payload_swing")
    for k in range(20_000):
        theta = 1e300 if k == 2000 else s.theta
        st, _ = state_from_arrays(k * 1e-3 + 1.0, names, (s.x, theta), (s.x_dot, s.theta_dot))
        f = (
            0.0
            if st is None
            else loop.step(PlantState(*st[1:5]), lockstep_stamp_ns(k, 1e-3)).force
        )
        s = rk4_step(s, f, 1e-3, plant)
    assert abs(s.x - 0.6) < 0.05, f"the trolley ended at {s.x:.1f} m"


# --- row 16: disk full while logging, control goes on -----------------------------------------


@pytest.mark.system
@pytest.mark.timeout(150)
def test_row16_when_the_disk_is_full_the_logger_reports_once_stops_logging_and_control_goes_on(
    start_node, watcher, tmp_path
):
    run = tmp_path / "run"
    limit = 64 * 1024  # [bytes] a few hundred rows
    # A file-size limit on the logger's process only: writes past it fail with EFBIG, as
    # they would with ENOSPC on a full disk (the logger ignores SIGXFSZ). Only the soft
    # limit, so the test can lift it again: the disk has room again.
    wrapper = (
        "import os, resource, sys; "
        f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, resource.RLIM_INFINITY)); "
        "os.execv(sys.argv[1], sys.argv[1:])"
    )
    argv = [sys.executable, "-c", wrapper, str(executable("crane_control", "logger"))]
    argv += ["--ros-args", "-p", f"output_dir:={run}", "-p", "diagnostics_period:=0.2"]
    logger = NodeProcess(argv, tmp_path / "logger.log")
    try:
        ctl = start_node("crane_control", "apdsmc")
        sim = start_node("crane_sim", "sim")
        w = watcher()

        def disk_error():
            return [s for s in w.statuses("crane_logger") if s[1] == 2]  # ERROR

        up(logger, lambda: disk_error() and w.states, "the logger reported no disk error")
        _, _, message, _ = disk_error()[0]
        assert "too large" in message, message
        # room on the disk again: logging has stopped and stays stopped (no rows after a
        # hole in the file), which the size of log.csv shows at the end
        resource.prlimit(logger.pid, resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY,) * 2)
        size_err = (run / "log.csv").stat().st_size
        # Control goes on, with the logger full: a new move, commanded after the error
        # (40 cm back or forth from where the trolley is): the controller keeps answering,
        # the simulator applies its forces and the trolley gets towards the new target.
        # Waited for, however slow a loaded machine makes the real-time loop.
        x_now = w.states[-1][2]
        target = x_now + 0.4 if x_now < 0.3 else x_now - 0.4
        res = w.set_parameter("crane_controller", "target_position", target)
        assert res.successful, res.reason
        stamp_from = w.states[-1][0]

        def moved() -> float:
            return (w.states[-1][2] - x_now) * math.copysign(1.0, target - x_now)

        def commands() -> list[int]:
            return [int(kv["commands"]) for *_, kv in w.statuses("crane_controller")]

        def last_count() -> int:
            return (commands() or [0])[-1]

        n0 = last_count()
        assert wait_for(lambda: moved() > 0.05 and last_count() > n0 + 1000, 60.0), (
            f"the trolley moved {moved():+.3f} m towards the new target; controller commands "
            f"{n0} -> {last_count()}"
        )
        applied = sim_samples_after(w, stamp_from)
        assert any(s[1] != 0.0 for s in applied), "the simulator applied no force"
        assert logger.alive() and ctl.alive() and sim.alive()
        # reported once, and logging stopped
        out = logger.output()
        assert out.count("logging stopped") == 1, out
        assert "Traceback" not in out
        statuses = w.statuses("crane_logger")
        assert all(lv == 2 for _, lv, _, _ in statuses[statuses.index(disk_error()[0]) :])
        rc, _ = timed_stop(logger, signal.SIGINT)
        assert rc == 0, logger.output()
        s = json.loads((run / "summary.json").read_text())
        assert "too large" in s["disk_error"] and s["rows_not_written"] > 500
        raw = (run / "log.csv").read_bytes()
        assert len(raw) == size_err <= limit and raw.endswith(b"\n")
        assert raw.count(b"\n") - 1 == s["rows_written"] > 0
    finally:
        logger.stop()


# --- row 17: SIGINT / SIGTERM to any node --------------------------------------------------


@pytest.mark.system
@pytest.mark.timeout(60)
@SIGNALS
def test_row17_a_signal_stops_the_simulator_exit_0_and_its_final_sample_applies_zero(
    start_node, watcher, sig
):
    # A controller keeps sending 3 N (held: command_timeout 0) until the very end, as
    # ros2 launch stops the nodes in no particular order.
    sim = start_node("crane_sim", "sim", "-p", "command_timeout:=0.0")
    w = watcher()
    w.force = 3.0
    up(sim, lambda: w.states and w.states[-1][1] == 3.0, "the simulator does not apply 3 N")
    time.sleep(0.2)
    rc, took = timed_stop(sim, sig)
    settled(w.states)
    print(f"{signal.Signals(sig).name}: crane_sim stopped in {took:.3f} s")
    assert rc == 0, sim.output()
    last, before = w.states[-1], w.states[-2]
    assert last[1] == 0.0, "the final sample does not apply 0 N"
    assert before[1] == 3.0 and last[0] > before[0]


@pytest.mark.system
@pytest.mark.timeout(60)
@SIGNALS
def test_row17_a_signal_stops_the_controller_executable_exit_0_last_command_zero(
    start_node, watcher, sig
):
    # The ``apdsmc`` executable is checked by test_controller_node; this is ``controller``
    # (main, the law from its parameter), with a plant that keeps publishing to the end.
    ctl = start_node("crane_control", "controller", "-p", "law:=pd")
    w = watcher()
    w.plant = True
    up(ctl, lambda: len(w.forces) > 50, "the controller does not answer")
    assert w.forces[-1] == pytest.approx(40.0 * 0.6)  # pd at rest 0.6 m short of p_d
    rc, took = timed_stop(ctl, sig)
    settled(w.forces)
    print(f"{signal.Signals(sig).name}: crane_controller stopped in {took:.3f} s")
    assert rc == 0, ctl.output()
    assert w.forces[-1] == 0.0 and w.forces[-2] == pytest.approx(24.0), w.forces[-3:]


class Board:
    """``fake_testbed`` (the emulated motion board) on UDP, with its control channel."""

    def __init__(self, tmp: Path) -> None:
        self.info_file = tmp / "board.json"
        # The board's own link watchdog and command hold at 2 s: a zero force within the
        # 1 s of row 17 can then only come from the driver.
        argv = [str(executable("crane_sim", "fake_testbed")), "--info-file", str(self.info_file)]
        argv += ["--link-timeout", "2.0", "--command-hold", "2.0"]
        self.proc = NodeProcess(argv, tmp / "fake_testbed.log")
        up(self.proc, self.info_file.exists, "fake_testbed did not start")
        self.info = json.loads(self.info_file.read_text())
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)

    def status(self) -> dict:
        for _ in range(10):  # UDP may be lost, the board may be stalled for a moment
            self.sock.sendto(b"status", ("127.0.0.1", self.info["control_port"]))
            try:
                return json.loads(self.sock.recv(65536))
            except TimeoutError:
                continue
        pytest.fail(f"fake_testbed does not answer:\n{self.proc.output()}")

    def stop(self) -> None:
        self.sock.close()
        self.proc.stop()


def _driver_missing() -> str:
    for pkg, exe in (("crane_control", "driver"), ("crane_sim", "fake_testbed")):
        if not executable(pkg, exe).exists():
            return f"{executable(pkg, exe)} is not installed"
    return ""


@pytest.mark.system
@pytest.mark.timeout(90)
@pytest.mark.skipif(bool(_driver_missing()), reason=_driver_missing() or "installed")
@SIGNALS
def test_row17_a_signal_stops_the_driver_exit_0_and_the_board_applies_zero(
    start_node, watcher, tmp_path, sig
):
    # Without hardware: the driver against the board emulator over UDP (docs/driver.md).
    board = Board(tmp_path)
    try:
        link = ("-p", "transport:=udp", "-p", f"udp_port:={board.info['udp_port']}")
        drv = start_node(
            "crane_control",
            "driver",
            *link,
            "-p",
            "autostart:=true",
            "-p",
            "command_timeout:=0.5",
            "-p",
            "device_timeout:=0.5",
        )
        w = watcher()
        w.force = 3.0  # a controller that keeps commanding 3 N to the end
        up(drv, lambda: len(w.states) > 100, "no joint_states from the driver")
        deadline = time.monotonic() + 20.0
        lc = LifecycleClient(w.node)
        while True:
            ok, why = lifecycle_arm(lc, lambda name: w.call_trigger(f"/crane_driver/{name}"))
            if ok or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert ok, f"arm refused: {why}\n{drv.output()[-2000:]}"
        up(
            drv,
            lambda: abs(board.status()["applied_force"] - 3.0) < 1e-3,
            "the board does not apply 3 N",
        )
        rc, took = timed_stop(drv, sig)
        st = board.status()
        print(f"{signal.Signals(sig).name}: crane_driver stopped in {took:.3f} s")
        assert rc == 0, drv.output()
        assert st["applied_force"] == 0.0 and not st["armed"], st
        assert not st["host_timeout"], "zeroed by the board's watchdog, not by the driver"
    finally:
        board.stop()


# --- row 18: the soak, short --------------------------------------------------------------


@pytest.mark.system
@pytest.mark.slow
@pytest.mark.timeout(180)
def test_row18_a_realtime_run_of_sim_controller_logger_loses_no_record_and_grows_no_memory(
    tmp_path,
):
    # The 10-minute soak is ``scripts/soak --duration 600``; this is its short version.
    # Asserted: what holds on a loaded VM. The rate drift is printed, not checked (a
    # 150 ms pause in a 10 s run moves it by about 2 %), and so is the number of samples
    # the controller never answered (its depth-10 queue overflows when it stalls).
    fig_path = tmp_path / "soak.json"
    cmd = [sys.executable, str(ROOT / "scripts" / "soak.py"), "--duration", "10", "--sample"]
    cmd += ["1", "--out", str(tmp_path / "soak"), "--json", str(fig_path), "--max-drift-pct"]
    cmd += ["inf"]
    p = subprocess.run(
        cmd, capture_output=True, text=True, timeout=170, preexec_fn=die_with_parent
    )
    out = p.stdout + p.stderr
    print(out[-3000:])
    assert fig_path.exists(), out
    fig = json.loads(fig_path.read_text())
    assert fig["exit_status"] == {"sim": 0, "controller": 0, "logger": 0}, out
    assert fig["lost_records"] == 0 and fig["first_seq"] == 0, out
    assert fig["rows_logged"] > 2500, out  # 10 s at 1 kHz, with room for a loaded machine
    assert fig["rows_logged"] == fig["records_published"], out
    for name, mb in fig["rss_growth_mb"].items():
        assert mb < 20.0, f"{name} grew {mb} MB after the warm-up"
    assert fig["disk_error"] is None
    assert p.returncode == 0, out
