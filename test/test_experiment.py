"""The main job, end to end: sim + controller + logger as processes, one run folder out.

Lock-step so the result does not depend on machine load; the real-time run is what
``scripts/experiment`` does by default and what ``scripts/bench`` measures.
"""

import json
import subprocess
import sys

import pandas as pd
import pytest

from crane_control.metrics import METRIC_KEYS
from crane_msgs_py.childproc import die_with_parent

from helpers import ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def run_experiment(*args: str, timeout: float = 150.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "experiment.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        preexec_fn=die_with_parent,  # its nodes die with this session, even in a crash
    )


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp") / "run"
    r = run_experiment("--lockstep", "--duration", "12", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def test_the_run_folder_has_log_params_metrics_and_plot(lockstep_run):
    out, _ = lockstep_run
    for name in ("log.csv", "params.yaml", "metrics.json", "plot.png"):
        assert (out / name).is_file(), (
            f"{name} missing from {sorted(p.name for p in out.iterdir())}"
        )


def test_the_log_has_one_row_per_millisecond_without_gaps(lockstep_run):
    out, _ = lockstep_run
    df = pd.read_csv(out / "log.csv")
    assert len(df) >= 12_000
    assert (df["time_s"].diff().dropna() > 0).all()
    assert df["time_s"].diff().dropna().max() == pytest.approx(1e-3, abs=1e-9)
    assert (df["law"] == "apdsmc").all()


def test_apdsmc_brings_the_trolley_to_0_6_m_and_the_swing_dies_out(lockstep_run):
    out, stdout = lockstep_run
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) >= set(METRIC_KEYS)
    assert abs(m["final_error_m"]) < 0.02
    assert m["residual_swing_deg"] < 0.5
    assert "max swing" in stdout


def test_the_logged_trajectory_equals_the_pure_model_run(lockstep_run):
    # Lock-step through three processes and DDS gives the offline numbers.
    from crane_control.laws import LAWS
    from crane_control.simulate import simulate

    out, _ = lockstep_run
    df = pd.read_csv(out / "log.csv")
    tr = simulate(LAWS["apdsmc"](), duration=12.0)
    n = min(len(df), len(tr.x))
    assert max(abs(df["x_m"].to_numpy()[:n] - tr.x[:n])) < 1e-9
    assert max(abs(df["force_n"].to_numpy()[:n] - tr.force[:n])) < 1e-9


def test_an_existing_run_folder_is_refused(tmp_path):
    (tmp_path / "run").mkdir()
    r = run_experiment("--lockstep", "--duration", "1", "--out", str(tmp_path / "run"))
    assert r.returncode != 0
    assert "exists" in r.stdout + r.stderr


def test_bad_options_are_refused_with_a_reason():
    r = run_experiment("--duration", "-3")
    assert r.returncode == 2 and "--duration must be" in r.stderr
    r = run_experiment("--law", "magic")
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_the_in_process_bringup_gives_the_same_lockstep_run(tmp_path):
    # All three nodes on one executor in one process: the same numbers as the pure model.
    from crane_control.laws import LAWS
    from crane_control.simulate import simulate

    out = tmp_path / "inproc"
    r = run_experiment("--in-process", "--lockstep", "--duration", "3", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    df = pd.read_csv(out / "log.csv")
    assert len(df) == 3000
    tr = simulate(LAWS["apdsmc"](), duration=3.0)
    assert max(abs(df["x_m"].to_numpy() - tr.x[:3000])) < 1e-9
    assert max(abs(df["force_n"].to_numpy() - tr.force[:3000])) < 1e-9
