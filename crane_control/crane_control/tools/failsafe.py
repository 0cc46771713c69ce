"""The figures of ``scripts/measure_driver_failsafe`` (pure): the board record's layout,
the machine-pause probe's intervals, the driver log's watchdog trips, the split of a killed
controller's time to 0 N, and the printed report."""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import re
import statistics
from pathlib import Path

GOAL_MS = 25.0
"""Longest accepted time from a killed controller to 0 N applied [ms]."""


def _record_layout() -> tuple[int, tuple[int, ...]]:
    from crane_sim.fake_testbed import RECORD_HEADER

    names = RECORD_HEADER.strip().split(",")
    cols = ("t_mono_s", "force_cmd_n", "cmd_rx_mono_s", "force_applied_n")
    return len(names), tuple(names.index(c) for c in cols)


RECORD_FIELDS, RECORD_COLUMNS = _record_layout()
"""Fields per row of the board's record, and where t, command, its arrival, force are."""


PROBE_GAP_S = 0.003
"""A probe sleep of 1 ms that takes longer than this is recorded as a pause [s]."""


def paused_within(pauses: list[tuple[float, float]], a: float, b: float) -> float:
    """Seconds of [a, b] covered by the probe's pauses (each counted beyond 1 ms: the probe
    sleeps that long anyway)."""
    total = 0.0
    for s0, s1 in pauses:
        lo, hi = max(a, s0 + 0.001), min(b, s1)
        if hi > lo:
            total += hi - lo
    return total


def merge_pauses(lists: list[list[tuple[float, float]]]) -> list[tuple[float, float]]:
    """The union of the probes' pauses (any CPU paused), as sorted, disjoint intervals."""
    out: list[tuple[float, float]] = []
    for s0, s1 in sorted(p for ps in lists for p in ps):
        if out and s0 <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], s1))
        else:
            out.append((s0, s1))
    return out


def read_pauses(path: Path) -> list[tuple[float, float]]:
    try:
        rows = path.read_text().split("\n")
    except OSError:
        return []
    out = []
    for r in rows:
        f = r.split()
        if len(f) == 2:
            out.append((float(f[0]), float(f[1])))
    return out


# --- the measurement -----------------------------------------------------------------------


def board_stalls(record: Path) -> tuple[int, float, float] | None:
    """(periods > 20 ms late, seconds recorded, longest gap [ms]) of the board's record."""
    try:
        with open(record) as f:
            t = [float(r["t_mono_s"]) for r in csv.DictReader(f) if r.get("t_mono_s")]
    except (OSError, ValueError):
        return None
    if len(t) < 2:
        return None
    gaps = [b - a for a, b in itertools.pairwise(t)]
    return sum(1 for g in gaps if g > 0.02), t[-1] - t[0], 1e3 * max(gaps)


FAULTS = {
    "kill": "kill -9 controller",
    "nan": "nan command",
    "estop-service": "estop service",
    "silent": "board silent",
    "estop-button": "estop button",
}


def fault_list(text: str) -> str:
    bad = [k for k in text.split(",") if k not in FAULTS]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown fault(s) {bad}; choose from {list(FAULTS)}")
    return text


TRIP = re.compile(
    r"\[(\d+\.\d+)\] \[crane_driver(?:\.command_gap)?\]: (?:command gap|FAULT command_timeout):"
    r" no force_command \(([\d.]+) ms; command_timeout \d+ ms\)"
)
"""The driver's log line at the moment its command watchdog cuts the force to 0 N: a command
gap beginning, or (with ``command_grace`` 0) the fault latching at once. A latch at the end
of the grace (its reason names ``command_grace``) comes later and is not a trip here."""


def command_trips(log: str) -> list[tuple[float, float]]:
    """(wall-clock time [s], command age [ms]) of each command watchdog trip to 0 N in the
    log."""
    return [(float(t), float(age)) for t, age in TRIP.findall(log)]


def kill_parts(
    kills: list[float], applied_ms: list[float], log: str
) -> list[tuple[float, float, float]]:
    """Per killed-controller trial (wall time of the kill, 0 N applied [ms] after it): when
    the last command reached the driver, the command age at the trip, and the board's 0 N
    after the trip [ms] (from the driver log's trip lines, wall-clock stamped)."""
    trips = command_trips(log)
    out = []
    for t0, ap in zip(kills, applied_ms, strict=True):
        # The trip that ended this trial: the first one logged from just before the kill (a
        # controller already stalled trips early) to well after it.
        trip = next(((t, age) for t, age in trips if t0 - 0.05 <= t <= t0 + 1.0), None)
        if trip is None:
            out.append((math.nan, math.nan, math.nan))
            continue
        t, age = trip
        out.append((1e3 * (t - t0) - age, age, ap - 1e3 * (t - t0)))
    return out


def _ms(v: float) -> float | None:
    """A figure for the JSON: rounded, or null where the log had none."""
    return round(v, 2) if math.isfinite(v) else None


def print_report(
    faults: tuple[str, ...],
    results: dict[str, list[tuple[float, float, float]]],
    failures: dict[str, int],
    early: dict[str, int],
    kill_walls: list[float],
    per_cpu: list[list[tuple[float, float]]],
    span: float,
    driver_log: str,
    record: Path,
    priority: int,
    kind: str,
) -> dict[str, object]:
    """Print the figures of the trials (per fault: [ms] from the fault to the board's first
    zero command and to 0 N applied, and the injection's monotonic time), the watchdog
    trips, the board's stalls and the machine's pauses; returns them for the JSON file."""
    pauses = merge_pauses(per_cpu)
    print(
        "\nTime from the fault to the board receiving 0 N / applying 0 N [ms] "
        f"(driver defaults: command_timeout 20 ms, device_timeout 50 ms; goal < {GOAL_MS:g} ms "
        "for a killed controller):"
    )
    print(f"  {'fault':<20} {'n':>3}  {'rx median':>9} {'rx max':>7}  {'0 N median':>10} "
          f"{'0 N max':>8}  {'failed':>6}  {'tripped early':>13}")  # fmt: skip
    for fault in faults:
        r = results[fault]
        tail = f"{failures[fault]:>6}  {early[fault]:>13}"
        if not r:
            print(f"  {fault:<20} {0:>3}  {'-':>9} {'-':>7}  {'-':>10} {'-':>8}  {tail}")
            continue
        rx = [v[0] for v in r]
        ap = [v[1] for v in r]
        print(
            f"  {fault:<20} {len(r):>3}  {statistics.median(rx):9.1f} {max(rx):7.1f}  "
            f"{statistics.median(ap):10.1f} {max(ap):8.1f}  {tail}"
        )
    n_early = sum(early.values())
    if n_early:
        print(
            f"\n{n_early} trial(s) tripped the command watchdog before the fault was injected: "
            "the controller missed the 20 ms deadline (see the driver log); the driver sent 0 N "
            "meanwhile and stays armed unless the gap lasts command_grace more."
        )
    ages = sorted(age for _, age in command_trips(driver_log))
    if ages:
        print(
            f"\nThe driver cut the force for {len(ages)} command gaps (spurious ones included) at "
            f"a command age of {ages[len(ages) // 2]:.1f} ms median, "
            f"{ages[int(0.9 * len(ages))]:.1f} ms p90, {ages[-1]:.1f} ms max."
        )
    stalls = board_stalls(record)
    if stalls:
        n, span, worst = stalls
        print(
            f"\nThe emulated board's own 1 kHz loop stalled > 20 ms {n} times in {span:.0f} s "
            f"(longest {worst:.0f} ms): this machine's load. A stall starves a sample-driven "
            "controller, so it also trips the 20 ms command watchdog."
        )
    long = [b - a for a, b in pauses]
    print(
        f"\nThe virtual CPUs themselves paused (a SCHED_FIFO probe per CPU sleeping 1 ms woke > "
        f"{1e3 * PROBE_GAP_S:g} ms late; per CPU "
        + ", ".join(f"{len(ps)}" for ps in per_cpu)
        + f" times in {span:.0f} s; either CPU: {len(long)}, "
        f"{sum(1 for g in long if g > 0.02)} of them > 20 ms, longest "
        f"{1e3 * max(long, default=0.0):.0f} ms): a thread on a paused CPU does not run."
    )
    kills = results["kill -9 controller"]
    report: dict[str, object] = {
        "goal_ms": GOAL_MS,
        "realtime_priority": priority,
        "controller": kind,
        "machine_pauses": {
            "per_cpu": [len(ps) for ps in per_cpu],
            "count": len(long),
            "over_20ms": sum(1 for g in long if g > 0.02),
            "longest_ms": 1e3 * max(long, default=0.0),
            "span_s": span,
        },
        "faults": {
            f: {
                "n": len(results[f]),
                "rx_ms": [round(v[0], 2) for v in results[f]],
                "zero_applied_ms": [round(v[1], 2) for v in results[f]],
                "failed": failures[f],
                "tripped_early": early[f],
            }
            for f in faults
        },
    }
    if kills:
        print("\nkilled controller, each trial: 0 N applied after [ms] (machine paused within):")
        rows = []
        for _, ap, t0 in kills:
            paused = 1e3 * paused_within(pauses, t0, t0 + ap / 1e3)
            rows.append((ap, paused))
        print("  " + ", ".join(f"{ap:.1f} ({pz:.0f})" if pz >= 0.5 else f"{ap:.1f}"
                                for ap, pz in rows))  # fmt: skip
        within = sum(1 for ap, _ in rows if ap < GOAL_MS)
        missed = [(ap, pz) for ap, pz in rows if ap >= GOAL_MS]
        clean = [ap for ap, pz in rows if pz < 0.5]
        print(
            f"\nkilled controller: 0 N applied within {GOAL_MS:g} ms in {within}/{len(rows)} "
            f"trials (median {statistics.median(ap for ap, _ in rows):.1f} ms, max "
            f"{max(ap for ap, _ in rows):.1f} ms)"
        )
        if clean:
            print(
                f"  in the {len(clean)} trials no CPU pause touched: "
                f"{sum(1 for v in clean if v < GOAL_MS)}/{len(clean)} within {GOAL_MS:g} ms, "
                f"max {max(clean):.1f} ms"
            )
        for ap, pz in missed:
            print(
                f"  missed: {ap:.1f} ms, with {pz:.1f} ms of machine pause inside it (a pause "
                "across the 20 ms deadline delays the trip to its end)"
            )
        parts = kill_parts(kill_walls, [ap for ap, _ in rows], driver_log)
        if parts:
            print(
                "  where the time went, per trial [ms]: the controller's last command reached "
                "the driver at kill + a,\n  the driver tripped b = command age later "
                "(command_timeout 20 ms + its wake-up),\n  the board applied 0 N c after the trip "
                "was logged (a/b/c):"
            )
            print("  " + ", ".join(f"{a:+.1f}/{b:.1f}/{c:.1f}" for a, b, c in parts))
        report["kill"] = {
            "within_goal": within,
            "trials": len(rows),
            "median_ms": statistics.median(ap for ap, _ in rows),
            "max_ms": max(ap for ap, _ in rows),
            "paused_ms": [round(pz, 2) for _, pz in rows],
            "unpaused_trials": len(clean),
            "unpaused_within_goal": sum(1 for v in clean if v < GOAL_MS),
            "parts_ms": {
                "last_command_after_kill": [_ms(a) for a, _, _ in parts],
                "command_age_at_trip": [_ms(b) for _, b, _ in parts],
                "board_after_trip": [_ms(c) for _, _, c in parts],
            },
        }
    return report
