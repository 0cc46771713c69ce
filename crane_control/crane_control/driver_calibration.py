"""What the hardware driver measures, without ROS: encoder counts to SI units, velocity,
and the board's clock on the host's.

* **Calibration** (:func:`counts_to_si`)::

      x     = trolley_sign * (trolley_counts - trolley_zero_counts) / counts_per_metre   [m]
      theta = swing_sign   * (swing_counts   - swing_zero_counts)   / counts_per_radian  [rad]

  and the force on the wire is ``force_sign * F`` (the board's applied force comes back
  through the same sign), so a motor wired the other way round is one parameter.
* **Velocity**: backward difference on the board's own timestamps, through a first-order
  low-pass (:class:`FilteredDerivative`, cutoff ``velocity_cutoff_hz``).
* **Stamps**: :class:`DeviceClock` unwraps the board's u32 µs clock and puts each sample
  on the host clock.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from crane_control.driver_config import DriverConfig


def counts_to_si(
    config: DriverConfig, trolley_counts: int, swing_counts: int
) -> tuple[float, float]:
    """Trolley position x [m] and swing angle theta [rad] from the encoder readings."""
    c = config
    x = c.trolley_sign * (trolley_counts - c.trolley_zero_counts) / c.counts_per_metre
    theta = c.swing_sign * (swing_counts - c.swing_zero_counts) / c.counts_per_radian
    return x, theta


class FilteredDerivative:
    """Rate of a sampled signal: backward difference, then a first-order low-pass.

    .. math::

        r_k = \\frac{y_k - y_{k-1}}{t_k - t_{k-1}}, \\qquad
        v_k = v_{k-1} + a (r_k - v_{k-1}), \\qquad
        a = \\frac{\\Delta t}{\\tau + \\Delta t}, \\quad \\tau = \\frac{1}{2 \\pi f_c}

    the backward-Euler discretisation of :math:`\\tau \\dot v + v = \\dot y`: unit gain
    at DC (a ramp's slope is recovered exactly once the filter settles), -3 dB near
    :math:`f_c`, a lag of about :math:`\\tau` (8 ms at 20 Hz). The difference uses the
    board's timestamps, so host-side jitter does not enter; a non-increasing timestamp
    leaves the estimate unchanged. With 1 count = 10 µm at 1 kHz a single count is a
    10 mm/s spike of the raw difference; the filter turns it into ~1 mm/s at 20 Hz.
    """

    def __init__(self, cutoff_hz: float) -> None:
        self.cutoff_hz = cutoff_hz
        self.rate = 0.0
        self._y: float | None = None
        self._t = 0.0

    def reset(self) -> None:
        self._y = None
        self.rate = 0.0

    def update(self, y: float, t: float) -> float:
        """Add sample ``y`` at time ``t`` [s]; return the rate estimate [unit of y / s]."""
        if self._y is None:
            self._y, self._t = y, t
            return self.rate
        dt = t - self._t
        if dt <= 0.0:
            return self.rate
        tau = 1.0 / (2.0 * math.pi * self.cutoff_hz)
        raw = (y - self._y) / dt
        self.rate += dt / (tau + dt) * (raw - self.rate)
        self._y, self._t = y, t
        return self.rate


class DeviceClock:
    """Board clock (u32 µs, wrapping) -> a continuous board time, and a host stamp.

    The board time (seconds since the first frame) drives the velocity estimate. The
    stamp puts the sample on the host clock: ``stamp = board_time + offset``, where
    ``offset`` follows the smallest ``host_receive - board_time`` seen (the transport's
    minimum latency): it drops at once to a new minimum and creeps up by at most
    ``drift_ppm`` of elapsed time (a board crystal slower than the host). Stamps are
    therefore the sampling instants on the host clock, late by the minimum latency only,
    with the board's exact spacing; they are kept strictly increasing (receivers drop a
    repeated stamp). A board clock that jumps back by more than half the u32 range is a
    restart: the mapping starts over and ``restarts`` counts it.
    """

    def __init__(self, drift_ppm: float = 200.0) -> None:
        self.drift_ppm = drift_ppm
        self.restarts = 0
        self._last_raw: int | None = None
        self._us = 0
        self._offset_ns = 0
        self._last_stamp_ns = 0

    def update(self, time_us: int, host_ns: int) -> tuple[float, int, bool]:
        """Returns (board time [s], stamp [ns], restarted)."""
        restarted = False
        if self._last_raw is None:
            self._us = 0
            self._offset_ns = host_ns
        else:
            d = (time_us - self._last_raw) & 0xFFFFFFFF
            if d >= 1 << 31:
                self.restarts += 1
                restarted = True
                self._us = 0
                self._offset_ns = host_ns
            else:
                self._us += d
                candidate = host_ns - self._us * 1000
                if candidate < self._offset_ns:
                    self._offset_ns = candidate
                else:
                    creep = int(d * self.drift_ppm) // 1000  # d [µs] * ppm -> [ns]
                    self._offset_ns += min(candidate - self._offset_ns, creep)
        self._last_raw = time_us
        stamp = self._us * 1000 + self._offset_ns
        if stamp <= self._last_stamp_ns:
            stamp = self._last_stamp_ns + 1
        self._last_stamp_ns = stamp
        return self._us * 1e-6, stamp, restarted


class Sample(NamedTuple):
    """One device sample in SI units (what goes on ``joint_states``)."""

    stamp_ns: int  # [ns] host-clock sample time
    device_time: float  # [s] board time since the first frame
    x: float  # [m]
    x_dot: float  # [m/s]
    theta: float  # [rad]
    theta_dot: float  # [rad/s]
    force: float  # [N] force the board applied over the period ending at the sample
