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
