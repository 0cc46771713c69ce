"""What the driver reports on /diagnostics: mode, faults, rates, gaps and link counters (no ROS).

:func:`driver_report` turns the core, the link's counters and the rate window into the
level, message and key/value pairs of one status; the node wraps them into a
``DiagnosticStatus`` (the keys are listed in ``docs/driver.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

from crane_control.driver_core import DriverCore
from crane_control.driver_faults import Mode
from crane_sim.testbed_link import LinkCounters
from crane_sim.testbed_protocol import Status

OK, WARN, ERROR = "OK", "WARN", "ERROR"
"""The levels of a report (the names of ``DiagnosticStatus``'s levels)."""


class Window(NamedTuple):
    """The counters at the previous report, for the rates since then."""

    time: float  # [s] monotonic
    frames: int = 0
    commands: int = 0
    command_gaps: int = 0


class Report(NamedTuple):
    level: str  # OK, WARN or ERROR
    message: str
    values: dict[str, object]
    window: Window  # the start of the next report's window


def _fixed(value: float | None, digits: int) -> str:
    return "none" if value is None else f"{value:.{digits}f}"


def driver_report(
    core: DriverCore,
    link: LinkCounters,
    window: Window,
    now: float,
    extra: Mapping[str, object],
) -> Report:
    """The report at ``now`` [s] (monotonic) since ``window``; ``extra`` (the node's own
    I/O counters and scheduling) is appended to the values. Closes the core's window of
    gap maxima (``DriverCore.take_gaps``); call it holding the link's lock."""
    cc = core.counters
    mode, faults = core.mode, list(core.faults.values())
    sample, raw, last_frame = core.sample, core.last_state, core.last_frame_time
    cmd_gap, frame_gap = core.take_gaps()
    new_gaps, in_gap = cc.command_gaps - window.command_gaps, core.in_command_gap
    span = max(now - window.time, 1e-9)
    values: dict[str, object] = {
        "mode": mode.value,
        "faults": core.fault_names(),
        "fault_reasons": "; ".join(f"{f.fault.value}: {f.reason}" for f in faults),
        "device_status": ", ".join(b.name for b in Status if b in core.status) or "none",
        "loop_rate_hz": f"{(cc.frames - window.frames) / span:.1f}",
        "command_rate_hz": f"{(cc.commands - window.commands) / span:.1f}",
        "command_gap_max_ms": f"{1e3 * cmd_gap:.1f}",
        "frame_gap_max_ms": f"{1e3 * frame_gap:.1f}",
        "command_gaps": cc.command_gaps,
        "in_command_gap": "yes" if in_gap else "no",
        "device_frame_age_ms": _fixed(None if last_frame is None else 1e3 * (now - last_frame), 1),
        "force_out_n": f"{core.out:.3f}",
        "applied_force_n": _fixed(None if sample is None else sample.force, 3),
        "x_m": _fixed(None if sample is None else sample.x, 5),
        "theta_rad": _fixed(None if sample is None else sample.theta, 5),
        "trolley_counts": "none" if raw is None else raw.trolley_counts,
        "swing_counts": "none" if raw is None else raw.swing_counts,
        "bad_checksums": link.bad_checksum,
        "bad_headers": link.bad_header,
        "bad_versions": link.bad_version,
        "unknown_types": link.unknown_type,
        "invalid_payloads": link.invalid_payload,
        "garbage_bytes": link.garbage_bytes,
        "dropped_frames": link.dropped,
        "out_of_order_frames": link.out_of_order,
        "sequence_restarts": link.seq_restarts,
        "frames_ok": link.frames_ok,
        "watchdog_trips": cc.watchdog_trips,
        "fault_trips": cc.fault_trips,
        "nonfinite_commands": cc.nonfinite_commands,
        "saturated_outputs": cc.saturated_outputs,
        "travel_blocked_outputs": cc.travel_blocked_outputs,
        "slew_limited_outputs": cc.slew_limited_outputs,
        "device_restarts": cc.device_restarts,
        "arms": cc.arms,
        **extra,
    }
    if mode is Mode.FAULT:
        level, text = ERROR, f"fault: {values['faults']}"
    elif in_gap or new_gaps:
        level = WARN
        text = (
            f"{mode.value}, 0 N: no force_command for command_timeout"
            if in_gap
            else f"{mode.value}: {new_gaps} command gap(s) since the last report, 0 N in each"
        )
    elif last_frame is None:
        level, text = WARN, "no device frame yet"
    elif now - last_frame > core.config.device_timeout:
        level, text = WARN, "device frames stale"
    else:
        level, text = OK, mode.value
    return Report(level, text, values, Window(now, cc.frames, cc.commands, cc.command_gaps))
