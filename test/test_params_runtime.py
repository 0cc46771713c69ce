"""Parameters on live nodes: each node refuses the names it does not declare, the in-process
bringup still takes a -p without node prefix, the pure name lists of crane_control.paramfiles
are what the nodes really declare, and the simulator and the logger declare their schemas
(the controller's: test_controller_node)."""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from crane_control.controller_node import ControllerNode
from crane_control.csvlog.settings import SCHEMA as LOGGER_SCHEMA
from crane_control.driver_node import DriverNode
from crane_control.logger_node import CraneLogger
from crane_control.paramfiles import node_parameters
from crane_msgs_py.runtime.executor import StartupError
from crane_msgs_py.runtime.paramnames import RCLPY_PARAMETERS
from crane_msgs_py.runtime.params import (
    declared,
    descriptor,
    overrides,
    shared_start,
    unknown_overrides,
    value_of,
)
from crane_sim.settings import SCHEMA as SIM_SCHEMA
from crane_sim.sim_node import CraneSimNode

pytestmark = [pytest.mark.node, pytest.mark.timeout(120)]

START_TIMEOUT = 30.0  # [s] a node process starting on a loaded machine


@pytest.fixture
def context_with_args():
    """An rclpy context initialised with the given command line, shut down afterwards."""
    made: list[Context] = []

    def _make(*ros_args: str) -> Context:
        ctx = Context()
        rclpy.init(args=["test", "--ros-args", *ros_args] if ros_args else None, context=ctx)
        made.append(ctx)
        return ctx

    yield _make
    for ctx in made:
        ctx.try_shutdown()


def test_rclpy_declares_exactly_the_builtins_the_pure_checker_knows(ros_context):
    n = Node("bare_node_for_builtins", context=ros_context)
    try:
        assert declared(n) == RCLPY_PARAMETERS
    finally:
        n.destroy_node()


def test_overrides_hold_the_nodes_own_wildcard_and_unprefixed_values(context_with_args):
    ctx = context_with_args("-p", "a:=1.0", "-p", "one:b:=2.0", "-p", "other:c:=3.0")
    n = Node("one", context=ctx)
    try:
        assert {k: p.value for k, p in overrides(n).items()} == {"a": 1.0, "b": 2.0}
    finally:
        n.destroy_node()


def test_a_prefixed_typo_is_refused_and_a_shared_unprefixed_value_accepted(context_with_args):
    ctx = context_with_args("-p", "duration:=2.0", "-p", "two:modee:=x")
    one = Node("one", context=ctx)
    two = Node("two", context=ctx)
    try:
        one.declare_parameter("duration", 0.0)
        two.declare_parameter("mode", "")
        # alone, each node refuses what it does not declare
        assert unknown_overrides([two]) == [
            "unknown parameter 'duration' for two",
            "unknown parameter 'modee' for two (did you mean 'mode'?)",
        ]
        # together, the unprefixed value that reached both is the other node's
        assert unknown_overrides([one, two]) == [
            "unknown parameter 'modee' for two (did you mean 'mode'?)"
        ]
    finally:
        one.destroy_node()
        two.destroy_node()


def test_each_suite_node_refuses_an_undeclared_start_value_with_the_closest_name(
    context_with_args, tmp_path
):
    ctx = context_with_args(
        "-p", "crane_sim:payload_mas:=3.0", "-p", "crane_logger:durration:=1.0"
    )
    with pytest.raises(StartupError, match=r"^unknown parameter 'payload_mas' for crane_sim "):
        CraneSimNode(context=ctx)
    out = tmp_path / "run"
    with pytest.raises(StartupError, match=r"did you mean 'duration'\?\)$"):
        CraneLogger(context=ctx, parameter_overrides=[Parameter("output_dir", value=str(out))])
    assert not out.exists()  # refused before the run folder was created
    # in a shared start the check is left to the caller, who sees every node
    with shared_start(True):
        sim = CraneSimNode(context=ctx)
    try:
        assert unknown_overrides([sim]) == [
            "unknown parameter 'payload_mas' for crane_sim (did you mean 'payload_mass'?)"
        ]
    finally:
        sim.destroy_node()


def test_the_pure_name_lists_are_what_each_live_node_declares(ros_context, tmp_path):
    expected = node_parameters()
    master, slave = os.openpty()  # a private serial link for the driver, nobody else's
    try:
        nodes = {
            "crane_sim": lambda: CraneSimNode(context=ros_context),
            "crane_controller": lambda: ControllerNode(context=ros_context),
            "crane_logger": lambda: CraneLogger(
                context=ros_context,
                parameter_overrides=[Parameter("output_dir", value=str(tmp_path / "run"))],
            ),
            "crane_driver": lambda: DriverNode(
                context=ros_context,
                parameter_overrides=[
                    Parameter("serial_port", value=os.ttyname(slave)),
                    Parameter("realtime_priority", value=0),
                ],
            ),
        }
        assert set(nodes) == set(expected)
        for name, make in nodes.items():
            n = make()
            try:
                assert n.get_name() == name
                assert declared(n) == expected[name], name
            finally:
                hook = getattr(n, "on_shutdown", None)
                if hook is not None:
                    hook()
                n.destroy_node()
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("node", ["crane_sim", "crane_logger"])
def test_every_declared_parameter_is_the_schemas_with_its_descriptor_and_default(
    ros_context, tmp_path, monkeypatch, node
):
    monkeypatch.chdir(tmp_path)  # the logger's default run folder: runs/<date-time> here
    if node == "crane_sim":
        n, schema = CraneSimNode(context=ros_context), SIM_SCHEMA
    else:
        n, schema = CraneLogger(context=ros_context), LOGGER_SCHEMA
    try:
        assert declared(n) - RCLPY_PARAMETERS == {p.name for p in schema}
        for p in schema:
            assert n.describe_parameter(p.name) == descriptor(p), p.name
            value = value_of(n.get_parameter(p.name))
            assert value == p.default and type(value) is type(p.default), p.name
    finally:
        n.on_shutdown()
        n.destroy_node()


def test_the_bringups_logger_flushes_every_10_ms_unless_its_params_say_otherwise(
    ros_context, context_with_args, tmp_path
):
    from crane_control.bringup import FLUSH_PERIOD_S

    out = [Parameter("output_dir", value=str(tmp_path / "a"))]
    own = CraneLogger(context=ros_context, parameter_overrides=out, flush_period=FLUSH_PERIOD_S)
    ctx = context_with_args("-p", "crane_logger:flush_period:=0.5")
    told = CraneLogger(
        context=ctx,
        parameter_overrides=[Parameter("output_dir", value=str(tmp_path / "b"))],
        flush_period=FLUSH_PERIOD_S,
    )
    try:
        assert own.get_parameter("flush_period").value == FLUSH_PERIOD_S
        assert own.event_latency_ns == 10_000_000  # its drains follow
        assert told.get_parameter("flush_period").value == 0.5
    finally:
        for n in (own, told):
            n.on_shutdown()
            n.destroy_node()


def test_the_bringups_plant_starts_only_once_the_logger_has_its_parameter_snapshot(
    ros_context, tmp_path, monkeypatch
):
    import time

    from crane_control import bringup
    from crane_msgs_py.runtime.executor import make_executor

    out = [Parameter("output_dir", value=str(tmp_path / "run")),
           Parameter("snapshot_timeout", value=0.3)]  # fmt: skip
    monkeypatch.setattr(bringup, "CraneLogger", lambda **k: CraneLogger(
        context=ros_context, parameter_overrides=out, **k))  # fmt: skip
    monkeypatch.setattr(bringup, "CraneSimNode", lambda: CraneSimNode(context=ros_context))
    make_logger, _controller, make_plant = bringup.factories()
    logger, plant = make_logger(), make_plant()
    pace = plant.take_pacing()
    ex = make_executor(context=ros_context)
    ex.add_node(logger)
    try:
        for _ in range(50):  # 50 ms of turns: the snapshot still waits for its nodes
            pace(time.monotonic_ns())
            time.sleep(0.001)
        assert not logger.snapshot_written and plant.timing.samples == 0
        end = time.monotonic() + 10.0
        while not logger.snapshot_written and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)  # until its snapshot_timeout
        assert logger.snapshot_written
        for _ in range(50):
            pace(time.monotonic_ns())
            time.sleep(0.001)
        assert plant.timing.samples > 0  # now it steps
    finally:
        ex.shutdown()
        logger.on_shutdown()
        for n in (plant, logger):
            n.destroy_node()


@pytest.mark.parametrize(
    "package, executable, extra, text, words",
    [
        (
            "crane_control",
            "controller",
            (),
            "crane_controller:\n  ros__parameters:\n    apdsmc:\n      k_pp: 40.0\n",
            "unknown parameter 'apdsmc.k_pp' for crane_controller (did you mean 'apdsmc.k_p'?)",
        ),
        (
            "crane_sim",
            "sim",
            ("-p", "mode:=lockstep"),  # would wait for a controller, not step
            "crane_sim:\n  ros__parameters:\n    payload_mas: 3.0\n",
            "unknown parameter 'payload_mas' for crane_sim (did you mean 'payload_mass'?)",
        ),
    ],
    ids=["controller", "sim"],
)
def test_a_node_started_with_a_typo_in_its_params_file_exits_2_naming_the_closest(
    start_node, tmp_path, package, executable, extra, text, words
):
    f = tmp_path / "typo.yaml"
    f.write_text(text)
    proc = start_node(package, executable, "--params-file", str(f), *extra)
    assert proc.wait(START_TIMEOUT) == 2, proc.output()
    out = proc.output()
    assert f"error: {words}" in out and "Traceback" not in out, out
