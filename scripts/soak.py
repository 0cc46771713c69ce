"""Soak: simulator + controller + logger in real time for a long run, watched for leaks.

    scripts/soak --duration 600          # the 10-minute soak of issue 8 (row 18)
    scripts/soak --duration 20 --json f  # the short version CI runs

Every ``--sample`` seconds it reads each process's resident memory (/proc/PID/status)
and the rows the logger has written so far; at the end it compares rows logged with the
samples the simulator published and the records the controller numbered, and prints
memory growth and the rate in the first and the last window (drift). Exit status 1 when
a bound is broken: memory growth over ``--max-growth-mb`` after the warm-up, a lost
record, or a rate drift over 1 %.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment import PARAMS, ROOT, Proc, exe


def rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def count_lines(path: Path, state: dict) -> int:
    """Data rows of a growing CSV, reading only what was appended since the last call."""
    try:
        with open(path, "rb") as f:
            f.seek(state.get("pos", 0))
            chunk = f.read()
    except OSError:
        return 0
    # count whole lines only; a half-written last line is counted next time
    nl = chunk.count(b"\n")
    if nl:
        state["pos"] = state.get("pos", 0) + chunk.rfind(b"\n") + 1
        state["lines"] = state.get("lines", 0) + nl
    return max(0, state.get("lines", 0) - 1)  # minus the header


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="scripts/soak", description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=600.0, help="run length [s] (600)")
    p.add_argument("--sample", type=float, default=10.0, help="sampling period [s] (10)")
    p.add_argument("--warmup", type=float, default=30.0, help="memory baseline after [s]")
    p.add_argument("--max-growth-mb", type=float, default=20.0, help="memory bound [MB]")
    p.add_argument("--out", type=Path, help="run folder (default runs/soak-<date-time>)")
    p.add_argument("--json", type=Path, help="write the figures here too")
    a = p.parse_args(argv)
    if a.duration <= 0 or a.sample <= 0:
        p.error("--duration and --sample must be > 0")
    warmup = min(a.warmup, a.duration / 3)
    run = a.out or ROOT / "runs" / time.strftime("soak-%Y%m%d-%H%M%S")
    if run.exists():
        print(f"error: {run} exists")
        return 2
    run.parent.mkdir(parents=True, exist_ok=True)
    logs = run.parent / f".{run.name}.nodes"
    logs.mkdir()
    testbed = ["--params-file", str(PARAMS / "testbed.yaml")]
    procs = {
        "logger": Proc(
            "logger",
            [exe("crane_control", "logger"), "--ros-args", "-p", f"output_dir:={run}"],
            logs / "logger.log",
        ),
        "controller": Proc(
            "controller",
            [
                exe("crane_control", "apdsmc"),
                "--ros-args",
                *testbed,
                "--params-file",
                str(PARAMS / "table1.yaml"),
            ],
            logs / "controller.log",
        ),
        "sim": Proc("sim", [exe("crane_sim", "sim"), "--ros-args", *testbed], logs / "sim.log"),
    }
    t0 = time.monotonic()
    samples: list[dict] = []
    csv_state: dict = {}
    try:
        while True:
            el = time.monotonic() - t0
            dead = [n for n, pr in procs.items() if not pr.alive()]
            if dead:
                print(f"error: {dead} exited early")
                for n in dead:
                    print(procs[n].tail())
                return 1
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
    finally:
        rcs = {n: procs[n].stop() for n in ("sim", "controller", "logger")}
    for f in logs.iterdir():
        f.rename(run / f"node-{f.name}")
    logs.rmdir()

    timing = {}
    m = re.search(r"LOOP_TIMING (\{.*\})", (run / "node-sim.log").read_text(errors="replace"))
    if m:
        timing = json.loads(m.group(1))
    summary = (
        json.loads((run / "summary.json").read_text()) if (run / "summary.json").exists() else {}
    )
    rows_logged = summary.get("rows_written")
    base = next((s for s in samples if s["t"] >= warmup), samples[0])
    last = samples[-1]
    growth = {n: (last[n] - base[n]) / 1024 for n in procs}
    # Rate drift: rows per second over the first and the second half of the run after
    # the warm-up (windows of one sample are too noisy on a VM that pauses 150 ms).
    after = [s for s in samples if s["t"] >= warmup] or samples
    mid = after[len(after) // 2]

    def rate(a_: dict, b: dict) -> float:
        return (b["rows"] - a_["rows"]) / (b["t"] - a_["t"]) if b["t"] > a_["t"] else float("nan")

    first_rate, last_rate = rate(after[0], mid), rate(mid, after[-1])
    drift_pct = 100.0 * (last_rate - first_rate) / first_rate if first_rate else float("nan")
    fig = {
        "duration_s": round(last["t"], 1),
        "sim_samples_published": timing.get("samples"),
        "controller_answers_seen_by_sim": timing.get("answers"),
        "missed_updates": timing.get("missed_updates"),
        "rtt_p50_us": timing.get("rtt_p50_us"),
        "rtt_p99_us": timing.get("rtt_p99_us"),
        "rows_logged": rows_logged,
        "lost_records": summary.get("lost_records"),
        "plant_samples_without_record": summary.get("plant_samples_without_record"),
        "rss_growth_mb": {n: round(v, 2) for n, v in growth.items()},
        "rss_end_mb": {n: round(last[n] / 1024, 1) for n in procs},
        "rate_first_half_hz": round(first_rate, 1),
        "rate_second_half_hz": round(last_rate, 1),
        "rate_drift_pct": round(drift_pct, 3),
        "exit_status": rcs,
    }
    print(json.dumps(fig, indent=2))
    if a.json:
        a.json.write_text(json.dumps(fig, indent=2) + "\n")
    problems = []
    if any(v > a.max_growth_mb for v in growth.values()):
        problems.append(f"memory grew more than {a.max_growth_mb} MB: {growth}")
    if summary.get("lost_records"):
        problems.append(f"the logger lost {summary['lost_records']} records")
    if abs(drift_pct) > 1.0:
        problems.append(f"rate drifted {drift_pct:.2f} %")
    if any(rc != 0 for rc in rcs.values()):
        problems.append(f"exit status {rcs}")
    for pr in problems:
        print("FAIL: " + pr)
    print(f"soak {'FAILED' if problems else 'passed'}: files in {run}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
