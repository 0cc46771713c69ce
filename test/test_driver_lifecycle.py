"""``crane_driver`` as a lifecycle node, driven through ``~/change_state`` and ``~/get_state``
(what ``ros2 lifecycle set /crane_driver configure`` calls) against ``fake_testbed``: the
states, what the board gets in each, the services against the transitions, and a
``configure`` that fails (docs/driver.md, "Life cycle"). The pure rules are tested in
test_driver_core.py-style unit tests at the end."""

from __future__ import annotations

import time

import pytest
from test_driver_node import TEST_TIMEOUTS, Harness, Testbed, wait_for

from crane_control.driver_config import DriverConfig
from crane_control.driver_lifecycle import (
    SERVICE_STATES,
    calibration_problem,
    service_refusal,
)


def _start(tmp_path, start_node, ros_context, *driver: str):
    tb = Testbed(tmp_path, (), False)
    link = ("-p", "transport:=udp", "-p", f"udp_port:={tb.info['udp_port']}")
    drv = start_node("crane_control", "driver", *link, *TEST_TIMEOUTS, *driver)
    h = Harness(ros_context, listen=True)
    return tb, drv, h


@pytest.mark.node
@pytest.mark.timeout(120)
def test_the_driver_walks_its_life_cycle_and_the_board_sees_each_state(
    tmp_path, start_node, ros_context
):
    tb, drv, h = _start(tmp_path, start_node, ros_context)
    try:
        lc = h.lc
        assert lc.get_state() == "unconfigured"
        time.sleep(0.5)
        assert h.n_samples == 0 and tb.status()["commands"] == 0  # no link yet
        assert not h.call("arm")[0] and not h.call("reset")[0]

        h.force = 4.0  # a controller commanding 4 N throughout
        assert lc.change("configure"), drv.output()
        assert lc.get_state() == "inactive"
        n = h.n_samples
        assert wait_for(lambda: h.n_samples > n + 300, 10.0), "no joint_states while inactive"
        ok, msg = h.call("arm")
        assert not ok and "activate" in msg
        assert tb.status()["max_abs_command"] == 0.0 and not tb.status()["armed"]

        assert lc.change("activate"), drv.output()  # activating arms
        assert lc.get_state() == "active"
        assert wait_for(lambda: abs(tb.status()["applied_force"] - 4.0) < 1e-3, 5.0)

        t0 = time.monotonic()
        assert lc.change("deactivate")
        first_zero = tb.first_zero_after(t0, timeout=5.0)
        assert first_zero["t_mono_s"] - t0 < 2.0  # at once (a loose bound: a loaded VM)
        assert wait_for(lambda: not tb.status()["armed"], 5.0)
        assert lc.get_state() == "inactive"
        time.sleep(0.3)
        assert tb.status()["applied_force"] == 0.0

        assert lc.change("activate") and lc.change("cleanup") is False  # active: no cleanup
        assert lc.change("deactivate") and lc.change("cleanup")
        assert lc.get_state() == "unconfigured"
        assert wait_for(lambda: not tb.status()["armed"], 5.0)
        n = h.n_samples
        time.sleep(0.5)
        assert h.n_samples - n < 5  # the link is closed: no more joint_states

        assert lc.change("configure") and lc.change("activate")
        assert wait_for(lambda: abs(tb.status()["applied_force"] - 4.0) < 1e-3, 5.0)
        assert lc.change("shutdown")  # from active
        assert wait_for(lambda: tb.status()["applied_force"] == 0.0, 5.0)
        assert not tb.status()["host_timeout"]  # zeroed by the driver, not the board
        assert drv.wait(15.0) == 0  # finalized: the process ends
    finally:
        h.close()
        tb.stop()


@pytest.mark.node
@pytest.mark.timeout(60)
def test_a_wrong_calibration_fails_configure_with_the_reason_and_stays_unconfigured(
    tmp_path, start_node, ros_context
):
    tb, drv, h = _start(tmp_path, start_node, ros_context, "-p", "trolley_zero_counts:=-500000")
    try:
        assert not h.lc.change("configure")
        assert h.lc.get_state() == "unconfigured"
        assert wait_for(lambda: "calibration puts the trolley at x = +5.0" in drv.output(), 5.0)
        assert h.fresh_diag()["last_transition"].startswith("configure refused: calibration")
        assert h.set_param("trolley_zero_counts", 0)[0]  # fixed while unconfigured
        assert h.lc.change("configure"), drv.output()[-3000:]  # the driver says why
        assert h.lc.get_state() == "inactive"
    finally:
        h.close()
        tb.stop()


# --- the pure rules (unit) -----------------------------------------------------------------


@pytest.mark.unit
def test_arm_acts_only_while_active_and_the_others_once_configured():
    assert SERVICE_STATES["arm"] == ("active",)
    for name in SERVICE_STATES:
        assert service_refusal(name, "active") == ""
        assert service_refusal(name, "unconfigured") != ""
        assert service_refusal(name, "finalized") != ""
    assert "activate" in service_refusal("arm", "inactive")
    assert service_refusal("disarm", "inactive") == ""


@pytest.mark.unit
def test_the_calibration_check_wants_a_frame_and_a_trolley_on_the_rail():
    from crane_control.driver_calibration import Sample

    c = DriverConfig()
    assert "no STATE frame" in calibration_problem(c, None)
    assert calibration_problem(c, Sample(0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0)) == ""
    assert "outside the rail" in calibration_problem(c, Sample(0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0))
    nan = float("nan")
    assert "non-finite" in calibration_problem(c, Sample(0, 0.0, nan, 0.0, 0.0, 0.0, 0.0))
