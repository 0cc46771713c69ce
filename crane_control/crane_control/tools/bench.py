"""The figures of ``scripts/bench``: the loop timing and CPU of each phase, named by role,
the goals judged against the floor of the same run, and the table that prints them (pure).

A run's data is nested (``{"floor": {"rtt_p50_us": ...}, "suite": {"cpu_pct": {"sim":
...}}, ...}``); :func:`figure` reads one by its dotted key (``suite.cpu_pct.sim``), NaN
when the phase did not run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from crane_control.laws import LAWS
from crane_control.tools.procs import json_line


def loop_figures(timing: dict) -> dict[str, float]:
    """The loop figures of a ``LOOP_TIMING`` / ``FLOOR_TIMING`` line (NaN where missing)."""
    keys = (
        "rtt_p50_us",
        "rtt_p99_us",
        "rtt_max_us",
        "missed_pct",
        "missed_updates",
        "samples",
        "answers",
        "rate_hz",
        "late_p50_us",
        "late_p99_us",
        "late_max_us",
    )
    return {k: timing.get(k, math.nan) for k in keys}


def roles(res: dict, names: dict[str, str]) -> None:
    """Name the per-process figures by role (plant, controller, logger; total in-process)."""
    for key in ("cpu_pct", "cpu_main_thread_pct", "wakeups_per_s"):
        res[key] = {names.get(k, k): v for k, v in res[key].items()}
        if "sim" in res[key]:
            res[key]["plant"] = res[key]["sim"]


def suite_result(sim_log: Path, run: Path, win: dict, rcs: dict, moves: int) -> dict:
    """A suite phase's figures: loop timing, CPU window, what the logger lost, moves."""
    res = {**loop_figures(json_line(sim_log, "LOOP_TIMING")), **win}
    roles(res, {"bringup": "total"})
    summary = json.loads((run / "summary.json").read_text())
    res["logger_lost"] = summary["lost_records"]
    for k in ("rows_written", "plant_samples_without_record", "records_without_plant_sample"):
        res[k] = summary.get(k)
    res["moves"] = moves
    res["exit_status"] = rcs
    return res


def add_wake_share(data: dict) -> None:
    """Per process: wake-ups/s x the price of one (phase wake) = CPU % of waking alone."""
    price = figure(data, "wake.us_per_wakeup")
    if math.isnan(price):
        return
    for phase in ("floor", "suite", "inprocess_floor", "inprocess"):
        res = data.get(phase)
        if res and "wakeups_per_s" in res:
            res["wake_cpu_pct"] = {n: w * price * 1e-4 for n, w in res["wakeups_per_s"].items()}


def figure(data: dict, dotted: str) -> float:
    """The figure at ``dotted`` (``suite.cpu_pct.sim``), NaN when there is none."""
    v: object = data
    for k in dotted.split("."):
        if not isinstance(v, dict) or k not in v:
            return math.nan
        v = v[k]
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def evaluate_goals(data: dict) -> list[dict]:
    """Every performance goal (docs/performance.md), judged on this run (the floor
    measured in the same run)."""
    g = []

    def goal(key: str, op: str, limit: float, how: str) -> None:
        v = figure(data, key)
        if math.isnan(v) or math.isnan(limit):
            verdict, margin = "N/A", math.nan
        else:
            ok = v <= limit if op == "<=" else (v >= limit if op == ">=" else v == limit)
            verdict = "PASS" if ok else "MISS"
            margin = (limit - v) if op == "<=" else (v - limit)
        g.append(
            {"key": key, "value": v, "op": op, "limit": limit, "how": how, "verdict": verdict}
            | {"margin": margin}
        )

    f50, f99 = figure(data, "floor.rtt_p50_us"), figure(data, "floor.rtt_p99_us")
    fm = figure(data, "floor.missed_pct")
    goal("suite.rtt_p50_us", "<=", 1.2 * f50, f"1.2 x floor {f50:.0f} us")
    goal("suite.rtt_p99_us", "<=", 1.3 * f99, f"1.3 x floor {f99:.0f} us")
    goal("suite.missed_pct", "<=", max(0.3, 2.0 * fm), f"max(0.3, 2 x floor {fm:.3f} %)")
    goal("suite.logger_lost", "==", 0.0, "no record lost")
    goal("suite.cpu_pct.sim", "<=", 20.0, "% of one core")
    goal("suite.cpu_pct.controller", "<=", 20.0, "% of one core")
    goal("suite.cpu_pct.logger", "<=", 10.0, "% of one core")
    im = figure(data, "inprocess_floor.missed_pct")
    goal("inprocess.missed_pct", "<=", 1.5 * im, f"1.5 x in-process floor {im:.3f} %")
    goal("offline.realtime_factor", ">=", 300.0, "20 s run in <= 67 ms")
    goal("offline.batch1000_s", "<=", 5.0, "s wall")
    for law in LAWS:
        goal(f"offline.batch1000_by_law_s.{law}", "<=", 3.0, "s wall, 1000 x 20 s")
    return g


def _fmt(v: object, nd: int = 1) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.{nd}f}"
    return str(v)


def table(data: dict) -> str:
    cols = [("floor", "floor"), ("suite", "suite"), ("in-proc floor", "inprocess_floor")]
    cols.append(("in-proc suite", "inprocess"))
    rows = [
        ("rate [Hz]", "rate_hz", 1),
        ("RTT p50 [us]", "rtt_p50_us", 0),
        ("RTT p99 [us]", "rtt_p99_us", 0),
        ("RTT max [us]", "rtt_max_us", 0),
        ("missed updates [%]", "missed_pct", 3),
        ("timer lateness p50 [us]", "late_p50_us", 0),
        ("timer lateness p99 [us]", "late_p99_us", 0),
        ("logger lost records", "logger_lost", 0),
        ("CPU plant (sim/ping) [%]", "cpu_pct.plant", 1),
        ("CPU controller (apdsmc/echo) [%]", "cpu_pct.controller", 1),
        ("CPU logger [%]", "cpu_pct.logger", 1),
        ("CPU one process (in-proc) [%]", "cpu_pct.total", 1),
        ("wake-ups/s plant", "wakeups_per_s.plant", 0),
        ("wake-ups/s controller", "wakeups_per_s.controller", 0),
        ("wake-ups/s logger", "wakeups_per_s.logger", 0),
        ("wake-ups/s one process", "wakeups_per_s.total", 0),
        ("  x price: CPU of waking, plant [%]", "wake_cpu_pct.plant", 1),
        ("  x price: CPU of waking, controller [%]", "wake_cpu_pct.controller", 1),
        ("  x price: CPU of waking, logger [%]", "wake_cpu_pct.logger", 1),
        ("  x price: CPU of waking, one process [%]", "wake_cpu_pct.total", 1),
        ("machine busy, all cores [%]", "machine.busy_pct_of_all_cores", 0),
        ("steal [%]", "machine.steal_pct", 1),
    ]
    present = [(h, k) for h, k in cols if k in data]
    w0 = max(len(r[0]) for r in rows) + 2
    lines = [" " * w0 + "".join(f"{h:>15}" for h, _ in present)]
    for label, key, nd in rows:
        vals = [_fmt(figure(data[k], key), nd) for _, k in present]
        if all(v == "-" for v in vals):
            continue
        lines.append(f"{label:<{w0}}" + "".join(f"{v:>15}" for v in vals))
    wake = data.get("wake")
    if wake:
        lines.append(
            f"wake-up price: {wake['us_per_wakeup']:.0f} us of CPU each (a process that only "
            f"sleeps to 1 kHz deadlines: {wake['cpu_pct']:.1f} % of a core, "
            f"{wake['wakeups_per_s']:.0f} wake-ups/s)"
        )
    off = data.get("offline")
    if off:
        lines.append(
            f"offline: real-time factor {off['realtime_factor']:.0f} (one 20 s APD-SMC run, "
            f"compiled, median {off['run20s_ms_median']:.1f} ms of {off['run20s_ms_all']}; "
            f"plain Python {off['realtime_factor_plain']:.0f}; compiling "
            f"{off['compile_s']:.2f} s); 1000-run batch {off['batch1000_s']:.2f} s wall "
            f"({off['batch1000_cpu_s']:.2f} s CPU; compiling {off['batch_compile_s']:.2f} s)"
        )
        for law, wall in off.get("batch1000_by_law_s", {}).items():
            lines.append(
                f"  {law}: 1000-run batch {wall:.2f} s wall "
                f"({off['batch1000_by_law_cpu_s'][law]:.2f} s CPU; compiling "
                f"{off['batch_compile_by_law_s'][law]:.2f} s), with every metric "
                f"{off['metrics_batch1000_by_law_s'][law]:.2f} s"
            )
    return "\n".join(lines)


def goal_lines(goals: list[dict]) -> str:
    out = []
    for g in goals:
        unit_rel = ""
        if g["verdict"] in ("PASS", "MISS") and g["limit"] not in (0.0,):
            unit_rel = f" ({100.0 * g['margin'] / abs(g['limit']):+.0f} % of the limit)"
        out.append(
            f"{g['verdict']:<5} {g['key']:<26} {_fmt(g['value'], 2):>9} {g['op']} "
            f"{_fmt(g['limit'], 2):<9} [{g['how']}]  margin {_fmt(g['margin'], 2)}{unit_rel}"
        )
    return "\n".join(out)
