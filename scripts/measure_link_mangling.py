"""The driver behind a mangling link: where does it start to fault, and what does the board get?

Started by ``scripts/measure_link_mangling`` (which sets up the ROS environment). Per rate:
``fake_testbed``, the UDP mangler (:mod:`crane_control.tools.mangler`: drop, duplicate, bit
flips, truncation, replay, injection, each way alike, seeded) between it and ``driver``
(default timeouts and limits, ``autostart``), and ``apdsmc`` (Table I gains, p_d = 0.6 m,
``max_gap`` 0.2 s as in the closed-loop test); the driver is activated, and the run lasts
``--duration`` seconds or until the driver latches a fault. Printed per rate: the datagrams
mangled, the outcome (the trolley's end position, or the fault and how long after
activation), and what the board received: the largest |force| and the non-finite commands
(counted by the emulator), against the driver's ``max_force``. Exit status 1 if the board
ever received a non-finite command or one above ``max_force``, or 3 s after a fault the
board was still armed or applying a force; 2 for bad options.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from crane_control.driver_config import DriverConfig
from crane_control.tools.checkout import INSTALL
from crane_control.tools.failsafe_rig import Board, Operator, wait
from crane_control.tools.mangler import UdpMangler
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_msgs_py.runtime.domain import hold_domain_or_exit

MAX_FORCE = DriverConfig().max_force
FAULT_LINE = re.compile(r"\[(\d+\.\d+)\] \[crane_driver\]: FAULT (\w+)")


def exe(package: str, name: str) -> Path:
    return INSTALL / package / "lib" / package / name


def start(argv: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        argv,
        stdout=open(log, "wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=die_with_parent,
    )


def stop(p: subprocess.Popen) -> None:
    for sig in (signal.SIGINT, signal.SIGKILL):
        if p.poll() is None:
            os.killpg(p.pid, sig)
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                continue


def one_rate(rate: float, seed: int, a, op: Operator, tmp: Path) -> dict:
    d = tmp / f"rate-{rate:g}"
    d.mkdir()
    board = Board(d, a.realtime_priority, str(exe("crane_sim", "fake_testbed")))
    mangler = UdpMangler(board.info["udp_port"], rate, seed, a.burst).start()
    link = ["-p", "transport:=udp", "-p", f"udp_port:={mangler.port}", "-p", "autostart:=true"]
    rt = ["-p", f"realtime_priority:={a.realtime_priority}"]
    drv = start([str(exe("crane_control", "driver")), "--ros-args", *link, *rt], d / "driver.log")
    ctl = start(
        [str(exe("crane_control", "apdsmc")), "--ros-args", "-p", "max_gap:=0.2"],
        d / "controller.log",
    )
    out: dict = {"rate": rate, "seed": seed}
    try:
        if not wait(lambda: op.lifecycle.get_state() == "inactive" or drv.poll() is not None, 20):
            out["outcome"] = "driver not configured"
            return out
        if drv.poll() is not None:
            out["outcome"] = f"configure refused (exit {drv.returncode})"
            return out
        armed = wait(lambda: op.arm()[0], 20.0, 0.2)
        t_arm = time.time()
        if not armed:
            out["outcome"] = f"not armed: {op.arm()[1]}"
            return out
        time.sleep(0.3)
        wait(lambda: not board.control("status")["armed"], a.duration, 0.1)
        text = (d / "driver.log").read_text(errors="replace")
        m = FAULT_LINE.search(text)
        if m:
            out["outcome"] = "fault"
            out["fault"] = m.group(2)
            out["fault_after_ms"] = round((float(m.group(1)) - t_arm) * 1e3)
            time.sleep(3.0)  # 0 N: friction stops the trolley (a swinging payload drags it)
            after = board.control("status")
            out["x_dot_3s_after"] = after["x_dot"]
            out["safe_3s_after"] = after["applied_force"] == 0.0 and not after["armed"]
        else:
            out["outcome"] = "ran"
        st = board.control("status")
        out.update(x=round(st["x"], 4), theta=round(st["theta"], 4))
    finally:
        st = board.control("status")
        out["board"] = {
            k: st[k] for k in ("commands", "rejected_commands", "max_abs_command", "udp_rx")
        }
        out["mangled_to_board"] = mangler.mangled("to_board")
        out["mangled_to_host"] = mangler.mangled("to_host")
        for p in (ctl, drv):
            stop(p)
        mangler.stop()
        board.stop()
    return out


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="scripts/measure_link_mangling", description=__doc__)
    p.add_argument(
        "--rates", default="0,0.01,0.02,0.05,0.1,0.15,0.3", help="fractions, comma-separated"
    )
    p.add_argument("--duration", type=float, default=25.0, help="longest run per rate [s] (25)")
    p.add_argument("--seed", type=int, default=1, help="the mangler's seed (1)")
    p.add_argument(
        "--burst", type=int, default=1, help="datagrams per mangling event (1; 100: outages)"
    )
    p.add_argument("--realtime-priority", type=int, default=50, help="driver and board (50)")
    p.add_argument("--json", type=Path, help="write the results here")
    a = p.parse_args(argv)
    try:
        rates = [float(r) for r in a.rates.split(",")]
    except ValueError:
        p.error(f"--rates must be numbers separated by commas, got {a.rates!r}")
    if not all(0.0 <= r <= 1.0 for r in rates) or a.duration <= 0 or a.burst < 1:
        p.error("every rate must be within [0, 1], --duration > 0 and --burst >= 1")
    hold_domain_or_exit("scripts/measure_link_mangling")
    tmp = Path(tempfile.mkdtemp(prefix="mangling-"))
    print(f"measure_link_mangling: rates {rates}, burst {a.burst}, seed {a.seed}, logs in {tmp}; "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip
    op = Operator()
    results, bad = [], False
    try:
        for rate in rates:
            r = one_rate(rate, a.seed, a, op, tmp)
            results.append(r)
            b = r["board"]
            unsafe = b["rejected_commands"] > 0 or b["max_abs_command"] > MAX_FORCE
            not_safe = r.get("outcome") == "fault" and not r["safe_3s_after"]
            bad |= unsafe or not_safe
            what = r["outcome"]
            if what == "fault":
                what += (
                    f" {r['fault']} after {r['fault_after_ms']} ms "
                    f"(3 s later: x_dot {r['x_dot_3s_after']:+.4f} m/s, "
                    f"{'0 N, disarmed' if r['safe_3s_after'] else 'NOT SAFE'})"
                )
            if "x" in r:
                what += f", x = {r['x']:.3f} m"
            print(
                f"rate {rate:5.3f}: mangled {r['mangled_to_board']} to board, "
                f"{r['mangled_to_host']} to host; {what}; board received {b['commands']} "
                f"commands, max |F| {b['max_abs_command']:.2f} N (max_force {MAX_FORCE:g}), "
                f"{b['rejected_commands']} non-finite",
                flush=True,
            )  # fmt: skip
    finally:
        op.close()
    if a.json:
        a.json.write_text(
            json.dumps({"load_average_end": os.getloadavg(), "results": results}, indent=1)
        )
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
