"""The testbed's motion board, emulated: the device end of ``docs/testbed-protocol.md``.

Pure (no I/O, no rclpy): ``crane_sim.fake_testbed`` moves the bytes. The board owns the
plant (the crane model, RK4 at ``period``), quantises it into encoder counts, and
applies the host's force only while it is armed and no stop condition holds. Its own
safety rules are those the protocol asks of the real firmware:

* it powers up disarmed and applies 0 N;
* ARM is accepted only without a stop condition (emergency stop, amplifier fault, an end
  switch); any of these disarms it at once;
* a MOTOR_COMMAND is applied for at most ``command_hold`` [s] after it arrived; a
  non-finite one is rejected (counted) and 0 N applied;
* no valid host frame for ``link_timeout`` [s] disarms it (HOST_TIMEOUT, until the next ARM).

Fault injection (``inject_*`` and the flags below) serves the tests: forced switches,
dropped, corrupted or withheld frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from crane_sim.model import CraneParams, PlantState, rk4_step
from crane_sim.testbed_protocol import (
    Arm,
    DeviceState,
    Disarm,
    Heartbeat,
    Message,
    MotorCommand,
    Status,
)


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """The emulated board and rail. Encoder values are what the driver must be told."""

    period: float = 1e-3  # [s] sample and integration step
    counts_per_metre: float = 100000.0  # [counts/m]
    counts_per_radian: float = 16384.0 / (2.0 * math.pi)  # [counts/rad]
    trolley_zero_counts: int = 0  # [counts] reading at x = 0
    swing_zero_counts: int = 0  # [counts] reading at theta = 0
    trolley_sign: int = 1  # counts grow towards +x (+1) or -x (-1)
    swing_sign: int = 1
    force_sign: int = 1  # a positive wire force pushes to +x (+1) or -x (-1)
    limit_left: float = -0.10  # [m] the x-min end switch closes at x <= this
    limit_right: float = 1.10  # [m] the x-max end switch closes at x >= this
    end_stop_margin: float = 0.03  # [m] hard stops this far beyond the switches
    link_timeout: float = 0.1  # [s] no host frame -> disarm
    command_hold: float = 0.05  # [s] longest a MOTOR_COMMAND is applied
    max_force: float = 200.0  # [N] amplifier limit
    time_offset_us: int = 0  # [µs] board clock at power-up (to exercise the u32 wrap)

    def validate(self) -> str:
        if not (self.period > 0.0 and math.isfinite(self.period)):
            return f"period must be > 0 s, got {self.period!r}"
        for n in ("counts_per_metre", "counts_per_radian", "link_timeout", "command_hold"):
            v = getattr(self, n)
            if not (v > 0.0 and math.isfinite(v)):
                return f"{n} must be > 0, got {v!r}"
        for n in ("trolley_sign", "swing_sign", "force_sign"):
            if getattr(self, n) not in (-1, 1):
                return f"{n} must be -1 or +1, got {getattr(self, n)!r}"
        if not self.limit_left < self.limit_right:
            return (
                f"limit_left must be < limit_right, got {self.limit_left} and {self.limit_right}"
            )
        return ""


@dataclass(slots=True)
class DeviceCounters:
    steps: int = 0
    commands: int = 0  # MOTOR_COMMAND frames received
    rejected_commands: int = 0  # non-finite
    nonzero_commands_disarmed: int = 0  # a non-zero force received while disarmed
    max_abs_command: float = 0.0  # [N] largest |force| received
    arms: int = 0
    arm_refused: int = 0
    disarms: int = 0
    heartbeats: int = 0
    host_timeouts: int = 0


@dataclass(slots=True)
class Injection:
    """Fault switches (the test's hand on the board)."""

    estop: bool = False
    amp_fault: bool = False
    limit_left: bool | None = None  # None: from the position; True/False: forced
    limit_right: bool | None = None
    drop: int = 0  # next N state frames are not sent (their seq numbers are used up)
    corrupt: int = 0  # next N state frames go out with a bit flipped in the payload
    drop_every: int = 0  # every N-th state frame is not sent (0: off)
    corrupt_every: int = 0  # every N-th state frame is corrupted (0: off)
    silent_until: float = -math.inf  # [s] host-clock time until which nothing is sent
    payload_force: float = 0.0  # [N] horizontal push on the payload (f_d of the model)


@dataclass(slots=True)
class Step:
    """What one board period produced."""

    state: DeviceState  # the sample at the end of the period
    plant: PlantState
    force: float  # [N] applied over the period (SI sign)
    command: float  # [N] last command received (wire sign)
    command_rx_time: float  # [s] when it arrived (nan before the first)


@dataclass
class TestbedDevice:
    """The board: feed it host messages with ``handle``, call ``step`` every period."""

    __test__ = False  # not a pytest class, despite the name

    config: DeviceConfig = field(default_factory=DeviceConfig)
    plant_params: CraneParams = field(default_factory=CraneParams)
    plant: PlantState = field(default_factory=lambda: PlantState(0.0, 0.0, 0.0, 0.0))
    hold: bool = False  # freeze the plant (calibration tests)
    armed: bool = False
    host_timeout: bool = False
    inject: Injection = field(default_factory=Injection)
    counters: DeviceCounters = field(default_factory=DeviceCounters)
    ticks: int = 0
    command: float = 0.0  # [N] wire units
    command_seq: int = 0
    command_time: float = -math.inf
    last_host_time: float = -math.inf
    applied: float = 0.0  # [N] wire units, over the last period

    def __post_init__(self) -> None:
        reason = self.config.validate() or self.plant_params.validate()
        if reason:
            raise ValueError(reason)

    # --- host side ----------------------------------------------------------------------

    def handle(self, seq: int, msg: Message, now: float) -> None:
        """A host message that passed every protocol check, received at ``now`` [s]."""
        self.last_host_time = now
        c = self.counters
        if isinstance(msg, MotorCommand):
            c.commands += 1
            f = msg.force
            if not math.isfinite(f):
                c.rejected_commands += 1
                self.command = 0.0
                self.command_time = now
                self.command_seq = seq
                return
            c.max_abs_command = max(c.max_abs_command, abs(f))
            if f != 0.0 and not self.armed:
                c.nonzero_commands_disarmed += 1
            self.command, self.command_seq, self.command_time = f, seq, now
        elif isinstance(msg, Arm):
            if self.stop_bits():
                c.arm_refused += 1
            else:
                if not self.armed:
                    c.arms += 1
                self.armed = True
                self.host_timeout = False
        elif isinstance(msg, Disarm):
            if self.armed:
                c.disarms += 1
            self.armed = False
        elif isinstance(msg, Heartbeat):
            c.heartbeats += 1

    # --- the period ---------------------------------------------------------------------

    def switches(self) -> tuple[bool, bool]:
        """(x-min switch, x-max switch) closed?"""
        cfg, inj, x = self.config, self.inject, self.plant.x
        left = inj.limit_left if inj.limit_left is not None else x <= cfg.limit_left
        right = inj.limit_right if inj.limit_right is not None else x >= cfg.limit_right
        return left, right

    def stop_bits(self) -> Status:
        left, right = self.switches()
        s = Status(0)
        if left:
            s |= Status.LIMIT_LEFT
        if right:
            s |= Status.LIMIT_RIGHT
        if self.inject.estop:
            s |= Status.ESTOP
        if self.inject.amp_fault:
            s |= Status.AMP_FAULT
        return s

    def step(self, now: float) -> Step:
        """One period: safety checks, apply the force, integrate, sample."""
        cfg = self.config
        if self.armed and self.stop_bits():
            self.armed = False
        if self.armed and now - self.last_host_time > cfg.link_timeout:
            self.armed = False
            self.host_timeout = True
            self.counters.host_timeouts += 1
        wire = 0.0
        if self.armed and now - self.command_time <= cfg.command_hold:
            wire = max(-cfg.max_force, min(cfg.max_force, self.command))
        self.applied = wire
        force = cfg.force_sign * wire
        if not self.hold:
            p = rk4_step(
                self.plant, force, cfg.period, self.plant_params, self.inject.payload_force
            )
            lo = cfg.limit_left - cfg.end_stop_margin
            hi = cfg.limit_right + cfg.end_stop_margin
            if p.x < lo or p.x > hi:  # the hard stop: the trolley hits the rail's end
                p = p._replace(x=min(max(p.x, lo), hi), x_dot=0.0)
            self.plant = p
        self.ticks += 1
        self.counters.steps += 1
        return Step(self.sample(), self.plant, force, self.command, self.command_time)

    def sample(self) -> DeviceState:
        """The STATE message for the current plant (counts quantised like an encoder)."""
        cfg, p = self.config, self.plant
        status = self.stop_bits()
        if self.armed:
            status |= Status.ARMED
        if self.host_timeout:
            status |= Status.HOST_TIMEOUT
        time_us = (cfg.time_offset_us + round(self.ticks * cfg.period * 1e6)) & 0xFFFFFFFF
        return DeviceState(
            time_us,
            _i32(cfg.trolley_zero_counts + cfg.trolley_sign * round(p.x * cfg.counts_per_metre)),
            _i32(cfg.swing_zero_counts + cfg.swing_sign * round(p.theta * cfg.counts_per_radian)),
            self.applied,
            self.command_seq,
            int(status),
        )

    def kick(self, delta_theta_dot: float) -> None:
        """An impulse on the payload: add ``delta_theta_dot`` [rad/s] to the swing rate."""
        self.plant = self.plant._replace(theta_dot=self.plant.theta_dot + delta_theta_dot)

    def frame_fate(self, now: float) -> str:
        """What happens to the state frame just produced: "send", "drop", "corrupt",
        "silent" (injected faults, consumed in that order)."""
        inj, k = self.inject, self.ticks
        if now < inj.silent_until:
            return "silent"
        if inj.drop > 0:
            inj.drop -= 1
            return "drop"
        if inj.drop_every and k % inj.drop_every == 0:
            return "drop"
        if inj.corrupt > 0:
            inj.corrupt -= 1
            return "corrupt"
        if inj.corrupt_every and k % inj.corrupt_every == 0:
            return "corrupt"
        return "send"


def _i32(v: int) -> int:
    """Wrap like a 32-bit encoder counter."""
    return (v + (1 << 31)) % (1 << 32) - (1 << 31)
