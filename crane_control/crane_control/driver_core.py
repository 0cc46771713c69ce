"""The hardware driver's decisions, without ROS: arming, watchdogs, faults, limits.
No I/O; time enters as plain floats [s] (host monotonic clock) and integer nanoseconds for
stamps, so every rule below is tested without ROS or hardware.

The node (``crane_control.driver_node``) moves bytes and messages; :class:`DriverCore`
decides what force the board may apply. Its parameters are
:mod:`crane_control.driver_config`'s, its modes and faults
:mod:`crane_control.driver_faults`'. The rules, in the order they act:

1. **Calibration**: encoder counts -> SI, and the force's sign on the wire
   (:func:`crane_control.driver_calibration.counts_to_si`).

2. **Velocity**: a low-passed backward difference on the board's own timestamps
   (:class:`crane_control.driver_calibration.FilteredDerivative`).

3. **Arming** (:class:`Mode`): the driver starts ``DISARMED`` and sends 0 N. ``arm()``
   is accepted only while a fresh, valid state arrives (a frame within
   ``device_timeout``, no stop condition on the board, swing within ``max_swing``) and
   a fresh finite ``force_command`` has arrived (within ``command_timeout``); it sends
   ARM and waits in ``ARMING`` (still 0 N) until the board reports ARMED, then ``ARMED``.

4. **Command gaps**: while arming or armed, no force_command for ``command_timeout``
   gives 0 N at once (no slew), counted in ``command_gaps``, but the driver stays armed:
   a command that arrives before ``command_timeout + command_grace`` is applied again,
   through the slew limit from 0 N. A dead controller ends in 0 N within
   ``command_timeout`` all the same; the grace only spares a controller whose data the
   middleware held back (a participant joining can delay every message of a process by
   about 333 ms, docs/driver.md). ``command_grace`` 0 latches at ``command_timeout``.

5. **Faults** are latched (``FAULT``: 0 N at once, no slew, and DISARM to the board)
   and cleared only by ``reset()``, which returns to ``DISARMED``, never to armed.
   Watchdog faults, while arming or armed (disarmed, the force is 0 N already; a silent
   link or a non-finite command is then counted and reported, and ``arm()`` refuses it):
   a command gap reaching ``command_timeout + command_grace``, a non-finite
   force_command (at once), no device frame for ``device_timeout``. Device faults, in
   any mode (they are the board's hardware state): emergency stop, amplifier fault, an
   end switch. While arming or armed: swing beyond ``max_swing``, the board dropping
   ARMED on its own, no confirmation of ARM within :data:`ARM_CONFIRM_TIMEOUT`.
   The ``~/emergency_stop`` service latches a fault too. ``reset()`` refuses while a
   cause persists (the button still pressed, the stream still silent) and says which.

6. **Limits** while armed: saturation to ``max_force``; travel limits inside the end
   switches (at or beyond ``travel_max`` a force towards +x is blocked, at or beyond
   ``travel_min`` one towards -x; the force back inside passes); a slew limit
   ``max_slew`` [N/s] on the commanded force. Blocking and faults act at once; the slew
   limit only shapes normal commands.
"""

from __future__ import annotations

import math

from crane_control.driver_calibration import DeviceClock, FilteredDerivative, Sample, counts_to_si
from crane_control.driver_config import CALIBRATION_PARAMS, DriverConfig, validate_config
from crane_control.driver_faults import (
    STATUS_FAULTS,
    STATUS_HINTS,
    WATCHDOG_FAULTS,
    DriverCounters,
    Fault,
    FaultRecord,
    Mode,
)
from crane_sim.testbed_protocol import STATUS_STOP_BITS, DeviceState, Status

ARM_CONFIRM_TIMEOUT = 0.25
"""Longest wait in ARMING for the board to report ARMED before a fault [s]."""

ARM_RETRY_INTERVAL = 0.02
"""ARM / DISARM is re-sent at this interval while the board disagrees [s]."""

GAP_STARTED = "command gap:"
GAP_ENDED = "force_command again"
"""How the events of a command gap begin (the node logs them off /rosout: they come when
the middleware may hold every publish of the process back)."""


class DriverCore:
    """The driver's decisions. See the module docstring for the rules.

    Use: feed ``on_device_state`` (each state frame), ``on_force_command`` (each
    message), ``tick`` (often, also when nothing arrives); ask ``output`` for the force to
    send; send ARM/DISARM when ``device_arm_request`` says so; send 0 N at once when
    ``take_zero_request`` is True.
    """

    def __init__(self, config: DriverConfig, now: float) -> None:
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config
        self.mode = Mode.DISARMED
        self.faults: dict[Fault, FaultRecord] = {}
        self.counters = DriverCounters()
        self.clock = DeviceClock()
        self._vx = FilteredDerivative(config.velocity_cutoff_hz)
        self._vth = FilteredDerivative(config.velocity_cutoff_hz)
        self.sample: Sample | None = None
        self.last_state: DeviceState | None = None  # raw, for calibration readouts
        self.status = Status(0)  # of the last device frame
        self.last_frame_time: float | None = None  # [s] host time of the last device frame
        self.last_command_time: float | None = None  # [s] of the last finite force_command
        self.in_command_gap = False  # armed or arming, 0 N: no command for command_timeout
        self.command = 0.0  # [N] last finite force_command
        self.out = 0.0  # [N] force last handed out (SI, before force_sign)
        self._out_time = now
        self._arm_time = now
        self._arm_request_time: float | None = None
        self._zero_request = False
        self.events: list[str] = []  # for the node's log; it drains the list
        self.command_gap_max = 0.0  # [s] longest force_command interval since take_gaps()
        self.frame_gap_max = 0.0  # [s] longest device frame interval since take_gaps()

    # --- configuration ------------------------------------------------------------------

    def check_update(self, values: dict[str, object]) -> str:
        """Reason a live parameter change must be refused, or "" (merged with the
        current configuration for the cross-checks)."""
        merged = {**self.config.as_dict(), **values}
        reason = validate_config(merged)
        if reason:
            return reason
        changed = {
            n for n in values if n in CALIBRATION_PARAMS and getattr(self.config, n) != values[n]
        }
        if changed and self.mode in (Mode.ARMING, Mode.ARMED):
            return f"disarm before changing calibration ({', '.join(sorted(changed))})"
        return ""

    def set_config(self, config: DriverConfig) -> None:
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        if config.velocity_cutoff_hz != self.config.velocity_cutoff_hz:
            self._vx.cutoff_hz = self._vth.cutoff_hz = config.velocity_cutoff_hz
        recalibrated = any(
            getattr(config, n) != getattr(self.config, n) for n in CALIBRATION_PARAMS
        )
        self.config = config
        if recalibrated:  # a new scale or zero: the old positions mean something else
            self._vx.reset()
            self._vth.reset()

    # --- inputs -------------------------------------------------------------------------

    def on_device_state(self, st: DeviceState, now: float, host_ns: int) -> Sample:
        """One checked STATE frame received at host time ``now`` [s] (``host_ns`` on the
        clock that stamps joint_states). Returns the SI sample to publish."""
        c = self.config
        board_t, stamp_ns, restarted = self.clock.update(st.time_us, host_ns)
        if restarted:
            self.counters.device_restarts += 1
            self._vx.reset()
            self._vth.reset()
            self.events.append("device clock jumped back: the board restarted")
        x, th = counts_to_si(c, st.trolley_counts, st.swing_counts)
        s = Sample(
            stamp_ns,
            board_t,
            x,
            self._vx.update(x, board_t),
            th,
            self._vth.update(th, board_t),
            c.force_sign * st.applied_force,
        )
        self.sample = s
        self.last_state = st
        if self.last_frame_time is not None:
            self.frame_gap_max = max(self.frame_gap_max, now - self.last_frame_time)
        self.last_frame_time = now
        self.counters.frames += 1
        status = Status(st.status)
        self.status = status
        for bit, fault, reason in STATUS_FAULTS:
            if bit in status:
                self._latch(fault, now, reason)
        device_armed = Status.ARMED in status
        if self.mode is Mode.ARMING and device_armed:
            self.mode = Mode.ARMED
            self._out_time = now
            self.counters.arms += 1
            self.events.append("armed: the board confirmed ARM")
        elif self.mode is Mode.ARMED and not device_armed:
            why = (
                "the board's link watchdog disarmed it (HOST_TIMEOUT)"
                if Status.HOST_TIMEOUT in status
                else "the board reports it is no longer armed"
            )
            self._latch(Fault.DEVICE_DISARMED, now, why)
        if self.mode in (Mode.ARMING, Mode.ARMED) and abs(th) > c.max_swing:
            self._latch(
                Fault.MAX_SWING,
                now,
                f"swing {th:+.3f} rad beyond max_swing {c.max_swing:.3f} rad",
            )
        self.tick(now)
        return s

    def on_force_command(self, force: float, now: float) -> None:
        """One force_command message [N] received at ``now`` [s]."""
        if not math.isfinite(force):
            self.counters.nonfinite_commands += 1
            self.command = 0.0
            if self.mode in (Mode.ARMING, Mode.ARMED):
                self._latch(Fault.NON_FINITE_COMMAND, now, f"force_command was {force!r}")
            return
        self.tick(now)  # a gap the device thread was held up from seeing counts all the same
        self.command = float(force)
        if self.last_command_time is not None:
            self.command_gap_max = max(self.command_gap_max, now - self.last_command_time)
            if self.in_command_gap:
                self.in_command_gap = False
                self._out_time = now  # the slew limit ramps from 0 N, starting now
                self.events.append(
                    f"{GAP_ENDED} after {1e3 * (now - self.last_command_time):.1f} ms:"
                    " applied from 0 N through the slew limit"
                )
        self.last_command_time = now
        self.counters.commands += 1

    def watchdog_deadline(self) -> float:
        """The earliest time [s] at which :meth:`tick` may latch a timeout, as things stand
        (-inf: due now; inf: nothing to watch while disarmed). The device thread wakes
        then, so a dead controller costs ``command_timeout``, not that plus a read wait."""
        if self.mode not in (Mode.ARMING, Mode.ARMED):
            return math.inf
        c = self.config
        if self.last_frame_time is None or self.last_command_time is None:
            return -math.inf
        command_limit = c.command_timeout + (c.command_grace if self.in_command_gap else 0.0)
        t = min(self.last_frame_time + c.device_timeout, self.last_command_time + command_limit)
        if self.mode is Mode.ARMING:
            t = min(t, self._arm_time + ARM_CONFIRM_TIMEOUT)
        return t

    def tick(self, now: float) -> None:
        """Time-driven checks while arming or armed: the device watchdog, the command
        watchdog (a gap, then its latch), the ARM confirmation (the first fault latches)."""
        if self.mode not in (Mode.ARMING, Mode.ARMED):
            return  # disarmed, 0 N: a silent link is reported, and arming refuses it
        c = self.config
        last = self.last_frame_time
        if last is None or now - last > c.device_timeout:
            age = "none received" if last is None else f"{1e3 * (now - last):.0f} ms"
            self._latch(
                Fault.DEVICE_TIMEOUT,
                now,
                f"no device frame ({age}; device_timeout {1e3 * c.device_timeout:.0f} ms)",
            )
            return
        lc = self.last_command_time
        if lc is None or now - lc > c.command_timeout + c.command_grace:
            age = "none received" if lc is None else f"{1e3 * (now - lc):.1f} ms"
            grace = f" + command_grace {1e3 * c.command_grace:.0f} ms" if c.command_grace else ""
            self._latch(
                Fault.COMMAND_TIMEOUT,
                now,
                f"no force_command ({age}; command_timeout {1e3 * c.command_timeout:.0f} ms"
                f"{grace})",
            )
            return
        if now - lc > c.command_timeout and not self.in_command_gap:
            self.in_command_gap = True
            self.counters.command_gaps += 1
            self.out = 0.0
            self._zero_request = True
            self.events.append(
                f"{GAP_STARTED} no force_command ({1e3 * (now - lc):.1f} ms; command_timeout "
                f"{1e3 * c.command_timeout:.0f} ms): 0 N, still {self.mode.value}; the "
                f"command_timeout fault latches at "
                f"{1e3 * (c.command_timeout + c.command_grace):.0f} ms without one"
            )
        if self.mode is Mode.ARMING and now - self._arm_time > ARM_CONFIRM_TIMEOUT:
            self._latch(
                Fault.ARM_NOT_CONFIRMED,
                now,
                f"the board did not report ARMED within {1e3 * ARM_CONFIRM_TIMEOUT:.0f} ms",
            )

    # --- operator -----------------------------------------------------------------------

    def arm(self, now: float) -> tuple[bool, str]:
        """Request arming. Returns (accepted, message for the user)."""
        if self.mode is Mode.ARMED:
            return True, "already armed"
        if self.mode is Mode.ARMING:
            return True, "arming: waiting for the board to confirm"
        if self.mode is Mode.FAULT:
            return False, f"latched fault(s) {self.fault_names()}: call ~/reset first"
        c = self.config
        if self.last_frame_time is None or self.sample is None:
            return False, "no device frame received yet: check the transport parameters"
        age = now - self.last_frame_time
        if age > c.device_timeout:
            return False, f"device state is stale (last frame {1e3 * age:.0f} ms ago)"
        stop = self.status & STATUS_STOP_BITS
        if stop:
            return False, "; ".join(STATUS_HINTS[b] for b in Status if b in stop)
        if abs(self.sample.theta) > c.max_swing:
            return False, (
                f"swing {self.sample.theta:+.3f} rad beyond max_swing {c.max_swing:.3f} rad: "
                "let the payload settle"
            )
        lc = self.last_command_time
        if lc is None or now - lc > c.command_timeout:
            return False, (
                f"no force_command in the last {1e3 * c.command_timeout:.0f} ms: "
                "start the controller before arming"
            )
        self.mode = Mode.ARMING
        self.in_command_gap = False
        self._arm_time = now
        self._arm_request_time = None
        self.events.append("arming: ARM sent")
        return True, "arming: ARM sent, force follows force_command once the board confirms"

    def disarm(self, reason: str = "disarm requested") -> tuple[bool, str]:
        """Back to 0 N and DISARM. A latched fault stays latched."""
        if self.mode is Mode.FAULT:
            return True, f"disarmed; latched fault(s) remain: {self.fault_names()}"
        changed = self.mode is not Mode.DISARMED
        self.mode = Mode.DISARMED
        self.in_command_gap = False
        self.out = 0.0
        self._arm_request_time = None
        if changed:
            self._zero_request = True
            self.events.append(f"disarmed: {reason}")
        return True, "disarmed"

    def reset(self, now: float) -> tuple[bool, str]:
        """Clear the latched faults if no cause persists; the driver is then DISARMED."""
        if self.mode is not Mode.FAULT:
            return True, f"no latched fault ({self.mode.value})"
        persist: list[str] = []
        stale = self.last_frame_time is None or now - self.last_frame_time > (
            self.config.device_timeout
        )
        if stale:
            persist.append("no fresh device frames: check the board and the link")
        else:
            persist += [STATUS_HINTS[b] for b in Status if b in self.status & STATUS_STOP_BITS]
        if persist:
            return False, "cannot reset: " + "; ".join(persist)
        cleared = self.fault_names()
        self.faults.clear()
        self.mode = Mode.DISARMED
        self.out = 0.0
        self._arm_request_time = None
        self.events.append(f"reset: cleared {cleared}")
        return True, f"cleared {cleared}; disarmed, call ~/arm to drive again"

    def internal_error(self, now: float, reason: str) -> None:
        """The node's I/O failed unexpectedly: latch, so nothing runs unwatched."""
        self._latch(Fault.INTERNAL_ERROR, now, reason)

    def emergency_stop(self, now: float) -> tuple[bool, str]:
        self._latch(Fault.EMERGENCY_STOP_SERVICE, now, "~/emergency_stop called")
        return True, "emergency stop: 0 N, DISARM sent, fault latched (~/reset clears it)"

    # --- outputs ------------------------------------------------------------------------

    def output(self, now: float) -> float:
        """Force to send now [N, SI sign]; advances the slew limiter. 0 unless ARMED and
        commands arrive."""
        if self.mode is not Mode.ARMED or self.in_command_gap:
            self.out = 0.0
            self._out_time = now
            return 0.0
        c = self.config
        f = self.command
        if f > c.max_force or f < -c.max_force:
            f = math.copysign(c.max_force, f)
            self.counters.saturated_outputs += 1
        x = self.sample.x if self.sample is not None else 0.0
        if (x >= c.travel_max and f > 0.0) or (x <= c.travel_min and f < 0.0):
            self.counters.travel_blocked_outputs += 1
            f = 0.0
        else:
            step = c.max_slew * max(0.0, now - self._out_time)
            if f > self.out + step:
                f = self.out + step
                self.counters.slew_limited_outputs += 1
            elif f < self.out - step:
                f = self.out - step
                self.counters.slew_limited_outputs += 1
        self.out = f
        self._out_time = now
        return f

    def wire_force(self, now: float) -> float:
        """:meth:`output` in the board's sign convention (``force_sign``)."""
        return self.config.force_sign * self.output(now)

    def device_arm_request(self, now: float) -> bool | None:
        """True: send ARM; False: send DISARM; None: nothing to send now. Rate-limited to
        :data:`ARM_RETRY_INTERVAL` while the board's ARMED bit disagrees with the mode."""
        want = self.mode in (Mode.ARMING, Mode.ARMED)
        device_armed = Status.ARMED in self.status
        if want == device_armed:
            return None
        t = self._arm_request_time
        if t is not None and now - t < ARM_RETRY_INTERVAL:
            return None
        self._arm_request_time = now
        return want

    def take_zero_request(self) -> bool:
        """True once after a fault or disarm: send 0 N (and DISARM) right away."""
        z = self._zero_request
        self._zero_request = False
        return z

    # --- reporting ----------------------------------------------------------------------

    def fault_names(self) -> str:
        return ", ".join(f.value for f in self.faults) or "none"

    def take_gaps(self) -> tuple[float, float]:
        """(longest force_command interval, longest device frame interval) [s] since the
        last call: how close the loop runs to ``command_timeout`` and ``device_timeout``."""
        gaps = (self.command_gap_max, self.frame_gap_max)
        self.command_gap_max = self.frame_gap_max = 0.0
        return gaps

    def drain_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev

    # --- internals ----------------------------------------------------------------------

    def _latch(self, fault: Fault, now: float, reason: str) -> None:
        if fault in self.faults:
            return
        self.faults[fault] = FaultRecord(fault, now, reason)
        self.counters.fault_trips += 1
        if fault in WATCHDOG_FAULTS:
            self.counters.watchdog_trips += 1
        was = self.mode
        self.mode = Mode.FAULT
        self.in_command_gap = False
        self.out = 0.0
        self._arm_request_time = None
        self._zero_request = True
        self.events.append(f"FAULT {fault.value}: {reason} (was {was.value}); 0 N, DISARM")
