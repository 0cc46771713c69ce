"""The emulated motion board (crane_sim.testbed_device) keeps the firmware contract of
docs/testbed-protocol.md: force only while armed, commands expire, a silent host or a stop
condition disarms it, encoders quantise. Pure: no ROS, no I/O."""

import math

from crane_sim.model import PlantState
from crane_sim.testbed_device import DeviceConfig, TestbedDevice
from crane_sim.testbed_protocol import Arm, Disarm, Heartbeat, MotorCommand, Status

# --- the emulated board keeps the firmware contract ---------------------------------------------


def _board(**cfg):
    return TestbedDevice(DeviceConfig(**cfg))


def test_board_applies_force_only_while_armed():
    b = _board()
    b.handle(0, MotorCommand(5.0), 0.0)
    assert b.step(0.001).force == 0.0
    assert b.counters.nonzero_commands_disarmed == 1
    b.handle(1, Arm(), 0.001)
    b.handle(2, MotorCommand(5.0), 0.001)
    s = b.step(0.002)
    assert s.force == 5.0 and s.state.applied_force == 5.0 and s.state.applied_cmd_seq == 2
    assert s.state.status & Status.ARMED
    b.handle(3, Disarm(), 0.002)
    assert b.step(0.003).force == 0.0


def test_board_lets_a_command_expire_and_disarms_when_the_host_falls_silent():
    b = _board(command_hold=0.05, link_timeout=0.1)
    b.handle(0, Arm(), 0.0)
    b.handle(1, MotorCommand(5.0), 0.0)
    assert b.step(0.049).force == 5.0
    b.handle(2, Heartbeat(0), 0.06)  # feeds the link, does not renew the command
    assert b.step(0.061).force == 0.0 and b.armed
    s = b.step(0.161)
    assert not b.armed and s.state.status & Status.HOST_TIMEOUT
    b.handle(3, Arm(), 0.2)
    assert not b.step(0.201).state.status & Status.HOST_TIMEOUT


def test_board_rejects_non_finite_commands_and_refuses_arm_on_a_stop_condition():
    b = _board()
    b.handle(0, Arm(), 0.0)
    b.handle(1, MotorCommand(math.nan), 0.0)
    assert b.step(0.001).force == 0.0 and b.counters.rejected_commands == 1
    b.inject.estop = True
    assert b.step(0.002).force == 0.0 and not b.armed
    b.handle(2, Arm(), 0.002)
    assert not b.armed and b.counters.arm_refused == 1


def test_board_encoders_quantise_with_zero_and_sign_and_the_clock_wraps():
    cfg = DeviceConfig(trolley_zero_counts=1000, trolley_sign=-1, time_offset_us=2**32 - 1500)
    b = TestbedDevice(cfg, plant=PlantState(0.123456, 0.0, -0.01, 0.0), hold=True)
    s1, s2 = b.step(0.0).state, b.step(0.001).state
    assert s1.trolley_counts == 1000 - 12346
    assert s1.swing_counts == round(-0.01 * 16384 / (2 * math.pi))
    assert (s1.time_us, s2.time_us) == (2**32 - 500, 500)


def test_board_hits_its_end_switch_and_disarms():
    b = TestbedDevice(DeviceConfig(limit_right=0.5), plant=PlantState(0.45, 0.5, 0.0, 0.0))
    b.handle(0, Arm(), 0.0)
    t = 0.0
    while b.plant.x < 0.5 and t < 1.0:
        t += 0.001
        b.handle(1, MotorCommand(20.0), t)
        b.step(t)
    s = b.step(t + 0.001)
    assert s.state.status & Status.LIMIT_RIGHT and not b.armed and s.force == 0.0
