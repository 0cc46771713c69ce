"""scripts/probe_inprocess: the in-process bringup runs under it and it names what it timed."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from crane_msgs_py.runtime.childproc import die_with_parent

from helpers import ROOT, fresh_domain_env

pytestmark = [pytest.mark.system]


def test_the_probe_times_the_loops_callbacks_and_counts_the_missed_updates(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "probe_inprocess.py"), "--seconds", "4",
         "--output-dir", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
        env=fresh_domain_env(), preexec_fn=die_with_parent,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    rows = {ln.split()[0]: ln.split()[1:] for ln in out.stdout.splitlines() if ln.strip()}
    # every step of the loop went through the timed controller callback, once per sample
    assert int(rows["ControllerNode._on_joint_state"][0]) > 1000, out.stdout
    assert int(rows["CraneLogger._on_flush"][0]) > 50, out.stdout  # every 10 ms
    missed = re.search(r"^(\d+) missed updates$", out.stdout, re.M)
    assert missed, out.stdout
    timing = re.search(r'"missed_updates": (\d+)', out.stdout + out.stderr)
    assert timing and int(timing.group(1)) == int(missed.group(1))  # the simulator's own count
    assert (tmp_path / "run" / "log.csv").stat().st_size > 0


def test_the_trace_puts_every_call_sample_and_answer_before_a_miss_on_one_time_line(capsys):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import probe_inprocess as probe_module
    finally:
        sys.path.pop(0)
    probe = probe_module.Probe(trace=True)
    us = 1_000
    miss = 10_000_000
    probe.note("CraneSimNode._pace", miss - 1_050 * us, miss - 1_000 * us)  # short: kept too
    probe.calls.append((miss - 1_010 * us, miss - 1_010 * us, "sample published"))
    probe.calls.append((miss - 850 * us, miss - 850 * us, "answer taken: arrived 175 us ago"))
    probe.note("gc generation 0", miss - 2_000 * us, miss - 1_900 * us)  # too early: left out
    probe.misses.append(miss)
    probe.report()
    out = capsys.readouterr().out
    lines = out[out.index("1 missed updates") :].splitlines()[2:]
    assert [ln[27:] for ln in lines] == [  # the name column
        "CraneSimNode._pace[MainThread]",
        "sample published",
        "answer taken: arrived 175 us ago",
    ], out
    assert lines[0].split()[0] == "-1050"
