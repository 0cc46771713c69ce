"""What the controller reports on /diagnostics: its loop's counters, faults and rates."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from crane_msgs_py.topics import JOINT_STATES


def controller_status(node, regular: bool = True) -> DiagnosticStatus:
    """The DiagnosticStatus of ``node`` (a :class:`~crane_control.controller_node.ControllerNode`)
    now. ``regular`` closes the rate window (the ~1 Hz message); an extra message for an
    episode leaves it open."""
    now = time.monotonic()
    c = node.loop.counters
    counts = {
        "invalid_samples": node.invalid_samples,
        "dropped_samples": c.dropped,
        "saturation_episodes": c.saturation_episodes,
        "nonfinite_forces": c.nonfinite_forces,
        "clock_resets": c.clock_resets,
        "record_errors": node.record_errors,
    }
    t_prev, steps_prev, counts_prev = node.diag_window
    window = now - t_prev
    rate = (c.steps - steps_prev) / window if window > 0 else 0.0
    new = {k: v - counts_prev.get(k, 0) for k, v in counts.items()}
    if regular:
        node.diag_window = (now, c.steps, counts)
        if new["clock_resets"] > 0:
            node.get_logger().warning(
                f"joint_states time base restarted {new['clock_resets']} time(s): "
                f"after {node.loop.resync_after} consecutive old stamps the loop "
                "accepted the new stamps and started a new move"
            )

    problems: list[str] = []
    level = DiagnosticStatus.OK
    if not node.samples:
        problems.append(f"waiting for {JOINT_STATES}")
    elif node.watchdog.stale:
        problems.append(f"stale input: no {JOINT_STATES} for {now - node.watchdog.last:.3f} s")
    if node.invalid_run or new["invalid_samples"]:
        problems.append(f"invalid samples: {node.last_invalid_reason}")
    if new["dropped_samples"]:
        problems.append(f"{new['dropped_samples']} samples dropped (stamps)")
    if new["saturation_episodes"] or node.loop.saturating:
        problems.append(f"force saturated at +-{node.loop.max_force:g} N")
    if problems:
        level = DiagnosticStatus.WARN
    if new["nonfinite_forces"] or new["record_errors"]:
        level = DiagnosticStatus.ERROR
        problems.insert(0, "law output not finite: commanded 0 N")
    st = DiagnosticStatus()
    st.level = level
    st.name = f"{node.get_name()}: control loop"
    st.hardware_id = "crane"
    st.message = "; ".join(problems) if problems else f"controlling ({node.law_name})"
    kv = [
        ("law", node.law_name),
        ("target_position_m", f"{node.loop.target:g}"),
        ("max_force_n", f"{node.loop.max_force:g}"),
        ("control_rate_hz", f"{rate:.1f}"),
        ("samples", node.samples),
        ("commands", c.steps),
        ("invalid_samples", node.invalid_samples),
        ("invalid_episodes", node.invalid_episodes),
        ("last_invalid_reason", node.last_invalid_reason),
        ("dropped_zero_stamps", c.zero_stamps),
        ("dropped_duplicate_stamps", c.duplicate_stamps),
        ("dropped_old_stamps", c.old_stamps),
        ("clock_resets", c.clock_resets),
        ("gaps_not_integrated", c.gaps),
        ("stale_input", node.watchdog.stale),
        ("stale_episodes", node.stale_episodes),
        (
            "last_sample_age_s",
            f"{now - node.watchdog.last:.3f}" if node.watchdog.last is not None else "never",
        ),
        ("saturated_steps", c.saturated_steps),
        ("saturation_episodes", c.saturation_episodes),
        ("nonfinite_forces", c.nonfinite_forces),
        ("nonfinite_episodes", c.nonfinite_episodes),
        ("law_errors", c.law_errors),
        ("last_law_error", node.loop.last_error),
        ("record_errors", node.record_errors),
        ("moves_started", c.restarts),
        ("record_batch", node.records.size),
        ("record_messages", node.records.messages),
        *node.scheduling.diagnostics(),
    ]
    st.values = [KeyValue(key=k, value=str(v)) for k, v in kv]
    return st
