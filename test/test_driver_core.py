"""The driver's pure core: calibration, velocity, the arm state machine, watchdogs, limits.
Time is plain floats, so every rule is checked to the microsecond without ROS. (The velocity
filter and the board clock alone: test_driver_calibration.py; the parameter table alone:
test_driver_config.py.)"""

from __future__ import annotations

import math
import random

import pytest

from crane_control.driver_config import DriverConfig
from crane_control.driver_core import ARM_CONFIRM_TIMEOUT, ARM_RETRY_INTERVAL, DriverCore
from crane_control.driver_faults import Fault, Mode
from crane_sim.testbed_protocol import DeviceState, Status

ARMED = int(Status.ARMED)
T0_NS = 1_700_000_000 * 10**9  # host clock: an epoch-sized stamp, as in real runs


class Rig:
    """A board feeding the core one frame per millisecond, and a controller."""

    def __init__(self, **cfg) -> None:
        self.core = DriverCore(DriverConfig(**cfg), 0.0)
        self.t = 0.0  # [s] host monotonic
        self.us = 0  # board clock
        self.trolley = 0
        self.swing = 0
        self.status = 0
        self.applied = 0.0

    def frame(self, dt: float = 1e-3, **kw):
        self.t += dt
        self.us += round(dt * 1e6)
        for k, v in kw.items():
            setattr(self, k, v)
        st = DeviceState(self.us, self.trolley, self.swing, self.applied, 0, self.status)
        return self.core.on_device_state(st, self.t, T0_NS + round(self.t * 1e9))

    def command(self, force: float) -> None:
        self.core.on_force_command(force, self.t)

    def run(self, seconds: float, force: float | None = None) -> list[float]:
        """Frames (and commands, if given) for ``seconds``; the outputs sent each period."""
        out = []
        for _ in range(round(seconds / 1e-3)):
            self.frame()
            if force is not None:
                self.command(force)
            out.append(self.core.output(self.t))
        return out

    def arm(self, force: float = 5.0) -> None:
        self.run(0.005, force)
        ok, msg = self.core.arm(self.t)
        assert ok, msg
        assert self.core.mode is Mode.ARMING
        assert self.core.device_arm_request(self.t) is True
        self.status |= ARMED
        self.frame()
        self.command(force)
        assert self.core.mode is Mode.ARMED


# --- calibration --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "cfg, trolley, swing, x, theta",
    [
        ({}, 60000, 0, 0.6, 0.0),
        ({}, -5000, 1304, -0.05, 1304 / (16384 / (2 * math.pi))),
        ({"counts_per_metre": 2000.0, "trolley_zero_counts": 1000}, 2200, 0, 0.6, 0.0),
        ({"trolley_sign": -1, "trolley_zero_counts": 50000}, -10000, 0, 0.6, 0.0),
        ({"counts_per_radian": 1e3, "swing_zero_counts": -300, "swing_sign": -1}, 0, -400, 0, 0.1),
        ({"trolley_zero_counts": 2**31 - 1}, 2**31 - 1, 0, 0.0, 0.0),
    ],
)  # fmt: skip
def test_counts_become_si_through_scale_zero_and_sign(cfg, trolley, swing, x, theta):
    rig = Rig(**cfg)
    s = rig.frame(trolley=trolley, swing=swing)
    assert s.x == pytest.approx(x, abs=1e-12)
    assert s.theta == pytest.approx(theta, abs=1e-12)


def test_force_sign_flips_the_wire_force_and_the_reported_force():
    rig = Rig(force_sign=-1, max_slew=1e7)
    rig.arm(force=4.0)
    rig.applied = -4.0  # the board applies what it was sent, in its own sign
    s = rig.frame()
    assert rig.core.wire_force(rig.t) == pytest.approx(-4.0)
    assert s.force == pytest.approx(4.0)


# --- velocity -----------------------------------------------------------------------------


def test_velocity_of_a_quantised_encoder_tracks_a_constant_speed():
    rig = Rig()
    speeds = []
    for k in range(1, 600):
        s = rig.frame(trolley=round(0.2 * k * 1e-3 * 100000), swing=round(0.1 * k * 1e-3 * 2607.6))
        if k > 200:
            speeds.append((s.x_dot, s.theta_dot))
    assert max(abs(v - 0.2) for v, _ in speeds) < 0.005  # [m/s], 1 count = 10 µm
    # [rad/s]: 1 count = 0.38 mrad arrives every 3.8 ms, a ripple the filter leaves at ~0.02
    assert max(abs(w - 0.1) for _, w in speeds) < 0.03


def test_velocity_uses_the_board_clock_not_the_arrival_time():
    rig = Rig()
    for k in range(1, 300):
        rig.t += random.Random(k).uniform(0.0, 0.004)  # host jitter: arrivals bunch up
        s = rig.frame(dt=1e-3, trolley=round(0.25 * k * 1e-3 * 100000))
    assert s.x_dot == pytest.approx(0.25, abs=0.003)


# --- the board clock ------------------------------------------------------------------------


def test_a_board_clock_jumping_back_is_a_restart():
    rig = Rig()
    for _ in range(10):
        rig.frame(trolley=rig.trolley + 100)
    rig.us = 0
    s = rig.frame(trolley=rig.trolley + 100)
    assert rig.core.counters.device_restarts == 1
    assert s.x_dot == 0.0 and s.device_time == 0.0


# --- disarmed means zero --------------------------------------------------------------------


def test_a_driver_that_was_never_armed_sends_zero_whatever_happens():
    rig = Rig()
    rng = random.Random(1)
    for _ in range(3000):
        r = rng.random()
        if r < 0.6:
            rig.frame(trolley=rng.randrange(-(10**6), 10**6), status=rng.choice([0, 0, ARMED]))
        elif r < 0.9:
            rig.command(rng.choice([rng.uniform(-500, 500), math.nan, math.inf, 0.0]))
        else:
            rig.t += rng.uniform(0, 0.1)
            rig.core.tick(rig.t)
        assert rig.core.output(rig.t) == 0.0
        assert rig.core.device_arm_request(rig.t) is not True
    assert rig.core.mode is Mode.DISARMED


def test_a_board_reporting_armed_to_a_disarmed_driver_is_told_to_disarm():
    rig = Rig()
    rig.frame(status=ARMED)
    assert rig.core.device_arm_request(rig.t) is False
    rig.frame()
    assert rig.core.device_arm_request(rig.t) is None  # rate-limited
    rig.frame(dt=ARM_RETRY_INTERVAL)
    assert rig.core.device_arm_request(rig.t) is False


# --- arming ---------------------------------------------------------------------------------


def _no_frame(rig):
    pass


def _stale_frames(rig):
    rig.run(0.01, 1.0)
    rig.t += 0.06
    rig.command(1.0)


def _no_command(rig):
    rig.run(0.01)


def _stale_command(rig):
    rig.run(0.01, 1.0)
    rig.run(0.03)


def _swinging(rig):
    rig.run(0.01, 1.0)
    rig.frame(swing=round(0.4 * 2607.6))
    rig.command(1.0)


def _nan_command(rig):
    rig.run(0.01, 1.0)
    rig.run(0.03)
    rig.command(math.nan)


@pytest.mark.parametrize(
    "setup, reason",
    [
        (_no_frame, "no device frame received"),
        (_stale_frames, "stale"),
        (_no_command, "start the controller before arming"),
        (_stale_command, "no force_command in the last 20 ms"),
        (_nan_command, "no force_command in the last 20 ms"),
        (_swinging, "max_swing"),
    ],
)
def test_arm_is_refused_without_fresh_valid_state_and_command(setup, reason):
    rig = Rig()
    setup(rig)
    ok, msg = rig.core.arm(rig.t)
    assert not ok and reason in msg
    assert rig.core.mode is not Mode.ARMING and rig.core.output(rig.t) == 0.0


def test_arming_waits_for_the_board_then_force_follows_the_command_through_the_slew_limit():
    rig = Rig(max_slew=1000.0)
    rig.run(0.005, 8.0)
    assert rig.core.arm(rig.t)[0]
    assert rig.core.device_arm_request(rig.t) is True
    assert rig.run(0.003, 8.0) == [0.0, 0.0, 0.0]  # ARMING: still 0 N
    assert rig.core.mode is Mode.ARMING
    rig.status = ARMED
    out = rig.run(0.012, 8.0)
    assert rig.core.mode is Mode.ARMED
    # The ramp starts at the confirming frame: 1000 N/s, one period apart.
    assert out[:4] == pytest.approx([0.0, 1.0, 2.0, 3.0])
    assert out[-1] == pytest.approx(8.0)


def test_arm_not_confirmed_by_the_board_is_a_fault():
    rig = Rig()
    rig.run(0.005, 1.0)
    assert rig.core.arm(rig.t)[0]
    rig.run(ARM_CONFIRM_TIMEOUT + 0.01, 1.0)
    assert Fault.ARM_NOT_CONFIRMED in rig.core.faults
    assert rig.core.mode is Mode.FAULT


def test_a_killed_controller_gives_0_n_at_command_timeout_and_the_latch_at_the_grace_end():
    rig = Rig(command_timeout=0.02, command_grace=0.5, device_timeout=1.0, max_slew=1e7)
    assert rig.core.watchdog_deadline() == math.inf  # disarmed: nothing to watch
    rig.arm(force=5.0)
    rig.run(0.003, 5.0)
    assert rig.core.output(rig.t) == 5.0
    rig.core.take_zero_request()
    last = rig.t
    rig.run(0.003)  # frames go on, the controller has died
    deadline = rig.core.watchdog_deadline()
    assert deadline == pytest.approx(last + 0.02)
    rig.core.tick(deadline - 1e-6)
    assert rig.core.output(deadline - 1e-6) == 5.0
    rig.core.tick(deadline + 1e-6)  # the device thread wakes here, not a read wait later
    assert rig.core.take_zero_request() is True  # the node sends 0 N at once
    assert rig.core.output(deadline + 1e-6) == 0.0
    assert rig.core.mode is Mode.ARMED and not rig.core.faults
    latch = rig.core.watchdog_deadline()  # the device thread's next wake-up
    assert latch == pytest.approx(last + 0.52)
    rig.core.tick(latch - 1e-6)
    assert rig.core.mode is Mode.ARMED and rig.core.output(latch - 1e-6) == 0.0
    rig.core.tick(latch + 1e-6)
    assert Fault.COMMAND_TIMEOUT in rig.core.faults and rig.core.mode is Mode.FAULT
    assert rig.core.device_arm_request(latch + 1e-6) is False  # DISARM to the board


def test_the_watchdog_deadline_follows_a_silent_board_when_it_comes_first():
    rig = Rig(command_timeout=0.5, device_timeout=0.05)
    rig.arm()
    last_frame = rig.t
    rig.command(1.0)
    assert rig.core.watchdog_deadline() == pytest.approx(last_frame + 0.05)


# --- every fault: zero at once, latched, reported, cleared only by reset ---------------------


def _stop_commands(rig):
    c = rig.core.config
    rig.run(c.command_timeout + c.command_grace + 0.01)


def _send_nan(rig):
    rig.command(math.nan)


def _silence_board(rig):
    rig.t += 0.051
    rig.core.tick(rig.t)


def _estop_button(rig):
    rig.frame(status=rig.status | Status.ESTOP)


def _amp_fault(rig):
    rig.frame(status=rig.status | Status.AMP_FAULT)


def _left_switch(rig):
    rig.frame(status=rig.status | Status.LIMIT_LEFT)


def _right_switch(rig):
    rig.frame(status=rig.status | Status.LIMIT_RIGHT)


def _board_disarms(rig):
    rig.frame(status=int(Status.HOST_TIMEOUT))


def _big_swing(rig):
    rig.frame(swing=round(0.36 * 2607.6))


def _estop_service(rig):
    rig.core.emergency_stop(rig.t)


def _clear_status(rig):
    rig.frame(status=0)
    rig.frame()


FAULT_CASES = [
    (_stop_commands, Fault.COMMAND_TIMEOUT, True, None),
    (_send_nan, Fault.NON_FINITE_COMMAND, True, None),
    (_silence_board, Fault.DEVICE_TIMEOUT, True, "no fresh device frames"),
    (_estop_button, Fault.EMERGENCY_STOP, False, "emergency stop still pressed"),
    (_amp_fault, Fault.AMPLIFIER_FAULT, False, "amplifier fault still reported"),
    (_left_switch, Fault.LIMIT_SWITCH_LEFT, False, "x-min end switch still pressed"),
    (_right_switch, Fault.LIMIT_SWITCH_RIGHT, False, "x-max end switch still pressed"),
    (_board_disarms, Fault.DEVICE_DISARMED, False, None),
    (_big_swing, Fault.MAX_SWING, False, None),
    (_estop_service, Fault.EMERGENCY_STOP_SERVICE, False, None),
]


@pytest.mark.parametrize(
    "trigger, fault, watchdog, persists", FAULT_CASES, ids=[c[1].value for c in FAULT_CASES]
)
def test_every_fault_zeroes_the_force_at_once_latches_and_needs_a_reset(
    trigger, fault, watchdog, persists
):
    rig = Rig(max_slew=100.0)  # slow slew: the drop to 0 N must not follow it
    rig.arm(force=5.0)
    rig.run(0.1, 5.0)
    assert rig.core.out == pytest.approx(5.0)
    rig.core.take_zero_request()

    trigger(rig)
    c = rig.core
    assert c.mode is Mode.FAULT
    assert fault in c.faults and c.faults[fault].reason
    assert fault.value in c.fault_names()
    assert c.output(rig.t) == 0.0
    assert c.take_zero_request() is True  # the node sends 0 N right away
    if ARMED & rig.status:  # a board that still reports ARMED is sent DISARM
        assert c.device_arm_request(rig.t) is False
    assert c.counters.watchdog_trips == (1 if watchdog else 0)
    assert any(e.startswith(f"FAULT {fault.value}") for e in c.drain_events())

    # Latched: fresh valid commands and frames do not bring the force back.
    rig.status &= ~ARMED
    if persists is None or fault is Fault.DEVICE_TIMEOUT:
        assert max(abs(f) for f in rig.run(0.05, 5.0)) == 0.0
        assert c.mode is Mode.FAULT
    ok, msg = c.arm(rig.t)
    assert not ok and "reset" in msg

    if persists:
        if fault is not Fault.DEVICE_TIMEOUT:
            rig.frame()
        else:
            rig.t += 0.1
        ok, msg = c.reset(rig.t)
        assert not ok and persists in msg
        assert c.mode is Mode.FAULT
        _clear_status(rig)
    if fault is Fault.MAX_SWING:
        rig.frame(swing=0)
    ok, msg = c.reset(rig.t)
    assert ok, msg
    assert c.mode is Mode.DISARMED and not c.faults
    assert max(abs(f) for f in rig.run(0.01, 5.0)) == 0.0  # reset never re-arms
    rig.status = 0
    rig.frame()
    rig.arm(force=5.0)


def test_without_grace_the_command_watchdog_latches_just_after_command_timeout_not_before():
    rig = Rig(command_timeout=0.02, command_grace=0.0)
    rig.arm()
    t_last = rig.t
    rig.core.tick(t_last + 0.0199)
    assert rig.core.mode is Mode.ARMED
    assert rig.core.watchdog_deadline() == pytest.approx(t_last + 0.02)
    rig.t = t_last + 0.0201
    rig.frame(dt=0.0)
    assert Fault.COMMAND_TIMEOUT in rig.core.faults
    assert rig.core.counters.command_gaps == 0  # latched at once, as before the grace
    assert "command_grace" not in rig.core.faults[Fault.COMMAND_TIMEOUT].reason


# --- command gaps: 0 N from command_timeout on, a latch only after command_grace ------------


def _steady(rig: Rig, force: float) -> float:
    """Armed and applying ``force``; returns the time of the last command."""
    rig.arm(force=force)
    out = rig.run(0.05, force)
    assert out[-1] == pytest.approx(force)
    rig.core.take_zero_request()
    rig.core.drain_events()
    return rig.t


def test_a_333_ms_gap_gives_0_n_from_command_timeout_on_stays_armed_then_ramps_from_0():
    # the stall a participant joining causes (Fast DDS shared memory, docs/driver.md)
    rig = Rig(command_timeout=0.02, command_grace=0.5, max_slew=1000.0)
    last = _steady(rig, 8.0)
    held, zero = [], []
    for _ in range(333):  # frames, no command
        rig.frame()
        (held if rig.t - last <= 0.02 else zero).append(rig.core.output(rig.t))
    assert held and all(f == pytest.approx(8.0) for f in held)  # until command_timeout
    assert len(zero) > 300 and all(f == 0.0 for f in zero)  # 0 N at once, no slew
    c = rig.core
    assert c.take_zero_request() is True  # the node sent 0 N when the gap began
    assert c.mode is Mode.ARMED and not c.faults and c.counters.watchdog_trips == 0
    assert c.counters.command_gaps == 1 and c.in_command_gap
    assert c.device_arm_request(rig.t) is None  # nothing to DISARM
    ramp = rig.run(0.01, 8.0)  # the commands resume
    assert not c.in_command_gap and c.mode is Mode.ARMED
    assert ramp == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 8.0])
    assert c.take_gaps()[0] == pytest.approx(0.334)  # the gap, for /diagnostics
    events = c.drain_events()
    assert len(events) == 2
    assert events[0].startswith("command gap: no force_command (2")  # 20.x ms
    assert "0 N, still armed" in events[0] and "latches at 520 ms" in events[0]
    assert events[1].startswith("force_command again after 334.0 ms")
    rig.run(0.4)  # a second gap is counted again
    assert c.counters.command_gaps == 2 and c.mode is Mode.ARMED


@pytest.mark.parametrize("grace", [0.1, 0.5])
def test_a_gap_of_command_timeout_plus_command_grace_latches_the_fault_and_disarms(grace):
    rig = Rig(command_timeout=0.02, command_grace=grace, device_timeout=1.0)
    last = _steady(rig, 5.0)
    rig.core.tick(last + 0.02 + grace - 1e-4)
    assert rig.core.mode is Mode.ARMED and rig.core.in_command_gap
    rig.core.tick(last + 0.02 + grace + 1e-4)
    c = rig.core
    assert c.mode is Mode.FAULT and set(c.faults) == {Fault.COMMAND_TIMEOUT}
    reason = c.faults[Fault.COMMAND_TIMEOUT].reason
    assert f"command_grace {1e3 * grace:.0f} ms" in reason
    assert c.counters.watchdog_trips == 1 and not c.in_command_gap
    assert c.take_zero_request() and c.device_arm_request(rig.t) is False
    assert max(abs(f) for f in rig.run(0.05, 5.0)) == 0.0  # latched: commands do not resume
    assert not c.arm(rig.t)[0]


def test_a_command_after_a_gap_the_device_thread_did_not_see_still_ramps_from_0_or_latches():
    rig = Rig(command_timeout=0.02, command_grace=0.5, max_slew=1000.0, device_timeout=1.0)
    last = _steady(rig, 8.0)
    rig.core.on_force_command(8.0, last + 0.3)  # no frame, no tick for 300 ms
    assert rig.core.counters.command_gaps == 1 and rig.core.mode is Mode.ARMED
    assert rig.core.output(last + 0.3) == 0.0
    assert rig.core.output(last + 0.301) == pytest.approx(1.0)
    rig.core.on_force_command(8.0, last + 0.301 + 0.53)
    assert Fault.COMMAND_TIMEOUT in rig.core.faults


def test_a_non_finite_command_during_a_gap_still_latches_at_once():
    rig = Rig(command_timeout=0.02, command_grace=0.5, device_timeout=1.0)
    last = _steady(rig, 5.0)
    rig.core.tick(last + 0.1)
    assert rig.core.in_command_gap
    rig.core.on_force_command(math.inf, last + 0.1)
    assert set(rig.core.faults) == {Fault.NON_FINITE_COMMAND}


def test_disarm_in_a_gap_ends_it_and_arming_again_drives():
    rig = Rig(command_timeout=0.02, command_grace=0.5, max_slew=1e7, device_timeout=1.0)
    last = _steady(rig, 5.0)
    rig.core.tick(last + 0.1)
    rig.core.disarm()
    assert rig.core.mode is Mode.DISARMED and not rig.core.in_command_gap
    rig.status = 0
    rig.frame()
    rig.arm(force=5.0)
    assert rig.run(0.003, 5.0)[-1] == 5.0


def test_device_watchdog_trips_just_after_device_timeout_and_not_before():
    rig = Rig(device_timeout=0.05)
    rig.arm()
    t_last = rig.t
    rig.command(5.0)
    rig.core.on_force_command(5.0, t_last + 0.0199)
    rig.core.tick(t_last + 0.0199)
    assert rig.core.mode is Mode.ARMED
    rig.core.on_force_command(5.0, t_last + 0.0499)
    rig.core.tick(t_last + 0.0499)
    assert rig.core.mode is Mode.ARMED
    rig.core.tick(t_last + 0.0501)
    assert Fault.DEVICE_TIMEOUT in rig.core.faults


def test_a_silent_board_while_disarmed_is_not_latched_but_arming_refuses_it():
    rig = Rig()
    rig.run(0.01, 1.0)
    rig.t += 1.0
    rig.core.tick(rig.t)
    assert rig.core.mode is Mode.DISARMED and not rig.core.faults
    assert "stale" in rig.core.arm(rig.t)[1]


def test_a_pressed_emergency_stop_latches_even_while_disarmed():
    rig = Rig()
    rig.frame(status=int(Status.ESTOP))
    assert rig.core.mode is Mode.FAULT and Fault.EMERGENCY_STOP in rig.core.faults


def test_disarm_zeroes_at_once_and_sends_disarm():
    rig = Rig(max_slew=10.0)
    rig.arm(force=5.0)
    rig.run(0.5, 5.0)
    assert rig.core.out > 1.0
    rig.core.take_zero_request()
    ok, _ = rig.core.disarm()
    assert ok and rig.core.mode is Mode.DISARMED
    assert rig.core.take_zero_request() and rig.core.output(rig.t) == 0.0
    assert rig.core.device_arm_request(rig.t) is False


# --- limits ---------------------------------------------------------------------------------


def test_force_is_saturated_at_max_force():
    rig = Rig(max_force=20.0, max_slew=1e7)
    rig.arm(force=35.0)
    assert rig.run(0.002, 35.0)[-1] == 20.0
    assert rig.run(0.002, -35.0)[-1] == -20.0
    assert rig.core.counters.saturated_outputs > 0


@pytest.mark.parametrize(
    "x, force, passes",
    [
        (1.05, 5.0, False),  # at travel_max, pushing out
        (1.08, 5.0, False),  # beyond it
        (1.08, -5.0, True),  # beyond it, pulling back inside
        (1.04, 5.0, True),  # inside
        (-0.05, -5.0, False),
        (-0.07, 5.0, True),
        (-0.04, -5.0, True),
    ],
)
def test_travel_limits_block_outward_force_and_pass_inward_force(x, force, passes):
    rig = Rig(travel_min=-0.05, travel_max=1.05, max_slew=1e7)
    rig.trolley = round(x * 100000)
    rig.arm(force=force)
    out = rig.run(0.003, force)[-1]
    assert out == (force if passes else 0.0)


def test_slew_limit_bounds_the_rise_and_the_fall_of_normal_commands():
    rig = Rig(max_slew=2000.0)
    rig.arm(force=10.0)
    out = rig.run(0.01, 10.0)
    steps = [b - a for a, b in zip([0.0, *out], out, strict=False)]
    assert max(steps) <= 2.0 + 1e-9 and out[-1] == pytest.approx(10.0)
    out = rig.run(0.01, -10.0)
    steps = [b - a for a, b in zip([10.0, *out], out, strict=False)]
    assert min(steps) >= -2.0 - 1e-9 and out[-1] == pytest.approx(-10.0)
    assert rig.core.counters.slew_limited_outputs >= 10


# --- parameters -----------------------------------------------------------------------------


def test_live_changes_are_cross_checked_against_the_current_values():
    core = DriverCore(DriverConfig(), 0.0)
    assert "travel_min must be < travel_max" in core.check_update({"travel_min": 2.0})
    assert core.check_update({"travel_min": 2.0, "travel_max": 3.0}) == ""


def test_calibration_changes_are_refused_while_armed_and_accepted_while_disarmed():
    rig = Rig()
    rig.arm()
    assert "disarm before changing calibration" in rig.core.check_update({"trolley_sign": -1})
    assert rig.core.check_update({"max_force": 10.0}) == ""  # limits stay live
    rig.core.disarm()
    assert rig.core.check_update({"trolley_sign": -1}) == ""


def test_a_new_max_force_applies_on_the_next_output():
    rig = Rig(max_slew=1e7)
    rig.arm(force=30.0)
    assert rig.run(0.002, 30.0)[-1] == 30.0
    rig.core.set_config(rig.core.config.with_(max_force=12.0))
    assert rig.run(0.001, 30.0)[-1] == 12.0


def test_longest_command_and_frame_intervals_are_reported_and_restart_per_report():
    rig = Rig()
    rig.run(0.01, 1.0)
    rig.t += 0.007  # a 7 ms hole in both streams (8 ms between the samples around it)
    rig.run(0.003, 1.0)
    cmd_gap, frame_gap = rig.core.take_gaps()
    assert cmd_gap == pytest.approx(0.008) and frame_gap == pytest.approx(0.008)
    rig.run(0.005, 1.0)
    assert rig.core.take_gaps() == pytest.approx((0.001, 0.001))


def test_the_diagnostics_report_gives_the_level_the_rates_and_the_counters():
    from crane_control.driver_diagnostics import ERROR, OK, WARN, Window, driver_report
    from crane_sim.testbed_link import LinkCounters

    r = Rig()
    rep = driver_report(r.core, LinkCounters(), Window(0.0), 0.0, {})
    assert (rep.level, rep.message) == (WARN, "no device frame yet")
    assert rep.values["x_m"] == rep.values["device_frame_age_ms"] == "none"
    for _ in range(100):
        r.frame(trolley=5000)
    rep = driver_report(r.core, LinkCounters(frames_ok=100), rep.window, r.t, {"scheduling": "x"})
    assert (rep.level, rep.message) == (OK, "disarmed")
    assert rep.values["loop_rate_hz"] == "1000.0" and rep.values["frame_gap_max_ms"] == "1.0"
    assert rep.values["x_m"] == "0.05000" and rep.values["trolley_counts"] == 5000
    assert rep.values["frames_ok"] == 100 and list(rep.values)[-1] == "scheduling"
    assert rep.window == Window(r.t, 100, 0, 0)
    rep = driver_report(r.core, LinkCounters(), rep.window, r.t + 0.2, {})
    assert (rep.level, rep.message) == (WARN, "device frames stale")
    assert rep.values["loop_rate_hz"] == "0.0"
    r.core.emergency_stop(r.t)
    rep = driver_report(r.core, LinkCounters(), rep.window, r.t, {})
    assert rep.level == ERROR and rep.message == f"fault: {rep.values['faults']}"
    assert "emergency_stop" in rep.values["faults"]
