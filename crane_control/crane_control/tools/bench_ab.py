"""The suite's A/B variants of ``scripts/bench --ab`` and the table of their runs (pure).

Each variant changes one lever of the three-process suite (issue 17); ``--ab`` runs the
variants one after the other, ``--repeat`` times, alternating, so every variant sees the
same stretch of the shared machine's load, and prints each figure as median [min, max].
"""

from __future__ import annotations

import math
import statistics

from crane_control.tools.bench import figure

VARIANTS: dict[str, dict[str, list[str]]] = {
    "base": {},
    "batch10": {"controller": ["-p", "record_batch:=10"]},
    "batch50": {"controller": ["-p", "record_batch:=50"]},
    "batch100": {"controller": ["-p", "record_batch:=100"]},
    "rt0": {"controller": ["-p", "realtime_priority:=0"], "sim": ["-p", "realtime_priority:=0"]},
    "composed": {"compose": ["-p", "crane_controller:record_batch:=10"]},
    "inproc": {"bringup": []},
    "inproc_flush10": {"bringup": ["-p", "crane_logger:flush_period:=0.01"]},
    "inproc_flush5": {"bringup": ["-p", "crane_logger:flush_period:=0.005"]},
    "plant_samples": {"logger": ["-p", "plant_samples:=true"]},
}
"""Extra ``--ros-args`` per process of each variant. ``base``: the defaults (ten records per
message, the loop's processes at their default ``realtime_priority``); ``batch10``: ten
records per controller_state message (the default), ``batch50`` and ``batch100`` fifty
and a hundred; ``rt0``: the simulator and the controller under
normal scheduling; ``composed``: simulator + controller in one process
(``python -m crane_control.compose sim``, ten records per message) and the logger;
``inproc``: the three nodes on one executor (the phase ``inprocess``), ``inproc_flush10``
the same with the logger writing every 10 ms instead of 100 ms (smaller flushes on the
loop's one thread; the bringup's default since); ``plant_samples``: the logger subscribing
to joint_states as well (its default before lever b: a second 1 kHz stream), against
``base``'s count from the records."""

FIGURES = (
    ("missed_pct", "missed [%]", 2),
    ("rtt_p50_us", "RTT p50 [µs]", 0),
    ("rtt_p99_us", "RTT p99 [µs]", 0),
    ("late_p99_us", "timer lateness p99 [µs]", 0),
    ("cpu_pct.sim", "CPU sim [%]", 1),
    ("cpu_pct.controller", "CPU controller [%]", 1),
    ("cpu_pct.composed", "CPU sim + controller, one process [%]", 1),
    ("cpu_pct.logger", "CPU logger [%]", 1),
    ("cpu_pct.total", "CPU, the one process of the bringup [%]", 1),
    ("wakeups_per_s.controller", "wake-ups/s controller", 0),
    ("wakeups_per_s.logger", "wake-ups/s logger", 0),
    ("logger_lost", "logger lost records", 0),
)


def check_variants(names: list[str]) -> str:
    """Reason the variant list is unusable, or ""."""
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        return f"unknown variant(s) {bad}: one of {', '.join(VARIANTS)}"
    if not names:
        return "--ab needs at least one variant"
    return ""


def _cell(values: list[float], nd: int) -> str:
    vals = [v for v in values if not math.isnan(v)]
    if not vals:
        return ""
    med = statistics.median(vals)
    if len(vals) == 1:
        return f"{med:.{nd}f}"
    return f"{med:.{nd}f} [{min(vals):.{nd}f}, {max(vals):.{nd}f}]"


def ab_table(runs: dict[str, list[dict]]) -> str:
    """Markdown: a row per figure, a column per variant: median [min, max] of its runs."""
    names = list(runs)
    n = max((len(r) for r in runs.values()), default=0)
    lines = [
        f"| A/B, {n} alternated run(s) each | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    for key, title, nd in FIGURES:
        cells = [_cell([figure(r, key) for r in runs[v]], nd) for v in names]
        if any(cells):
            lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
