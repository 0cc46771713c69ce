"""The design tools as a user runs them: on a 2-worker Dask LocalCluster (the same CSV as
in-process), interrupted with Ctrl-C (a valid CSV of the rows done), and the tuned gains
through the simulator, controller and logger nodes in lock-step (the pure model's numbers).
Tiny studies (2 x 2 plants, 2 s runs), each bounded in time."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from crane_control.metrics import METRIC_KEYS
from crane_control.tools import robustness
from crane_msgs_py.runtime.childproc import die_with_parent

from helpers import NodeProcess, fresh_domain_env

pytestmark = pytest.mark.system

GRID = ["--law", "pd", "--grid", "payload_mass=0.5:3:2", "cable_length=0.4:1.2:2"]


def run(args, timeout):
    return subprocess.run(
        [sys.executable, "-m", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env=fresh_domain_env(),  # --ros runs pick a domain of their own, as from a shell
        preexec_fn=die_with_parent,
    )


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_local_dask_cluster_gives_the_same_csv_as_in_process(tmp_path):
    args = [*GRID, "--duration", "2", "--quiet", "--no-plots"]
    assert robustness.main([*args, "--out", str(tmp_path / "here")]) == 0
    r = run(
        [
            "crane_control.tools.robustness",
            *args,
            "--scheduler",
            "local",
            "--workers",
            "2",
            "--out",
            str(tmp_path / "dask"),
        ],
        timeout=360,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    here = (tmp_path / "here" / "robustness.csv").read_text()
    assert len(here.splitlines()) == 5
    assert (tmp_path / "dask" / "robustness.csv").read_text() == here


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_ctrl_c_leaves_a_valid_csv_of_the_rows_done(tmp_path):
    out = tmp_path / "rb"
    argv = [
        sys.executable,
        "-m",
        "crane_control.tools.robustness",
        "--law",
        "pd",
        "--grid",
        "payload_mass=0.5:3:100",
        "cable_length=0.4:1.2:100",
        "--quiet",
        "--out",
        str(out),
    ]
    p = NodeProcess(argv, tmp_path / "rb.log")
    csv = out / "robustness.csv"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and p.alive():
        if csv.is_file() and len(csv.read_text().splitlines()) > 1:
            break
        time.sleep(0.05)
    p.signal(signal.SIGINT)
    assert p.wait(60) == 130, p.output()[-2000:]
    df = pd.read_csv(csv)
    assert list(df.columns) == ["law", "payload_mass", "cable_length", *METRIC_KEYS]
    assert 0 < len(df) < 10_000 and len(df) % 100 == 0  # whole tasks only
    assert df.notna()[["law", "payload_mass", "max_swing_deg"]].all().all()
    assert f"holds the {len(df)} rows done" in p.output()
    p.stop()


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_tuned_gains_through_the_nodes_in_lockstep_equal_the_pure_model(tmp_path):
    out = tmp_path / "t"
    r = run(
        [
            "crane_control.tools.tune",
            "--law",
            "pd",
            "--budget",
            "9",
            "--plants",
            "0",
            "--cases",
            "nominal",
            "--duration",
            "2",
            "--quiet",
            "--out",
            str(out),
        ],
        timeout=360,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    assert rep["gains_tuned"] != rep["gains_initial"]  # the run used the file's gains
    assert rep["ros"]["equal"], rep["ros"]["verdict"]
    assert rep["ros"]["metrics_ros"]["max_swing_deg"] == pytest.approx(
        rep["metrics_tuned"]["nominal"]["max_swing_deg"], abs=1e-9
    )
    assert (out / "ros-nominal" / "log.csv").is_file()
