"""A run's report (crane_control.report) covers the whole run: every part file of the log.

Pure: the part files are written by the logger's own writer (crane_control.csvlog.runlog.RunLog)
from synthetic records; no ROS.
"""

from __future__ import annotations

import pandas as pd
import pytest
from test_csvlog import APDSMC, HEADER, LQR, record

from crane_control.csvlog.runlog import RunLog
from crane_control.laws import LAW_NAMES
from crane_control.report import load_run_log, log_parts, plot_run, run_metrics


def write_run(folder, segments):
    """A run folder whose records switch law at each segment: ``[(labels, law, n), ...]``."""
    log = RunLog(folder, HEADER, LAW_NAMES)
    i = 0
    for labels, law, n in segments:
        for _ in range(n):
            log.add_record(labels, record(i, labels, law=law))
            i += 1
    log.close(interrupted=False)
    return i


def test_a_law_switch_mid_run_is_reported_over_every_part_in_order(tmp_path):
    run = tmp_path / "run"
    n = write_run(run, [(APDSMC, "apdsmc", 100), (LQR, "lqr", 50), (APDSMC, "apdsmc", 10)])
    df, files = load_run_log(run)
    assert [f.name for f in files] == ["log.csv", "log.part2.csv", "log.part3.csv"]
    assert len(df) == n == 160
    assert (df["time_s"].diff().dropna() > 0).all()
    assert df["time_s"].iloc[-1] == pytest.approx(0.159)
    assert df["law"].tolist() == ["apdsmc"] * 100 + ["lqr"] * 50 + ["apdsmc"] * 10
    # the columns every part has, in the first part's order; APD-SMC's own are left out
    assert list(df.columns) == list(pd.read_csv(run / "log.part2.csv").columns)
    assert "P_hat_1_kg" not in df.columns


def test_the_metrics_of_a_switched_run_end_at_its_last_row_not_at_the_switch(tmp_path):
    run = tmp_path / "run"
    write_run(run, [(APDSMC, "apdsmc", 300), (LQR, "lqr", 200)])
    df, _ = load_run_log(run)
    whole = run_metrics(df)
    first_part = run_metrics(pd.read_csv(run / "log.csv"))
    last = df.iloc[-1]
    assert whole["final_error_m"] == pytest.approx(last["x_m"] - last["target_m"])
    assert whole["final_error_m"] != pytest.approx(first_part["final_error_m"])
    assert whole["peak_force_n"] == pytest.approx(df["force_n"].abs().max())
    plot_run(df, tmp_path / "plot.png")  # draws the whole run (no estimates column)
    assert (tmp_path / "plot.png").stat().st_size > 0


def test_parts_are_ordered_by_number_not_by_name(tmp_path):
    run = tmp_path / "run"
    segs = [(APDSMC, "apdsmc", 3) if k % 2 == 0 else (LQR, "lqr", 3) for k in range(11)]
    write_run(run, segs)
    names = [f.name for f in log_parts(run)]
    assert names == ["log.csv"] + [f"log.part{k}.csv" for k in range(2, 12)]
    df, _ = load_run_log(run)
    assert (df["time_s"].diff().dropna() > 0).all() and len(df) == 33


def test_a_run_without_a_switch_reads_as_log_csv_alone(tmp_path):
    run = tmp_path / "run"
    write_run(run, [(APDSMC, "apdsmc", 20)])
    df, files = load_run_log(run)
    assert [f.name for f in files] == ["log.csv"] and "P_hat_1_kg" in df.columns


def test_a_folder_without_a_log_is_an_error_naming_it(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no log\.csv"):
        load_run_log(tmp_path)
