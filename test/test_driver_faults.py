"""The fault table end to end: every fault of the driver, one after the other on one running
``fake_testbed`` <-> ``driver`` rig, as an operator meets them: zero force at once, latched
and reported, ``~/reset`` refused while the cause is present, cleared, armed again, driving.

One rig for the table (the file's own): the fault tests share it, in the table's order, and
each ends where the next begins (armed, 3 N applied). Timing bounds as in
``test_driver_node.py``; how soon the force is zero is measured by
``scripts/measure_driver_failsafe``, not asserted here.
"""

from __future__ import annotations

import math
import os
import time

import pytest
from test_driver_node import build_rig, close_rig, wait_for

from helpers import NodeProcess, executable

pytestmark = [pytest.mark.node, pytest.mark.timeout(90)]

DRIVE_N = 3.0  # below the rail's Coulomb friction (4.4 N): the trolley creeps, ~8 mm/s


@pytest.fixture(scope="module")
def table_rig(tmp_path_factory):
    """Board emulator, driver (configured, inactive) and the test's harness, for the file,
    on a domain of their own: a driver that an earlier file of this worker stopped or
    killed stays on the session's graph for seconds (a killed one about 20 s), with the
    same node and service names as this one."""
    import rclpy
    from rclpy.context import Context

    from crane_msgs_py.runtime.domain import TEST_DOMAINS, claim_free_domain, release

    domain = claim_free_domain(TEST_DOMAINS)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    tmp = tmp_path_factory.mktemp("fault_table")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    made: list = []

    def start_driver(*args: str) -> NodeProcess:
        argv = [str(executable("crane_control", "driver")), "--ros-args", *args]
        made.append(NodeProcess(argv, tmp / "driver.log", env))
        return made[-1]

    try:
        r = build_rig(tmp, made, start_driver, ctx)
        r.arm_and_drive(DRIVE_N)
        yield r
    finally:
        close_rig(made)
        ctx.try_shutdown()
        release(domain)


def _set(attr, value):
    def act(r):
        setattr(r.h, attr, value)

    return act


def _tighten_max_swing(r):
    ok, why = r.h.set_param("max_swing", 0.05)
    assert ok, why


FAULTS = {
    # name: (prepare, trigger, clear before reset, reset refused while present)
    "command_timeout": (None, _set("force", None), _set("force", DRIVE_N), False),
    "non_finite_command": (None, lambda r: r.h.publish(math.nan), None, False),
    "device_timeout": (None, lambda r: r.tb.control("silence 4.0"), None, True),
    "emergency_stop": (
        None, lambda r: r.tb.control("estop 1"), lambda r: r.tb.control("estop 0"), True
    ),
    "emergency_stop_service": (None, lambda r: r.h.call("emergency_stop"), None, False),
    "amplifier_fault": (
        None, lambda r: r.tb.control("amp_fault 1"), lambda r: r.tb.control("amp_fault 0"),
        True,
    ),
    "limit_switch_left": (
        None, lambda r: r.tb.control("limit left 1"),
        lambda r: r.tb.control("limit left auto"), True,
    ),
    "device_disarmed": (None, lambda r: r.tb.control("disarm"), None, False),
    "max_swing": (  # last: the kicked payload swings on
        _tighten_max_swing,
        lambda r: r.tb.control("kick 0.6"),
        lambda r: r.h.set_param("max_swing", 0.35),
        False,
    ),
}  # fmt: skip

WATCHDOGS = ("command_timeout", "non_finite_command", "device_timeout")


@pytest.mark.parametrize("fault", list(FAULTS))
def test_every_fault_ends_in_zero_force_and_a_latched_reported_fault(table_rig, fault):
    prepare, trigger, clear, persists = FAULTS[fault]
    r = table_rig
    r.wait_applied(DRIVE_N)  # where the previous fault left it (or the fixture)
    if prepare is not None:
        prepare(r)
    trips = int(r.h.fresh_diag()["watchdog_trips"])

    t_trigger = time.monotonic()
    trigger(r)
    r.wait_applied(0.0, timeout=5.0)
    first_zero = r.tb.first_zero_after(t_trigger, timeout=10.0)
    diag = r.wait_fault(fault)
    assert r.h.diag_level == 2  # ERROR
    assert fault in diag["fault_reasons"]
    assert int(diag["watchdog_trips"]) == trips + (fault in WATCHDOGS)

    # Latched: a controller publishing again does not bring the force back.
    r.h.force = DRIVE_N
    time.sleep(0.4)
    after = [row for row in r.tb.rows() if row["t_mono_s"] >= first_zero["t_mono_s"]]
    assert len(after) > 300 and all(row["force_applied_n"] == 0.0 for row in after)
    assert not r.tb.status()["armed"]
    ok, msg = r.h.call("arm")
    assert not ok and "reset" in msg

    if persists:
        ok, msg = r.h.call("reset")
        assert not ok and "cannot reset" in msg
    if clear:
        clear(r)
    assert wait_for(lambda: r.h.call("reset")[0], 8.0, 0.1), r.h.call("reset")[1]
    assert r.applied() == 0.0  # reset never re-arms
    assert r.h.fresh_diag()["mode"] == "disarmed"
    time.sleep(0.1)
    ok, msg = r.h.call("arm")  # still active: ~/arm arms again
    assert ok, msg
    r.wait_applied(DRIVE_N)
