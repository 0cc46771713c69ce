"""The controller node ``crane_controller``: one force per sample, live parameters, faults.

Most tests run the node in-process and drive it in lock-step from the test: publish a
JointState, wait for its force, step the pure model (``rk4_step``) with it, repeat. Each
result is compared with the pure loop (``ControlLoop`` / ``simulate``) fed the same samples
and the same changes at the same sample, so the node must be exactly the thin wrapper it
claims to be, and nothing depends on machine load or timing. The installed ``apdsmc``
executable is started as a process for the signal and start-up tests.
"""

from __future__ import annotations

import math
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from crane_control.controller_node import NODE_NAME, ControllerNode
from crane_control.controller_params import schema
from crane_control.csvlog.columns import Layout
from crane_control.laws import LAW_IDS, LAWS
from crane_control.laws.base import ControlLaw, GainSpec
from crane_control.loop import ControlLoop, record_labels
from crane_control.simulate import lockstep_stamp_ns, simulate
from crane_msgs_py.controller_state import (
    CONTROLLER_STATE_HEADER,
    RecordDecoder,
    RecordEncoder,
    record_dict,
)
from crane_msgs_py.convert import nanoseconds_to_stamp
from crane_msgs_py.qos import CONTROL_QOS, DIAGNOSTICS_QOS
from crane_msgs_py.runtime.executor import StartupError, make_executor
from crane_msgs_py.runtime.paramnames import RCLPY_PARAMETERS
from crane_msgs_py.runtime.params import declared, descriptor, ros_value, value_of
from crane_msgs_py.topics import (
    CONTROLLER_STATE,
    DIAGNOSTICS,
    FORCE_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
)
from crane_sim.model import REST, CraneParams, PlantState, rk4_step

from helpers import spin_until

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]

needs_apdsmc = pytest.mark.skipif(
    "apdsmc" not in LAWS,
    reason="the 'apdsmc' law is not registered in crane_control.laws.LAWS yet",
)
DT = 1e-3  # [s] sample period of the lock-step runs
MS = 1_000_000  # [ns]
PLANT = CraneParams()
REPLY_TIMEOUT = 10.0  # [s] generous: a loaded 2-core VM pauses now and then
START_TIMEOUT = 20.0  # [s] a node process starting on a loaded machine


# --- probe laws (in-process only): they make the loop's decisions visible -----------------


class ClockLaw(ControlLaw):
    """F = rate * (time integrated since the last reset): the force shows the sum of dts."""

    name = "clock"
    GAINS = (GainSpec("rate", 1000.0, "N/s", "force per integrated second", 0.0, 1e9),)
    labels = ("dt_s", "elapsed_s")

    def __init__(self, gains=None, plant=None) -> None:
        self._dt = self._elapsed = 0.0
        super().__init__(gains, plant)

    def reset(self, state, target):
        self.target = target
        self._elapsed = 0.0

    def update(self, state, dt):
        self._dt = dt
        self._elapsed += dt
        return self.gains["rate"] * self._elapsed

    def record(self):
        return (self._dt, self._elapsed)


class NaNLaw(ClockLaw):
    """Like ClockLaw, but returns NaN while the trolley is beyond ``x_nan``."""

    name = "nanlaw"
    GAINS = (*ClockLaw.GAINS, GainSpec("x_nan", 1.0, "m", "NaN beyond this x", -10.0, 10.0))

    def update(self, state, dt):
        f = super().update(state, dt)
        return math.nan if state.x > self.gains["x_nan"] else f


TEST_LAWS = {**LAWS, "clock": ClockLaw, "nanlaw": NaNLaw}


# --- the harness ---------------------------------------------------------------------------


def joint_state(stamp_ns, s: PlantState, effort=0.0, names=JOINT_NAMES, pos=None, vel=None):
    m = JointState()
    nanoseconds_to_stamp(stamp_ns, m.header.stamp)
    m.name = list(names)
    m.position = list(pos) if pos is not None else [s.x, s.theta]
    m.velocity = list(vel) if vel is not None else [s.x_dot, s.theta_dot]
    m.effort = [float(effort), 0.0] if len(names) == 2 else []
    return m


class Harness:
    """The node under test and a test node on one executor in one private context."""

    def __init__(self, ctx, overrides=None, laws=None, default_law="apdsmc"):
        # one record per message unless a test asks otherwise: exchange() waits for it
        overrides = {"record_batch": 1, **(overrides or {})}
        params = [Parameter(k, value=v) for k, v in overrides.items()]
        self.node = ControllerNode(
            default_law=default_law, laws=laws, context=ctx, parameter_overrides=params
        )
        self.t = Node("controller_test", context=ctx)
        self.pub = self.t.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        self.forces: list[float] = []
        self.records: list[dict[str, float]] = []  # decoded with the contract's codec
        self.diags: list[DiagnosticStatus] = []
        self.logs: list[Log] = []
        self.t.create_subscription(
            Float64, FORCE_COMMAND, lambda m: self.forces.append(m.data), CONTROL_QOS
        )
        decoder = RecordDecoder()
        self.t.create_subscription(
            Float64MultiArray,
            CONTROLLER_STATE,
            lambda buf: self.records.extend(
                record_dict(labels, r) for labels, rs in [decoder.records(buf)] for r in rs
            ),
            CONTROL_QOS,
            raw=True,
        )
        self.t.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, DIAGNOSTICS_QOS)
        rosout_qos = QoSProfile(
            depth=1000,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.t.create_subscription(Log, "/rosout", self._on_log, rosout_qos)
        self.client = AsyncParameterClient(self.t, NODE_NAME)
        self.ex = make_executor("events", context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.t)
        assert self.spin_until(
            lambda: (
                self.pub.get_subscription_count() > 0
                and self.node._force_pub.get_subscription_count() > 0
                and self.node._state_pub.get_subscription_count() > 0
            ),
            START_TIMEOUT,
        ), "the test node and the controller did not discover each other"

    def _on_diag(self, msg):
        self.diags.extend(s for s in msg.status if s.name.startswith(NODE_NAME))

    def _on_log(self, msg):
        if msg.name == NODE_NAME:
            self.logs.append(msg)

    def close(self):
        self.ex.shutdown()
        self.t.destroy_node()
        self.node.destroy_node()

    # spinning
    def spin_until(self, pred, timeout=REPLY_TIMEOUT) -> bool:
        return spin_until(self.ex, pred, timeout, step=0.005)

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    # samples
    def send(self, msg: JointState) -> None:
        self.pub.publish(msg)

    def exchange(self, stamp_ns, s: PlantState, effort=0.0, record=True, **kw) -> float:
        """Publish one sample and wait for its force (and its record when ``record``)."""
        nf, nr = len(self.forces), len(self.records)
        self.send(joint_state(stamp_ns, s, effort, **kw))
        assert self.spin_until(
            lambda: len(self.forces) > nf and (not record or len(self.records) > nr)
        ), f"no force_command for the sample stamped {stamp_ns} ns"
        assert len(self.forces) == nf + 1, "more than one force for one sample"
        return self.forces[-1]

    def no_command(self, *msgs: JointState, probe: tuple[int, PlantState]) -> float:
        """Publish ``msgs``, then a valid ``probe`` sample; the probe's force must be the
        only one that arrives (same publisher, reliable, in order: a force for any of
        ``msgs`` would arrive first). Returns the probe's force."""
        nf = len(self.forces)
        for m in msgs:
            self.send(m)
        self.send(joint_state(probe[0], probe[1]))
        assert self.spin_until(lambda: len(self.forces) > nf)
        self.spin_for(0.1)  # anything extra would show now
        assert len(self.forces) == nf + 1, f"forces for dropped samples: {self.forces[nf:]}"
        return self.forces[-1]

    def closed_loop(self, s: PlantState, k0: int, k1: int, before=None, plant=PLANT):
        """Lock-step samples k0..k1-1 against the model; returns (state, forces)."""
        forces = []
        f = 0.0
        for k in range(k0, k1):
            if before is not None:
                before(k)
            f = self.exchange(lockstep_stamp_ns(k, DT), s, effort=f)
            forces.append(f)
            s = rk4_step(s, f, DT, plant)
        return s, forces

    # parameters, through the service `ros2 param set` uses
    def _call(self, fut):
        assert self.spin_until(fut.done), "the parameter service did not answer"
        return fut.result()

    def set(self, *params: Parameter):
        """set_parameters (one result per parameter, each applied or refused alone)."""
        assert self.client.wait_for_services(timeout_sec=START_TIMEOUT)
        return list(self._call(self.client.set_parameters(list(params))).results)

    def set_atomically(self, *params: Parameter):
        assert self.client.wait_for_services(timeout_sec=START_TIMEOUT)
        return self._call(self.client.set_parameters_atomically(list(params))).result

    def get(self, *names: str):
        assert self.client.wait_for_services(timeout_sec=START_TIMEOUT)
        res = self._call(self.client.get_parameters(list(names)))
        vals = [parameter_value_to_python(v) for v in res.values]
        vals = [tuple(v) if isinstance(v, list) else v for v in vals]
        return vals[0] if len(vals) == 1 else vals

    # diagnostics and log
    def wait_diag(self, pred, what: str, timeout=REPLY_TIMEOUT, since: int = 0):
        found = []

        def check():
            for d in self.diags[since:]:
                if pred(d, kv(d)):
                    found.append(d)
                    return True
            return False

        last = self.diags[-1:] and describe(self.diags[-1])
        assert self.spin_until(check, timeout), f"no /diagnostics with {what}; last: {last}"
        return found[0], kv(found[0])

    def log_lines(self, words: str, level: int | None = None) -> list[str]:
        return [m.msg for m in self.logs if words in m.msg and (level is None or m.level == level)]


def kv(status: DiagnosticStatus) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def describe(status: DiagnosticStatus) -> str:
    return f"level={status.level!r} message={status.message!r} {kv(status)}"


def double(name, v):
    return Parameter(name, Parameter.Type.DOUBLE, v)


@pytest.fixture
def make_harness(ros_context):
    made: list[Harness] = []

    def _make(**kw) -> Harness:
        h = Harness(ros_context, **kw)
        made.append(h)
        return h

    yield _make
    for h in made:
        h.close()


def reference(law_name, n, target=0.6, before_step=None, start=REST, laws=TEST_LAWS):
    """The pure-model run the lock-step node run must reproduce."""
    return simulate(
        laws[law_name](),
        plant=PLANT,
        duration=(n - 1) * DT,
        dt=DT,
        start=start,
        target=target,
        before_step=before_step,
    )


def assert_same(node_forces, ref_forces, what):
    assert len(node_forces) == len(ref_forces)
    worst = max(abs(a - b) for a, b in zip(node_forces, ref_forces, strict=True))
    assert worst < 1e-12, f"{what}: node and pure loop differ by up to {worst:g} N"


# --- one force per sample, the record ------------------------------------------------------


@needs_apdsmc
def test_lockstep_through_the_node_is_the_pure_model_run_with_one_record_per_force(
    make_harness,
):
    h = make_harness()
    assert h.get("law") == "apdsmc"
    n = 3000
    s, forces = h.closed_loop(REST, 0, n)
    ref = reference("apdsmc", n)
    assert_same(forces, list(ref.force), "3 s of APD-SMC from rest")
    assert s.x > 0.3  # it really moved towards p_d = 0.6 m
    assert len(h.records) == n
    labels = tuple(h.records[0])
    assert labels == CONTROLLER_STATE_HEADER + record_labels(LAWS["apdsmc"])
    last = h.records[-1]
    assert [r["seq"] for r in h.records] == list(range(n))
    assert last["stamp_s"] == pytest.approx(lockstep_stamp_ns(n - 1, DT) * 1e-9, abs=1e-9)
    assert last["law_id"] == LAW_IDS["apdsmc"] and last["target_m"] == 0.6
    assert last["force_n"] == forces[-1] and last["saturated"] == 0.0
    for lab in record_labels(LAWS["apdsmc"]):
        assert last[lab] == pytest.approx(ref.record[lab][-1], abs=1e-12)


@needs_apdsmc
def test_batched_records_are_every_record_in_order_and_the_rest_follows_a_stop(make_harness):
    # stale_timeout 0.5 s: a pause of this machine mid-run (up to ~150 ms) is no stop, so
    # the batches stay whole until the end (a stale flush would send a short one early)
    h = make_harness(overrides={"record_batch": 10, "stale_timeout": 0.5})
    n, s, f, forces = 505, REST, 0.0, []
    for k in range(n):
        f = h.exchange(lockstep_stamp_ns(k, DT), s, effort=f, record=False)
        forces.append(f)
        s = rk4_step(s, f, DT, PLANT)
    assert h.spin_until(lambda: len(h.records) >= 500)
    assert len(h.records) in (500, 505)  # the last 5 wait for the stale watchdog (0.5 s)
    assert h.spin_until(lambda: len(h.records) == n), "the last partial batch stayed behind"
    assert [r["seq"] for r in h.records] == list(range(n))
    assert [r["force_n"] for r in h.records] == forces
    assert_same(forces, list(reference("apdsmc", n).force), "batched records, same forces")
    _, v = h.wait_diag(lambda d, v: v["record_messages"] == "51", "51 record messages")
    assert v["record_batch"] == "10" and v["realtime_granted"] == "False"


@pytest.mark.parametrize("law", sorted(TEST_LAWS))
def test_an_encoded_record_is_the_labelled_message_rclpy_reads(law):
    labels = CONTROLLER_STATE_HEADER + record_labels(TEST_LAWS[law])
    encoder = RecordEncoder(labels)
    values = [0.1 * i - 3.0 for i in range(len(labels))]
    values[labels.index("force_raw_n")] = math.nan
    values[labels.index("seq")] = 123456789
    msg = deserialize_message(encoder.encode(values), Float64MultiArray)
    assert tuple(d.label for d in msg.layout.dim) == labels
    assert all((d.size, d.stride) == (1, 1) for d in msg.layout.dim)
    got = dict(zip(labels, msg.data, strict=True))
    assert math.isnan(got.pop("force_raw_n"))
    assert got == {k: v for k, v in zip(labels, values, strict=True) if k != "force_raw_n"}
    with pytest.raises(ValueError, match="labels but"):
        encoder.encode(values[:-1])


class GreekLaw(ClockLaw):
    """ClockLaw with a non-ASCII record label: no CSV column can carry it as it is."""

    name = "greek"
    labels = ("θ_rad", "elapsed_s")


def test_a_law_whose_labels_the_logger_refuses_is_refused_by_the_controller(make_harness):
    labels = CONTROLLER_STATE_HEADER + GreekLaw.labels
    with pytest.raises(ValueError, match="snake_case"):
        Layout(labels, CONTROLLER_STATE_HEADER)  # the logger would drop every record
    h = make_harness(laws={**TEST_LAWS, "greek": GreekLaw}, default_law="pd")
    (res,) = h.set(Parameter("law", Parameter.Type.STRING, "greek"))
    assert not res.successful, "the controller took a law the logger cannot log"
    assert "'θ_rad' is not a snake_case identifier" in res.reason, res.reason
    assert h.get("law") == "pd"


def test_no_state_yet_means_no_force(make_harness):
    h = make_harness(default_law="pd")
    st, _ = h.wait_diag(lambda d, v: v["samples"] == "0", "the node alive and waiting")
    assert "waiting" in st.message and st.level == DiagnosticStatus.WARN
    assert h.forces == [] and h.records == []
    # an invalid first sample is counted but commands nothing either: no valid state yet
    bad = joint_state(lockstep_stamp_ns(0, DT), REST, pos=[math.nan, 0.0])
    f = h.no_command(bad, probe=(lockstep_stamp_ns(1, DT), REST))
    assert f == pytest.approx(40.0 * 0.6)  # pd: -k_p (x - p_d), the probe's own force
    assert h.node.invalid_samples == 1 and h.node.loop.counters.steps == 1


# --- parameters through the parameter service ------------------------------------------------


@needs_apdsmc
@pytest.mark.parametrize("bad", [-5.0, 0.0])
def test_a_negative_or_zero_apdsmc_k_p_is_rejected_with_a_reason_and_the_old_gain_kept(
    make_harness, bad
):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 200)
    (res,) = h.set(double("apdsmc.k_p", bad))
    assert not res.successful and "k_p" in res.reason, res.reason
    assert h.get("apdsmc.k_p") == 50.0
    _, more = h.closed_loop(s, 200, 201)
    assert_same(forces + more, list(reference("apdsmc", 201).force), "force unchanged")


@needs_apdsmc
def test_a_valid_gain_changes_the_next_force(make_harness):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 200)
    (res,) = h.set(double("apdsmc.k_p", 40.0))
    assert res.successful, res.reason
    assert h.get("apdsmc.k_p") == 40.0
    _, more = h.closed_loop(s, 200, 201)

    def change(k, loop):
        if k == 200:
            loop.law.set_gains({"k_p": 40.0})

    assert_same(forces + more, list(reference("apdsmc", 201, before_step=change).force), "k_p")
    unchanged = reference("apdsmc", 201).force[-1]
    assert abs(more[0] - unchanged) > 1e-3  # the change is visible in the very next force


@needs_apdsmc
def test_a_vector_gain_is_a_double_array_checked_element_by_element(make_harness):
    h = make_harness()
    assert h.get("apdsmc.sigma") == (20.0, 20.0, 20.0)
    for bad in ([20.0, 20.0], [20.0, -1.0, 20.0], [20.0, math.nan, 20.0]):
        (res,) = h.set(Parameter("apdsmc.sigma", Parameter.Type.DOUBLE_ARRAY, bad))
        assert not res.successful and "sigma" in res.reason, (bad, res.reason)
    (res,) = h.set(Parameter("apdsmc.sigma", Parameter.Type.DOUBLE_ARRAY, [10.0, 20.0, 30.0]))
    assert res.successful, res.reason
    assert h.get("apdsmc.sigma") == (10.0, 20.0, 30.0)
    assert h.node._law.gains["sigma"] == (10.0, 20.0, 30.0)


@needs_apdsmc
def test_a_new_target_position_moves_the_trolley_there(make_harness):
    h = make_harness(overrides={"target_position": 0.0})
    s, forces = h.closed_loop(REST, 0, 300)
    assert s == REST and forces == [0.0] * 300  # at rest on its target
    (res,) = h.set(double("target_position", 0.4))
    assert res.successful, res.reason
    n = 10_300
    s, more = h.closed_loop(s, 300, n)

    def change(k, loop):
        if k == 300:
            loop.set_target(0.4)

    ref = reference("apdsmc", n, target=0.0, before_step=change)
    assert_same(forces + more, list(ref.force), "move to 0.4 m")
    assert abs(s.x - 0.4) < 0.02  # DESIGN.md: APD-SMC stops within its friction band
    assert abs(s.x_dot) < 0.01 and abs(s.theta) < math.radians(0.5)
    assert h.records[-1]["target_m"] == 0.4


@needs_apdsmc
def test_a_target_off_the_rail_is_refused_and_rail_and_target_move_together(make_harness):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 100)
    (res,) = h.set(double("target_position", 9.0))
    assert not res.successful and "within the travel limits [-0.05, 1.05] m" in res.reason
    (res,) = h.set(double("travel_max", 0.5))  # would exclude the current target 0.6 m
    assert not res.successful and "move the target first" in res.reason, res.reason
    assert h.get("target_position", "travel_max") == [0.6, 1.05]
    s, more = h.closed_loop(s, 100, 101)
    assert_same(forces + more, list(reference("apdsmc", 101).force), "nothing applied")
    both = h.set_atomically(double("travel_max", 0.5), double("target_position", 0.4))
    assert both.successful, both.reason
    assert h.get("target_position", "travel_max") == [0.4, 0.5]
    _, last = h.closed_loop(s, 101, 102)

    def change(k, loop):
        if k == 101:
            loop.set_target(0.4)

    ref = reference("apdsmc", 102, before_step=change)
    assert_same(forces + more + last, list(ref.force), "the new target applies")


def test_an_undeclared_start_parameter_is_refused_naming_the_closest(ros_context):
    from crane_msgs_py.runtime.executor import StartupError

    with pytest.raises(StartupError) as e:
        ControllerNode(context=ros_context, parameter_overrides=[double("apdsmc.k_pp", 40.0)])
    assert str(e.value) == (
        "unknown parameter 'apdsmc.k_pp' for crane_controller (did you mean 'apdsmc.k_p'?)"
    )


def test_an_unknown_law_is_rejected_with_the_valid_names(make_harness):
    h = make_harness(default_law="pd")
    (res,) = h.set(Parameter("law", Parameter.Type.STRING, "magic"))
    assert not res.successful
    assert "magic" in res.reason and all(name in res.reason for name in LAWS), res.reason
    assert h.get("law") == "pd"


@needs_apdsmc
@pytest.mark.parametrize(
    "bad_param, words",
    [
        (double("apdsmc.k_s", -1.0), "k_s"),  # refused by the descriptor's range
        (double("target_position", 9.0), "travel limits"),  # refused by our validator
    ],
    ids=["range", "validator"],
)
def test_an_atomic_set_with_one_bad_value_applies_none(make_harness, bad_param, words):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 200)
    bad = h.set_atomically(double("travel_max", 0.9), double("apdsmc.k_d", 8.0), bad_param)
    assert not bad.successful and words in bad.reason, bad.reason
    assert h.get("travel_max", "apdsmc.k_d", "apdsmc.k_s") == [1.05, 6.0, 10.0]
    s, more = h.closed_loop(s, 200, 201)
    assert_same(forces + more, list(reference("apdsmc", 201).force), "nothing applied")
    # the same set without the bad value applies all of it, at once
    good = h.set_atomically(double("target_position", 0.3), double("apdsmc.k_d", 8.0))
    assert good.successful, good.reason
    _, last = h.closed_loop(s, 201, 202)

    def change(k, loop):
        if k == 201:
            loop.law.set_gains({"k_d": 8.0})
            loop.set_target(0.3)

    ref = reference("apdsmc", 202, before_step=change)
    assert_same(forces + more + last, list(ref.force), "both applied")


@needs_apdsmc
@pytest.mark.parametrize(
    "param, words",
    [
        (Parameter("max_force", Parameter.Type.INTEGER, 50), "type"),
        (Parameter("apdsmc.k_p", Parameter.Type.INTEGER, 40), "type"),
        (double("apdsmc.k_p", math.nan), "k_p"),
        (double("apdsmc.k_d", math.inf), "k_d"),
        (double("apdsmc.gamma", -1.0), "gamma"),
        (double("plant.cable_length", 0.0), "plant.cable_length"),
        (double("plant.trolley_mass", -7.0), "trolley_mass"),
        (double("plant.trolley_mass", 1e-300), "plant.trolley_mass out of range"),
        (double("target_position", 9.0), "within the travel limits [-0.05, 1.05] m"),
        (double("travel_max", 0.5), "would leave target_position 0.6 m outside"),
        (double("max_force", 0.0), "max_force must be > 0"),
        (double("stale_timeout", 0.0), "stale_timeout must be > 0"),
        (double("target_position", math.nan), "target_position"),
        (double("apdsmc.use_sign", 1.0), "type"),  # a boolean: rclpy's type check
    ],
    ids=lambda p: p.name if isinstance(p, Parameter) else None,
)
def test_a_bad_value_is_rejected_with_a_reason_the_old_value_kept_and_the_force_unchanged(
    make_harness, param, words
):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 100)
    old = h.get(param.name)
    (res,) = h.set(param)
    assert not res.successful and words in res.reason, res.reason
    assert h.get(param.name) == old
    _, more = h.closed_loop(s, 100, 101)
    assert_same(forces + more, list(reference("apdsmc", 101).force), "force unchanged")


def test_every_declared_parameter_is_the_schemas_with_its_descriptor_and_default(ros_context):
    node = ControllerNode(laws=TEST_LAWS, default_law="pd", context=ros_context)
    try:
        expected = schema(TEST_LAWS, default_law="pd")
        assert declared(node) - RCLPY_PARAMETERS == {p.name for p in expected}
        for p in expected:
            assert node.describe_parameter(p.name) == descriptor(p), p.name
            value = value_of(node.get_parameter(p.name))
            want = ros_value(p)
            assert value == (tuple(want) if isinstance(want, list) else want), p.name
            assert type(value) is type(p.default), p.name  # 50.0 stays a double, False a bool
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "param, reason",
    [
        (double("apdsmc.use_sign", 0.0), "apdsmc.use_sign is a boolean: true or false, got 0.0"),
        (
            Parameter("apdsmc.k_p", Parameter.Type.BOOL, True),
            "apdsmc.k_p must be a number [N/m], got True",
        ),
        (
            Parameter("lqr.synthesize", Parameter.Type.INTEGER, 1),
            "lqr.synthesize is a boolean: true or false, got 1",
        ),
        (
            Parameter("max_force", Parameter.Type.INTEGER, 50),
            "max_force must be a floating-point number [N] (write 50.0), got 50",
        ),
    ],
    ids=["use_sign 0.0", "k_p true", "synthesize 1", "max_force 50"],
)
def test_a_start_value_of_the_wrong_type_is_refused_with_the_schemas_reason(
    ros_context, param, reason
):
    with pytest.raises(StartupError) as e:
        ControllerNode(context=ros_context, parameter_overrides=[param])
    assert str(e.value) == f"parameter '{param.name}': {reason}"


@needs_apdsmc
def test_use_sign_is_a_live_boolean_that_switches_to_sign_s_on_the_next_step(make_harness):
    h = make_harness()
    for wrong in (
        double("apdsmc.use_sign", 1.0),
        Parameter("apdsmc.k_p", Parameter.Type.BOOL, True),
    ):
        (res,) = h.set(wrong)
        assert not res.successful and "type" in res.reason, res.reason
    assert h.get("apdsmc.use_sign", "apdsmc.k_p") == [False, 50.0]
    s, forces = h.closed_loop(REST, 0, 100)
    (res,) = h.set(Parameter("apdsmc.use_sign", Parameter.Type.BOOL, True))
    assert res.successful, res.reason
    assert h.get("apdsmc.use_sign") is True
    _, more = h.closed_loop(s, 100, 150)

    def change(k, loop):
        if k == 100:
            loop.law.set_gains({"use_sign": True})

    ref = reference("apdsmc", 150, before_step=change)
    assert_same(forces + more, list(ref.force), "sign(s) of eq. (17) from sample 100")
    assert list(ref.force[100:]) != list(reference("apdsmc", 150).force[100:])


@needs_apdsmc
def test_the_nominal_plant_reaches_a_model_based_law_on_the_next_step(make_harness):
    # ECC compensates lambda (m_x + m_p) theta_dot and f_rx with the *nominal* plant.
    h = make_harness(overrides={"law": "ecc"})
    s, forces = h.closed_loop(REST, 0, 300)
    (res,) = h.set(double("plant.trolley_mass", 9.0))
    assert res.successful, res.reason
    _, more = h.closed_loop(s, 300, 301)

    def change(k, loop):
        if k == 300:
            loop.law.set_plant(PLANT.with_(trolley_mass=9.0))

    assert_same(forces + more, list(reference("ecc", 301, before_step=change).force), "m_x")
    assert abs(more[0] - reference("ecc", 301).force[-1]) > 1e-6


# --- law switch, saturation, reset ------------------------------------------------------------


@needs_apdsmc
@pytest.mark.parametrize("to", sorted(set(LAWS) - {"apdsmc"}))
def test_a_law_switch_mid_swing_starts_from_the_current_state_within_max_force(make_harness, to):
    h = make_harness(overrides={"max_force": 40.0})
    k_sw, n = 400, 2000  # APD-SMC's largest swing from rest, 1.7 deg at 0.4 s
    s, forces = h.closed_loop(REST, 0, k_sw)
    assert abs(s.theta) > math.radians(1.0) and s.x_dot > 0.05  # mid-swing, moving
    (res,) = h.set(Parameter("law", Parameter.Type.STRING, to))
    assert res.successful, res.reason
    s, more = h.closed_loop(s, k_sw, n)

    def switch(k, loop):
        if k == k_sw:
            new = LAWS[to]()
            new.set_plant(PLANT)
            loop.switch_law(new)

    ref = simulate(
        LAWS["apdsmc"](),
        plant=PLANT,
        duration=(n - 1) * DT,
        dt=DT,
        max_force=40.0,
        before_step=switch,
    )
    assert_same(forces + more, list(ref.force), f"apdsmc -> {to}")
    assert max(abs(f) for f in forces + more) <= 40.0
    ids = [r["law_id"] for r in h.records]
    assert set(ids[:k_sw]) == {LAW_IDS["apdsmc"]} and set(ids[k_sw:]) == {LAW_IDS[to]}
    assert tuple(h.records[-1]) == CONTROLLER_STATE_HEADER + record_labels(LAWS[to])


@needs_apdsmc
def test_an_inactive_law_is_pre_tuned_and_takes_its_gains_to_the_switch(make_harness):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 100)
    (res,) = h.set(double("lqr.k1", 30.0))
    assert res.successful, res.reason
    s, more = h.closed_loop(s, 100, 101)  # apdsmc is still in charge, unchanged
    (res,) = h.set(Parameter("law", Parameter.Type.STRING, "lqr"))
    assert res.successful, res.reason
    assert h.node._law.name == "lqr" and h.node._law.gains["k1"] == 30.0
    _, last = h.closed_loop(s, 101, 102)

    def switch(k, loop):
        if k == 101:
            loop.switch_law(LAWS["lqr"]({"k1": 30.0}, PLANT))

    ref = reference("apdsmc", 102, before_step=switch)
    assert_same(forces + more + last, list(ref.force), "pre-tuned lqr")


def test_saturation_is_clamped_counted_and_reported_once_per_episode(make_harness):
    h = make_harness(laws=TEST_LAWS, default_law="clock", overrides={"clock.rate": 1e6})
    stamps = [lockstep_stamp_ns(k, DT) for k in range(40)]
    forces = [h.exchange(t, REST) for t in stamps]
    # rate 1e6 N/s: 1 kN after 1 ms, so every step after the first saturates
    assert forces[0] == 0.0 and forces[1:] == [100.0] * 39
    rec = h.records[-1]
    assert rec["saturated"] == 1.0 and rec["force_raw_n"] == pytest.approx(39e3)
    _, v = h.wait_diag(lambda d, v: v["saturated_steps"] == "39", "39 saturated steps")
    assert v["saturation_episodes"] == "1"
    assert h.spin_until(lambda: h.log_lines("saturated"))
    assert len(h.log_lines("saturated")) == 1
    (res,) = h.set(double("max_force", 25.0))
    assert res.successful, res.reason
    assert h.exchange(lockstep_stamp_ns(40, DT), REST) == 25.0


def test_a_non_finite_law_output_publishes_zero_and_is_reported(make_harness):
    h = make_harness(laws=TEST_LAWS, default_law="nanlaw", overrides={"nanlaw.x_nan": 0.5})
    fine = PlantState(0.2, 0.0, 0.0, 0.0)
    assert h.exchange(lockstep_stamp_ns(0, DT), fine) == 0.0
    assert h.exchange(lockstep_stamp_ns(1, DT), fine) == pytest.approx(1.0)
    beyond = PlantState(0.7, 0.0, 0.0, 0.0)
    assert h.exchange(lockstep_stamp_ns(2, DT), beyond) == 0.0
    assert h.exchange(lockstep_stamp_ns(3, DT), beyond) == 0.0
    st, v = h.wait_diag(lambda d, v: v["nonfinite_forces"] == "2", "two non-finite outputs")
    assert st.level == DiagnosticStatus.ERROR and v["nonfinite_episodes"] == "1"
    assert all(math.isfinite(f) for f in h.forces)
    # the law restarts from the next sample (dt = 0), then integrates again
    assert h.exchange(lockstep_stamp_ns(4, DT), fine) == 0.0
    assert h.exchange(lockstep_stamp_ns(5, DT), fine) == pytest.approx(1.0)


@needs_apdsmc
def test_the_reset_service_clears_integrators_and_estimates(make_harness):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 1000)
    before = h.records[-1]
    assert before["P_hat_1_kg"] != 0.0  # the estimate has moved
    cli = h.t.create_client(Trigger, f"/{NODE_NAME}/reset")
    assert cli.wait_for_service(timeout_sec=START_TIMEOUT)
    res = h._call(cli.call_async(Trigger.Request()))
    assert res.success and "cleared" in res.message
    _, more = h.closed_loop(s, 1000, 1001)
    after = h.records[-1]
    assert (after["P_hat_1_kg"], after["P_hat_2_n"], after["P_hat_3_ns2pm2"]) == (0.0, 0.0, 0.0)

    def restart(k, loop):
        if k == 1000:
            loop.restart()

    assert_same(forces + more, list(reference("apdsmc", 1001, before_step=restart).force), "")


# --- bad samples and stamps -------------------------------------------------------------------


@needs_apdsmc
def test_nan_or_inf_in_a_sample_publishes_zero_never_nan_reports_once_and_recovers(
    make_harness,
):
    h = make_harness()
    s, forces = h.closed_loop(REST, 0, 300)
    bad = [
        dict(pos=[math.nan, s.theta]),
        dict(vel=[s.x_dot, math.inf]),
        dict(pos=[s.x, -math.inf]),
    ]
    for i, kw in enumerate(bad):
        f = h.exchange(lockstep_stamp_ns(300 + i, DT), s, record=False, **kw)
        assert f == 0.0
    assert all(math.isfinite(f) for f in h.forces)
    st, v = h.wait_diag(lambda d, v: v["invalid_samples"] == "3", "three invalid samples")
    assert st.level == DiagnosticStatus.WARN and "non-finite" in st.message
    assert v["invalid_episodes"] == "1"
    assert h.spin_until(lambda: h.log_lines("invalid joint_states"))
    assert len(h.log_lines("invalid joint_states")) == 1  # once per episode, not per sample
    # recovery: valid samples control again; the 3 ms without a valid state are
    # integrated with their true dt, as the pure loop fed only the valid samples does
    s2 = rk4_step(rk4_step(rk4_step(s, 0.0, DT, PLANT), 0.0, DT, PLANT), 0.0, DT, PLANT)
    f = h.exchange(lockstep_stamp_ns(303, DT), s2)
    loop = ControlLoop(LAWS["apdsmc"]())
    ref, x = [], REST
    for k in range(300):
        ref.append(loop.step(x, lockstep_stamp_ns(k, DT)).force)
        x = rk4_step(x, ref[-1], DT, PLANT)
    assert_same(forces, ref, "before the invalid samples")
    assert f == pytest.approx(loop.step(s2, lockstep_stamp_ns(303, DT)).force, abs=1e-12)
    assert len(h.records) == 301  # invalid samples have no record: they are not steps


def test_bytes_that_are_no_joint_state_are_an_invalid_sample_with_zero_force(make_harness):
    h = make_harness(default_law="pd")
    s = PlantState(0.1, 0.0, 0.0, 0.0)
    assert h.exchange(lockstep_stamp_ns(0, DT), s) != 0.0
    n = len(h.forces)
    h.send(b"\x00\x01\x00\x00" + bytes(7))  # a plain-CDR header, then no JointState
    assert h.spin_until(lambda: len(h.forces) > n), "no command after the broken sample"
    assert h.forces[-1] == 0.0 and h.node.invalid_samples == 1
    assert h.node.last_invalid_reason.startswith("not a readable JointState")
    assert h.exchange(lockstep_stamp_ns(1, DT), s) != 0.0  # and the next sample controls


def test_missing_joint_or_mismatched_lengths_are_rejected_counted_and_named(make_harness):
    h = make_harness(default_law="pd")
    s = PlantState(0.1, 0.0, 0.0, 0.0)
    f_ok = h.exchange(lockstep_stamp_ns(0, DT), s)
    bad = dict(record=False)  # a rejected sample commands 0 N but is no control step
    f = h.exchange(lockstep_stamp_ns(1, DT), s, names=["trolley"], pos=[0.1], vel=[0.0], **bad)
    assert f == 0.0
    assert "missing joint" in h.node.last_invalid_reason
    assert "payload_swing" in h.node.last_invalid_reason  # names expected and received
    f = h.exchange(lockstep_stamp_ns(2, DT), s, pos=[0.1], vel=[0.0, 0.0], **bad)
    assert f == 0.0 and "array lengths" in h.node.last_invalid_reason
    f = h.exchange(lockstep_stamp_ns(3, DT), s, names=["trolley", "boom"], **bad)
    assert f == 0.0 and "boom" in h.node.last_invalid_reason
    assert h.node.invalid_samples == 3 and h.node.invalid_episodes == 1
    # reordered and extra joints are fine: same force as the canonical order
    f_reordered = h.exchange(
        lockstep_stamp_ns(4, DT),
        s,
        names=["payload_swing", "wheel", "trolley"],
        pos=[0.0, 9.0, 0.1],
        vel=[0.0, 9.0, 0.0],
    )
    assert f_ok == f_reordered == pytest.approx(-40.0 * (0.1 - 0.6))
    _, v = h.wait_diag(lambda d, v: v["invalid_samples"] == "3", "three invalid samples")
    assert "expected joints" in v["last_invalid_reason"]


def test_zero_duplicate_and_out_of_order_stamps_produce_no_command(make_harness):
    h = make_harness(laws=TEST_LAWS, default_law="clock")
    for k in range(5):
        h.exchange(lockstep_stamp_ns(k, DT), REST)
    f = h.no_command(
        joint_state(0, REST),  # an unset header
        joint_state(lockstep_stamp_ns(4, DT), REST),  # duplicate
        joint_state(lockstep_stamp_ns(2, DT), REST),  # out of order
        joint_state(lockstep_stamp_ns(4, DT) - 1, REST),  # 1 ns older
        probe=(lockstep_stamp_ns(5, DT), REST),
    )
    assert f == pytest.approx(5.0)  # 1 kN/s * 5 ms: no dt <= 0 ever reached the law
    c = h.node.loop.counters
    assert (c.zero_stamps, c.duplicate_stamps, c.old_stamps) == (1, 1, 2)
    _, v = h.wait_diag(lambda d, v: v["dropped_old_stamps"] == "2", "the dropped stamps")
    assert v["dropped_zero_stamps"] == "1" and v["dropped_duplicate_stamps"] == "1"


def test_a_5_ms_gap_then_a_burst_integrates_the_true_dt_one_command_per_fresh_sample(
    make_harness,
):
    h = make_harness(laws=TEST_LAWS, default_law="clock")
    for k in range(10):
        h.exchange(lockstep_stamp_ns(k, DT), REST)
    nf, nr = len(h.forces), len(h.records)
    burst = [14, 15, 16, 17, 18]  # samples 10..13 never come: a 5 ms gap, then a burst
    for k in burst:
        h.send(joint_state(lockstep_stamp_ns(k, DT), REST))
    assert h.spin_until(lambda: len(h.records) >= nr + len(burst))
    h.spin_for(0.1)
    assert len(h.forces) == nf + len(burst)
    assert h.forces[nf:] == pytest.approx([14.0, 15.0, 16.0, 17.0, 18.0], abs=1e-9)
    dts = [r["dt_s"] for r in h.records[nr:]]
    assert dts == pytest.approx([5e-3, 1e-3, 1e-3, 1e-3, 1e-3], abs=1e-12)
    assert h.node.loop.counters.gaps == 0


def test_stale_input_is_reported_and_the_gap_is_not_integrated_on_resume(make_harness):
    # A long stale_timeout keeps the lock-step exchanges below (whose pace depends on the
    # machine) from counting as stale; the default, 10 ms, is checked in the next test.
    h = make_harness(laws=TEST_LAWS, default_law="clock", overrides={"stale_timeout": 0.5})
    for k in range(10):
        h.exchange(lockstep_stamp_ns(k, DT), REST)
    assert h.forces[-1] == pytest.approx(9.0)
    assert not h.node.watchdog.stale
    st, v = h.wait_diag(lambda d, v: v["stale_input"] == "True", "stale input")
    assert st.level == DiagnosticStatus.WARN and "stale input" in st.message
    assert v["stale_episodes"] == "1"
    assert float(v["last_sample_age_s"]) >= 0.5  # never reported early
    assert h.spin_until(lambda: h.log_lines("stale input"))
    assert len(h.log_lines("stale input")) == 1  # once per episode
    # the plant resumes 2 s later: no wind-up from the gap
    f = h.exchange(lockstep_stamp_ns(2010, DT), REST)
    assert f == pytest.approx(9.0)
    assert not h.node.watchdog.stale
    assert h.exchange(lockstep_stamp_ns(2011, DT), REST) == pytest.approx(10.0)
    assert h.node.loop.counters.gaps == 1
    assert h.spin_until(lambda: h.log_lines("resumed"))
    # ... and stops again: the watchdog was re-armed by the resumed samples
    n = len(h.diags)
    _, v = h.wait_diag(lambda d, v: v["stale_episodes"] == "2", "a second episode", since=n)
    assert float(v["last_sample_age_s"]) >= 0.5
    assert v["gaps_not_integrated"] == "1"


def test_steady_samples_are_never_stale_and_a_live_stale_timeout_applies(make_harness):
    h = make_harness(default_law="pd")
    assert h.get("stale_timeout") == 0.01 and h.node.watchdog.timeout == 0.01
    (res,) = h.set(double("stale_timeout", 0.5))
    assert res.successful, res.reason
    assert h.node.watchdog.timeout == 0.5
    # a sample every ~20 ms for 2 s: four timeouts long, so the watchdog's lazy re-arming
    # (at half the timeout) must keep it quiet
    k, t_end = 0, time.monotonic() + 2.0
    while time.monotonic() < t_end:
        h.exchange(lockstep_stamp_ns(k, 0.02), REST)
        k += 1
        h.spin_for(0.02)
    assert h.node.stale_episodes == 0, h.log_lines("stale input")
    _, v = h.wait_diag(lambda d, v: v["stale_input"] == "True", "stale input after the stop")
    assert float(v["last_sample_age_s"]) >= 0.5 and v["stale_episodes"] == "1"


def test_diagnostics_report_rate_counts_and_state_at_about_1_hz(make_harness):
    h = make_harness(default_law="pd")
    for k in range(50):
        h.exchange(lockstep_stamp_ns(k, DT), REST)
    st, v = h.wait_diag(lambda d, v: v["commands"] == "50", "50 commands")
    for key in (
        "law",
        "target_position_m",
        "max_force_n",
        "control_rate_hz",
        "samples",
        "invalid_samples",
        "dropped_old_stamps",
        "stale_input",
        "saturation_episodes",
        "nonfinite_forces",
    ):
        assert key in v, key
    assert v["law"] == "pd" and v["samples"] == "50" and float(v["control_rate_hz"]) >= 0.0
    assert st.hardware_id == "crane"


def test_a_bad_start_value_is_a_clear_error(ros_context):
    with pytest.raises(StartupError, match=r"cable_length must be >= 0\.05 and <= 20 m, got 0\.0"):
        ControllerNode(
            default_law="pd",
            context=ros_context,
            parameter_overrides=[double("plant.cable_length", 0.0)],
        )
    with pytest.raises(StartupError, match="unknown law 'magic'"):
        ControllerNode(default_law="magic", context=ros_context)


# --- the installed executable ------------------------------------------------------------------


class Remote:
    """The test's side of a controller running as a process."""

    def __init__(self, ctx):
        self.node = Node("controller_process_test", context=ctx)
        self.forces: list[float] = []
        self.pub = self.node.create_publisher(JointState, JOINT_STATES, CONTROL_QOS)
        self.sub = self.node.create_subscription(
            Float64, FORCE_COMMAND, lambda m: self.forces.append(m.data), CONTROL_QOS
        )
        self.ex = make_executor("events", context=ctx)
        self.ex.add_node(self.node)

    def spin_until(self, pred, timeout):
        return spin_until(self.ex, pred, timeout, step=0.005)

    def connect(self, proc):
        ok = self.spin_until(
            lambda: (
                (self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0)
                or not proc.alive()
            ),
            START_TIMEOUT,
        )
        assert ok and proc.alive(), f"controller did not come up:\n{proc.output()}"

    def first_force(self, stamp_ns, s: PlantState, timeout=REPLY_TIMEOUT) -> float:
        """Publish the sample until its force arrives: a message sent before the
        controller's subscription matched ours is lost, and a repeat is a duplicate
        stamp, which the controller drops, so exactly one force comes back."""
        msg = joint_state(stamp_ns, s)
        deadline = time.monotonic() + timeout
        while not self.forces and time.monotonic() < deadline:
            self.pub.publish(msg)
            self.spin_until(lambda: self.forces, 0.05)
        assert len(self.forces) == 1, self.forces
        return self.forces[0]

    def law(self):
        client = AsyncParameterClient(self.node, NODE_NAME)
        assert client.wait_for_services(timeout_sec=START_TIMEOUT)
        fut = client.get_parameters(["law"])
        assert self.spin_until(fut.done, REPLY_TIMEOUT)
        return parameter_value_to_python(fut.result().values[0])

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


@needs_apdsmc
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_apdsmc_executable_stops_on_a_signal_exit_0_last_force_zero(
    start_node, ros_context, sig
):
    proc = start_node("crane_control", "apdsmc")
    r = Remote(ros_context)
    try:
        r.connect(proc)
        assert r.law() == "apdsmc"  # the apdsmc executable's default law
        s = rk4_step(REST, r.first_force(lockstep_stamp_ns(0, DT), REST), DT, PLANT)
        for k in range(1, 300):
            n = len(r.forces)
            r.pub.publish(joint_state(lockstep_stamp_ns(k, DT), s))
            assert r.spin_until(lambda n=n: len(r.forces) > n, REPLY_TIMEOUT), proc.output()
            s = rk4_step(s, r.forces[-1], DT, PLANT)
        assert abs(r.forces[-1]) > 1.0  # it is pushing towards p_d
        n = len(r.forces)
        proc.signal(sig)
        assert r.spin_until(lambda: not proc.alive(), 5.0), "still running 5 s after the signal"
        r.spin_until(lambda: False, 0.3)  # anything in flight arrives
        assert proc.wait(1.0) == 0, proc.output()
        assert len(r.forces) == n + 1 and r.forces[-1] == 0.0, r.forces[n - 2 :]
    finally:
        r.close()


def test_the_controller_executable_takes_its_law_from_the_parameter(start_node, ros_context):
    proc = start_node("crane_control", "controller", "-p", "law:=pd")
    r = Remote(ros_context)
    try:
        r.connect(proc)
        assert r.law() == "pd"
        f = r.first_force(lockstep_stamp_ns(0, DT), REST)
        assert f == pytest.approx(40.0 * 0.6)  # pd: -k_p (x - p_d)
    finally:
        r.close()


def test_a_bad_start_parameter_exits_2_with_the_reason(start_node):
    proc = start_node("crane_control", "controller", "-p", "plant.cable_length:=0.0")
    assert proc.wait(START_TIMEOUT) == 2
    assert "cable_length must be >= 0.05 and <= 20 m, got 0.0" in proc.output()
