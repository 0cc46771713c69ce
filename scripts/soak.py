"""Soak: simulator + controller + logger in real time for a long run, watched for leaks.

    scripts/soak --duration 600          # the 10-minute soak (docs/safety.md, row 18)
    scripts/soak --duration 20 --json f  # the short version the tests run

The three nodes run as separate processes, as ``ros2 run`` starts them (APD-SMC, Table I
gains, the testbed's plant, realtime at 1 kHz). The logger and the controller start
first; the simulator starts once both are on the graph, so the logger sees the
controller's first record. Every ``--sample`` seconds the script reads each process's
resident memory (/proc/PID/status) and the rows the logger has written so far; a small
rclpy node in this process listens to ``/diagnostics`` (rates, overruns, stale input).

At the end it stops the simulator first, waits until the controller's own count of
control steps (``commands`` on /diagnostics) stops changing, then stops the controller
and the logger, so the logger has every record. It prints, and checks:

* exit status 0 of every node (SIGINT, as ``ros2 launch`` stops them);
* records the controller published (its ``commands``) = rows the logger wrote, the
  logger's first ``seq`` is 0 and ``lost_records`` is 0: nothing lost;
* resident memory of each node grows by less than ``--max-growth-mb`` after the warm-up;
* the logged rate in the second half after the warm-up differs from the first half by
  less than ``--max-drift-pct`` (a VM that pauses 150 ms now and then makes a short run's
  figure noisy; the short test run turns this check off and asserts the rest).

It also prints the samples the simulator published against the rows logged (steps the
controller never answered: at start-up before it matched the simulator, or samples it
lost on a loaded machine) and the simulator's round-trip figures. Exit status 1 when a
check fails, 2 for bad options.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from crane_control.scenarios import GAINS_FILE, TESTBED_FILE
from crane_control.tools.checkout import INSTALL, PARAMS, ROOT
from crane_control.tools.procs import Proc, executable, json_line
from crane_control.tools.procstat import rss_kb
from crane_control.tools.runs import count_lines, move_node_logs, node_log_folder, read_summary
from crane_control.tools.soak import (
    STATUS_NAMES,
    Monitor,
    floats_after,
    json_text,
    last_int,
    rate_drift,
    rounded,
    spread,
)
from crane_msgs_py.runtime.domain import hold_domain_or_exit

GRAPH_TIMEOUT_S = 60.0
"""Longest wait for the logger and the controller to appear on the graph [s]."""

GRAPH_SETTLE_S = 1.0
"""After both appeared, this long more before the simulator starts [s]: our node seeing
them does not prove they have matched each other yet."""

SETTLE_TIMEOUT_S = 10.0
"""Longest wait for the controller's count to settle after the simulator stopped [s]."""


class _SoakError(Exception):
    """The run cannot go on: the message says why."""


DEFAULT_SAMPLE_S = 10.0
"""Sampling period [s] unless given, and unless a short run needs a shorter one."""


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="scripts/soak", description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=600.0, help="run length [s] (600)")
    p.add_argument(
        "--sample",
        type=float,
        help=f"sampling period [s] ({DEFAULT_SAMPLE_S:g}, or duration/10 if that is shorter; "
        "the rate drift needs at least two periods after the warm-up)",
    )
    p.add_argument(
        "--warmup", type=float, default=30.0, help="memory baseline after [s] (30, at most 1/3)"
    )
    p.add_argument("--max-growth-mb", type=float, default=20.0, help="memory bound [MB] (20)")
    p.add_argument(
        "--max-drift-pct",
        type=float,
        default=1.0,
        help="rate drift bound [%%] (1; inf: print the drift, do not check it)",
    )
    p.add_argument("--out", type=Path, help="run folder (default runs/soak-<date-time>)")
    p.add_argument("--json", type=Path, help="write the figures here too")
    a = p.parse_args(argv)
    if a.sample is None:
        a.sample = min(DEFAULT_SAMPLE_S, a.duration / 10)
    finite = math.isfinite(a.duration) and math.isfinite(a.sample) and math.isfinite(a.warmup)
    if not (finite and a.duration > 0 and a.sample > 0 and a.warmup >= 0):
        p.error("--duration and --sample must be finite and > 0, --warmup finite and >= 0")
    if not (a.max_growth_mb > 0 and a.max_drift_pct > 0):
        p.error("--max-growth-mb and --max-drift-pct must be > 0")
    warmup = min(a.warmup, a.duration / 3)
    if math.isfinite(a.max_drift_pct) and a.duration - warmup < 2 * a.sample:
        p.error(
            f"--duration {a.duration:g} s leaves {a.duration - warmup:g} s after the "
            f"{warmup:g} s warm-up, less than two --sample periods of {a.sample:g} s: the rate "
            f"drift cannot be measured; use --sample {(a.duration - warmup) / 2:g} or less, "
            "or --max-drift-pct inf"
        )
    return a


def main(argv: list[str]) -> int:
    a = parse_args(argv)
    hold_domain_or_exit("scripts/soak")
    warmup = min(a.warmup, a.duration / 3)
    run = a.out or ROOT / "runs" / time.strftime("soak-%Y%m%d-%H%M%S")
    if run.exists():
        print(f"error: {run} exists")
        return 2
    run.parent.mkdir(parents=True, exist_ok=True)
    logs = node_log_folder(run)
    logs.mkdir()
    print(
        f"soak: {a.duration:g} s realtime, sample every {a.sample:g} s, warm-up {warmup:g} s\n"
        f"  run folder {run}\n  ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}"
        f"  load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}",
        flush=True,
    )
    testbed = ["--params-file", str(PARAMS / TESTBED_FILE)]
    procs: dict[str, Proc] = {}
    rcs: dict[str, int] = {}
    samples: list[dict] = []
    csv_state: dict = {}
    monitor: Monitor | None = None
    failure = ""
    records_published: int | None = None
    t0 = time.monotonic()
    try:
        monitor = Monitor()
        procs["logger"] = Proc(
            "logger",
            [
                executable(INSTALL, "crane_control", "logger"),
                "--ros-args",
                "-p",
                f"output_dir:={run}",
            ],
            logs / "logger.log",
        )
        procs["controller"] = Proc(
            "controller",
            [
                executable(INSTALL, "crane_control", "apdsmc"),
                "--ros-args",
                *testbed,
                "--params-file",
                str(PARAMS / GAINS_FILE),
            ],
            logs / "controller.log",
        )
        if not monitor.wait_graph(
            GRAPH_TIMEOUT_S, lambda: all(pr.alive() for pr in procs.values())
        ):
            raise _SoakError("the logger and the controller did not come up")
        time.sleep(GRAPH_SETTLE_S)
        procs["sim"] = Proc(
            "sim",
            [executable(INSTALL, "crane_sim", "sim"), "--ros-args", *testbed],
            logs / "sim.log",
        )
        t0 = time.monotonic()
        while True:
            el = time.monotonic() - t0
            dead = [n for n, pr in procs.items() if not pr.alive()]
            if dead:
                raise _SoakError(f"{dead} exited early")
            rows = count_lines(run / "log.csv", csv_state)
            samples.append(
                {"t": el, "rows": rows, **{n: rss_kb(pr.p.pid) for n, pr in procs.items()}}
            )
            s = samples[-1]
            print(
                f"  {el:6.0f} s  rows {rows:8d}  RSS MB  sim {s['sim'] / 1024:6.1f}  "
                f"controller {s['controller'] / 1024:6.1f}  logger {s['logger'] / 1024:6.1f}",
                flush=True,
            )
            if el >= a.duration:
                break
            time.sleep(min(a.sample, max(0.1, a.duration - el)))
    except _SoakError as e:
        failure = str(e)
    except KeyboardInterrupt:
        failure = "interrupted"
    finally:
        # The plant first: then no sample is left unanswered and the controller's count
        # is final once it stops changing; the logger last, so it has every record.
        if "sim" in procs:
            rcs["sim"] = procs["sim"].stop()
            if monitor is not None:
                records_published = monitor.settled(
                    "controller", "commands", time.monotonic(), SETTLE_TIMEOUT_S
                )
        for n in ("controller", "logger"):
            if n in procs:
                rcs[n] = procs[n].stop()
        if monitor is not None:
            monitor.close()
        if failure:
            print(f"error: {failure}")
            for n, pr in procs.items():
                print(f"--- {n} (exit status {rcs.get(n)}):\n{pr.tail()}")
        move_node_logs(run, logs)

    if not samples:
        return 1
    try:
        timing = json_line(run / "node-sim.log", "LOOP_TIMING")
    except RuntimeError:
        timing = {}
    summary = read_summary(run / "summary.json")
    rows_logged = summary.get("rows_written")
    base = next((s for s in samples if s["t"] >= warmup), samples[0])
    last = samples[-1]
    growth = {n: (last[n] - base[n]) / 1024 for n in procs}
    first_rate, last_rate, drift_pct = rate_drift(samples, warmup)
    hist = {n: monitor.history(n) for n in STATUS_NAMES} if monitor is not None else {}
    t_warm = t0 + warmup
    sim_h, ctl_h = hist.get("sim", []), hist.get("controller", [])
    fig = {
        "command": "scripts/soak " + " ".join(argv),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "load_average_end": [round(v, 2) for v in os.getloadavg()],
        "duration_s": round(last["t"], 1),
        "warmup_s": round(warmup, 1),
        "sim_samples_published": timing.get("samples"),
        "controller_answers_seen_by_sim": timing.get("answers"),
        "missed_updates": timing.get("missed_updates"),
        "rtt_p50_us": timing.get("rtt_p50_us"),
        "rtt_p99_us": timing.get("rtt_p99_us"),
        "records_published": records_published,
        "rows_logged": rows_logged,
        "first_seq": summary.get("first_seq"),
        "last_seq": summary.get("last_seq"),
        "lost_records": summary.get("lost_records"),
        "plant_samples_without_record": summary.get("plant_samples_without_record"),
        "disk_error": summary.get("disk_error"),
        "rss_growth_mb": {n: round(v, 2) for n, v in growth.items()},
        "rss_end_mb": {n: round(last[n] / 1024, 1) for n in procs},
        "rate_first_half_hz": rounded(first_rate, 1),
        "rate_second_half_hz": rounded(last_rate, 1),
        "rate_drift_pct": rounded(drift_pct, 3),
        "sim_rate_hz_after_warmup": spread(floats_after(sim_h, "rate_achieved_hz", t_warm)),
        "controller_rate_hz_after_warmup": spread(floats_after(ctl_h, "control_rate_hz", t_warm)),
        "sim_overruns": last_int(sim_h, "overruns"),
        "sim_skipped_steps": last_int(sim_h, "skipped_steps"),
        "controller_stale_episodes": last_int(ctl_h, "stale_episodes"),
        "exit_status": rcs,
        "monitor_errors": monitor.errors[:5] if monitor is not None else None,
    }
    text = json_text(fig)
    print(text)
    if a.json:
        a.json.write_text(text + "\n")
    problems = []
    if failure:
        problems.append(failure)
    if any(v > a.max_growth_mb for v in growth.values()):
        problems.append(f"memory grew more than {a.max_growth_mb} MB: {growth}")
    if not rows_logged:
        problems.append(f"no rows logged (summary.json: {bool(summary)})")
    if summary.get("lost_records") != 0:
        problems.append(f"the logger lost {summary.get('lost_records')} records")
    if summary.get("first_seq") != 0:
        problems.append(
            f"the logger missed the first records (first seq {summary.get('first_seq')})"
        )
    if records_published is None:
        problems.append("the controller's final count of control steps was not seen")
    elif rows_logged != records_published:
        problems.append(f"rows logged {rows_logged} != records published {records_published}")
    if math.isfinite(a.max_drift_pct):
        if drift_pct is None:
            problems.append(
                f"the rate drift could not be measured (first half {first_rate} Hz, "
                f"second half {last_rate} Hz)"
            )
        elif not abs(drift_pct) <= a.max_drift_pct:
            problems.append(f"rate drifted {drift_pct:.2f} % (bound {a.max_drift_pct:g} %)")
    if set(rcs) != set(STATUS_NAMES) or any(rc != 0 for rc in rcs.values()):
        problems.append(f"exit status {rcs}")
    for pr in problems:
        print("FAIL: " + pr)
    print(f"soak {'FAILED' if problems else 'passed'}: files in {run}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
