"""The installed simulator ``sim`` as a process: contract, rate, timeout, services,
parameters, and lock-step equivalence with the offline model."""

from __future__ import annotations

import itertools
import math
import signal
import statistics
import time

import pytest

from crane_msgs_py.topics import LOCKSTEP_T0_NS
from crane_sim.model import CraneParams, PayloadPulse, PlantState, rk4_step, simulate_open_loop

from helpers import spin_until

pytestmark = [pytest.mark.node, pytest.mark.timeout(90)]

START_TIMEOUT = 20.0  # [s] a node process starting on a loaded machine


class Probe:
    """An in-process node that records what the sim publishes and talks to it."""

    def __init__(self, ctx, name="sim_probe", answer=None):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from crane_msgs_py.qos import CLOCK_QOS, CONTROL_QOS, DIAGNOSTICS_QOS, LOGGING_QOS
        from crane_msgs_py.topics import CLOCK, DIAGNOSTICS, FORCE_COMMAND, JOINT_STATES

        self.node = rclpy.create_node(name, context=ctx)
        self.states: list = []  # (stamp_ns, msg)
        self.received_mono: list[float] = []
        self.diags: list = []  # DiagnosticStatus of crane_sim
        self.clocks: list[int] = []
        self._answer = answer
        self._Float64 = Float64
        self.force_pub = self.node.create_publisher(Float64, FORCE_COMMAND, CONTROL_QOS)
        # the depth of the logger: a stall of this test process loses no sample
        qos = CONTROL_QOS if answer is not None else LOGGING_QOS
        self.node.create_subscription(JointState, JOINT_STATES, self._on_state, qos)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, DIAGNOSTICS_QOS)
        self.node.create_subscription(Clock, CLOCK, self._on_clock, CLOCK_QOS)
        self.executor = EventsExecutor(context=ctx)
        self.executor.add_node(self.node)

    def _on_state(self, msg):
        self.received_mono.append(time.monotonic())
        self.states.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, msg))
        if self._answer is not None:
            self.publish_force(self._answer(len(self.states) - 1))

    def _on_diag(self, msg):
        self.diags.extend(s for s in msg.status if s.hardware_id == "crane_sim")

    def _on_clock(self, msg):
        self.clocks.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    def publish_force(self, f: float) -> None:
        self.force_pub.publish(self._Float64(data=float(f)))

    def spin_until(self, predicate, timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def hold_force(self, f: float, timeout: float = 10.0) -> bool:
        """Publish ``f`` until the plant applies it. The realtime plant reads its commands
        best effort (PLANT_COMMAND_QOS): a command sent before its reader knows this
        publisher is dropped, not sent again, so one publish right after matching may be
        lost; once one has been applied, the reader has matched."""

        def applied() -> bool:
            self.publish_force(f)
            return bool(self.states) and self.states[-1][1].effort[0] == f

        return self.spin_until(applied, timeout)

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def wait_for_states(self, n: int = 1, timeout: float = START_TIMEOUT) -> None:
        assert self.spin_until(lambda: len(self.states) >= n, timeout), (
            f"got {len(self.states)} joint_states samples, expected {n}"
        )

    def wait_for_diag(self, predicate, timeout: float, what: str):
        start = len(self.diags)
        found = []

        def check():
            for d in self.diags[start:]:
                if predicate(d):
                    found.append(d)
                    return True
            return False

        assert self.spin_until(check, timeout), (
            f"no /diagnostics with {what}; last: {self.diags[-1:] and describe(self.diags[-1])}"
        )
        return found[0]

    def call_trigger(self, service: str, timeout: float = 10.0):
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        assert self.spin_until(client.service_is_ready, timeout), f"{service} not available"
        fut = client.call_async(Trigger.Request())
        assert self.spin_until(fut.done, timeout), f"{service} did not answer"
        return fut.result()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


def values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def describe(status) -> str:
    return f"level={status.level!r} message={status.message!r} {values(status)}"


def state_of(msg) -> PlantState:
    return PlantState(msg.position[0], msg.velocity[0], msg.position[1], msg.velocity[1])


@pytest.fixture
def probe(ros_context):
    probes = []

    def make(**kwargs):
        p = Probe(ros_context, **kwargs)
        probes.append(p)
        return p

    yield make
    for p in probes:
        p.close()


def test_realtime_publishes_the_contract_at_about_1_khz(start_node, probe):
    start_node("crane_sim", "sim")
    p = probe()
    p.wait_for_states()
    first = len(p.states)
    # the rate itself is a bench figure (scripts/bench, scripts/measure_sim_rate)
    p.wait_for_states(first + 2000, timeout=60.0)
    got = p.states[first:]
    for _, msg in got:
        assert list(msg.name) == ["trolley", "payload_swing"]
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 2
        assert all(math.isfinite(v) for v in (*msg.position, *msg.velocity, *msg.effort))
        assert msg.effort[1] == 0.0
    stamps = [s for s, _ in got]
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert min(gaps) > 0, "stamps must increase"
    assert statistics.median(gaps) == 1_000_000, "stamps are the sample times, dt apart"
    # no controller: the plant stays at rest with 0 N applied
    assert all(state_of(m) == PlantState(0.0, 0.0, 0.0, 0.0) for _, m in got)
    assert all(m.effort[0] == 0.0 for _, m in got)


def test_command_timeout_is_visible_in_diagnostics_and_a_held_force_is_applied(start_node, probe):
    start_node("crane_sim", "sim", "-p", "command_timeout:=0.3")
    p = probe()
    p.wait_for_states()
    d = p.wait_for_diag(lambda d: "command timeout" in d.message, 10.0, "a command timeout")
    from diagnostic_msgs.msg import DiagnosticStatus

    assert d.level == DiagnosticStatus.WARN, describe(d)
    assert values(d)["command_timeout"] == "true"

    # a controller sending 2 N at ~50 Hz: the force is held and applied, no timeout
    def sending_until(predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            p.publish_force(2.0)
            if p.spin_until(predicate, 0.02):
                return True
        return False

    mark = len(p.states)
    assert sending_until(lambda: any(m.effort[0] == 2.0 for _, m in p.states[mark:]), 10.0)
    mark_d = len(p.diags)
    assert sending_until(
        lambda: any(values(d)["command_timeout"] == "false" for d in p.diags[mark_d:]), 10.0
    ), describe(p.diags[-1])
    assert p.states[-1][1].position[0] > 0.0  # 2 N < f0rx: the trolley creeps forward

    # the controller stops: after the timeout the applied force is 0 again
    mark = len(p.states)
    assert p.spin_until(lambda: any(m.effort[0] == 0.0 for _, m in p.states[mark:]), 5.0)
    p.wait_for_diag(lambda d: "command timeout" in d.message, 5.0, "the timeout again")


def test_a_non_finite_or_unreadable_force_command_is_ignored_and_reported(start_node, probe):
    start_node("crane_sim", "sim", "-p", "command_timeout:=0.0")
    p = probe()
    p.wait_for_states()
    assert p.spin_until(lambda: p.force_pub.get_subscription_count() >= 1, 10.0)
    assert p.hold_force(1.5)
    p.publish_force(math.nan)
    p.publish_force(math.inf)
    p.force_pub.publish(b"\x00\x01\x00\x00\x01")  # bytes that are no Float64: held too
    d = p.wait_for_diag(
        lambda d: values(d)["commands_ignored_nonfinite"] == "3", 10.0, "3 ignored commands"
    )
    assert "ignored" in d.message and "non-finite" in d.message
    mark = len(p.states)
    p.wait_for_states(mark + 50)
    tail = p.states[mark:]
    assert all(m.effort[0] == 1.5 for _, m in tail), "the last finite command stays held"
    assert all(math.isfinite(v) for _, m in tail for v in (*m.position, *m.velocity))


def test_kick_and_reset_services(start_node, probe):
    initial = PlantState(0.2, 0.0, 0.0, 0.0)
    start_node("crane_sim", "sim", "-p", "initial_x:=0.2", "-p", "kick_theta_dot:=0.1")
    p = probe()
    p.wait_for_states()
    assert state_of(p.states[-1][1]) == initial

    r = p.call_trigger("/crane_sim/kick")
    assert r.success and "0.1 rad/s" in r.message
    mark = len(p.states)
    assert p.spin_until(
        lambda: any(abs(m.velocity[1] - 0.1) < 0.02 for _, m in p.states[mark:]), 5.0
    ), "a sample right after the kick has theta_dot near 0.1 rad/s"
    p.spin_for(0.2)
    assert state_of(p.states[-1][1]) != initial  # swinging now

    r = p.call_trigger("/crane_sim/reset")
    assert r.success and "restarts" in r.message
    mark = len(p.states)
    assert p.spin_until(lambda: any(state_of(m) == initial for _, m in p.states[mark:]), 5.0), (
        "back to the initial state"
    )
    p.spin_for(0.1)
    i = next(i for i in range(mark, len(p.states)) if state_of(p.states[i][1]) == initial)
    assert all(state_of(m) == initial for _, m in p.states[i:]), "at rest it stays at rest"
    stamps = [s for s, _ in p.states]
    assert all(b > a for a, b in itertools.pairwise(stamps)), "stamps never go back"


def test_cable_length_zero_is_refused_with_a_reason_and_payload_mass_is_live(start_node, probe):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    start_node("crane_sim", "sim")
    p = probe()
    p.wait_for_states()
    client = AsyncParameterClient(p.node, "crane_sim")
    assert p.spin_until(client.services_are_ready, 10.0)

    def call(fut):
        assert p.spin_until(fut.done, 10.0)
        return fut.result()

    def get(name):
        return call(client.get_parameters([name])).values[0].double_value

    res = call(client.set_parameters([Parameter("cable_length", value=0.0)])).results[0]
    assert not res.successful
    assert "cable_length out of range" in res.reason  # rclpy's check of the declared range
    assert get("cable_length") == 0.75

    res = call(client.set_parameters([Parameter("payload_mass", value=2.05)])).results[0]
    assert res.successful, res.reason
    assert get("payload_mass") == 2.05

    res = call(client.set_parameters([Parameter("rate", value=500.0)])).results[0]
    assert not res.successful and "read-only" in res.reason
    assert get("rate") == 1000.0

    res = call(client.set_parameters([Parameter("disturbance_end", value=1.0)])).results[0]
    assert not res.successful and "disturbance_start" in res.reason
    assert get("disturbance_end") == 9.0


def test_a_bad_start_parameter_stops_the_node_with_the_reason(start_node):
    proc = start_node("crane_sim", "sim", "-p", "cable_length:=0.0")
    assert proc.wait(START_TIMEOUT) == 2
    assert "cable_length must be >= 0.05 and <= 20 m, got 0.0" in proc.output()


def test_sigint_applies_zero_force_and_publishes_a_final_state(start_node, probe):
    proc = start_node("crane_sim", "sim", "-p", "command_timeout:=0.0")
    p = probe()
    p.wait_for_states()
    assert p.spin_until(lambda: p.force_pub.get_subscription_count() >= 1, 10.0)
    assert p.hold_force(3.0)
    proc.signal(signal.SIGINT)
    assert p.spin_until(lambda: not proc.alive(), 10.0)
    p.spin_for(0.3)
    assert proc.wait(1.0) == 0
    assert p.states[-1][1].effort[0] == 0.0
    assert p.states[-2][1].effort[0] == 3.0


def test_lockstep_trajectory_equals_the_offline_model(start_node, probe):
    steps, rate = 1500, 1000.0
    dt = 1.0 / rate
    forces = [6.0 * math.sin(0.01 * k) + (2.0 if (k // 100) % 2 else -2.0) for k in range(steps)]
    pulse = PayloadPulse(start=0.3, end=0.5, force=1.5)
    s0 = PlantState(0.0, 0.1, 0.05, 0.0)
    proc = start_node(
        "crane_sim",
        "sim",
        "-p", "mode:=lockstep",
        "-p", f"lockstep_steps:={steps}",
        "-p", "initial_x_dot:=0.1",
        "-p", "initial_theta:=0.05",
        "-p", "disturbance_force:=1.5",
        "-p", "disturbance_start:=0.3",
        "-p", "disturbance_end:=0.5",
        "-p", "payload_mass:=2.05",
    )  # fmt: skip
    # the scripted controller: answer state k with forces[k] (the final sample: 0)
    p = probe(answer=lambda k: forces[k] if k < steps else 0.0)
    assert p.spin_until(lambda: not proc.alive(), 60.0), (
        f"lockstep did not finish: {len(p.states)} samples\n{proc.output()[-2000:]}"
    )
    assert proc.wait(1.0) == 0, proc.output()[-2000:]
    p.spin_for(0.3)

    params = CraneParams(payload_mass=2.05)
    f_d = [pulse(k * dt) for k in range(steps)]
    expected = simulate_open_loop(s0, forces, dt, params, f_d)
    expected.append(rk4_step(expected[-1], 0.0, dt, params, pulse(steps * dt)))  # on_shutdown
    assert len(p.states) == steps + 2, "states 0..N and the final zero-force sample"
    worst = 0.0
    for k, ((stamp, msg), want) in enumerate(zip(p.states, expected, strict=True)):
        assert stamp == LOCKSTEP_T0_NS + round(k * 1e9 / rate), f"sample {k}: stamp is 1 s + k*dt"
        worst = max(worst, *(abs(a - b) for a, b in zip(state_of(msg), want, strict=True)))
        want_effort = 0.0 if k == 0 or k == steps + 1 else forces[k - 1]
        assert msg.effort[0] == want_effort, f"sample {k}: effort = force of the step"
    assert worst <= 1e-9, f"largest deviation from the offline trajectory: {worst:g}"
    assert max(abs(m.position[1]) for _, m in p.states) > 0.01  # it did swing
    # /clock carries the same times as the samples
    assert p.clocks and p.clocks[-1] == p.states[-1][0]
    stamp_set = {s for s, _ in p.states}
    assert all(c in stamp_set for c in p.clocks)


@pytest.mark.parametrize("gate", [0, 1])
def test_realtime_with_start_min_subscribers_waits_for_its_reader_before_the_first_sample(
    start_node, probe, gate
):
    # A moving start: every sample differs, so the initial state arrives only if the
    # reader was matched before the first sample went out.
    sim = start_node(
        "crane_sim", "sim", "-p", "initial_x_dot:=0.1", "-p", f"start_min_subscribers:={gate}"
    )
    deadline = time.monotonic() + START_TIMEOUT
    while "realtime at" not in sim.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "realtime at" in sim.output(), sim.output()
    time.sleep(1.0)  # the simulator is up; without the gate it is already stepping
    p = probe()
    p.wait_for_states()
    first = state_of(p.states[0][1])
    if gate:
        assert first == PlantState(0.0, 0.1, 0.0, 0.0)
    else:
        assert first != PlantState(0.0, 0.1, 0.0, 0.0), "the reader came late: samples missed"


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_paused_simulator_sends_nothing_until_start_then_its_first_sample_is_the_initial_state(
    start_node, probe, mode
):
    initial = PlantState(0.0, 0.1, 0.0, 0.0)
    start_node(
        "crane_sim", "sim", "-p", "start_paused:=true", "-p", f"mode:={mode}",
        "-p", "initial_x_dot:=0.1", "-p", "lockstep_min_subscribers:=1",
        "-p", "start_min_subscribers:=1",  # its own rule: our reader matched on its side
    )  # fmt: skip
    p = probe(answer=(lambda k: 0.0) if mode == "lockstep" else None)
    # matched and spun well past the simulator's own start rules: still paused
    assert p.spin_until(lambda: p.node.count_publishers("/joint_states") >= 1, 30.0)
    p.spin_for(1.0)
    assert p.states == []
    r = p.call_trigger("/crane_sim/start")
    assert r.success and r.message == "released: the plant starts"
    p.wait_for_states(100)
    assert state_of(p.states[0][1]) == initial
    r = p.call_trigger("/crane_sim/start")  # idempotent: a caller may ask again
    assert r.success and "already" in r.message
