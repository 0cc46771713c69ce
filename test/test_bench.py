"""scripts/bench's arithmetic: goals judged against the floor of the same run, and the
wake-up price (the figures themselves come from running it, never from a test)."""

from __future__ import annotations

import math

import pytest

from crane_control.tools.bench import add_wake_share, evaluate_goals

from helpers import load_script

bench_wake = load_script("bench_wake")


def _run(floor_p50=400.0, floor_p99=1000.0, floor_missed=10.0, **suite) -> dict:
    s = {
        "rtt_p50_us": 450.0,
        "rtt_p99_us": 1300.0,
        "missed_pct": 14.0,
        "logger_lost": 0,
        "cpu_pct": {"sim": 19.0, "controller": 21.0, "logger": 9.0},
    }
    s.update(suite)
    return {
        "floor": {"rtt_p50_us": floor_p50, "rtt_p99_us": floor_p99, "missed_pct": floor_missed},
        "suite": s,
        "offline": {"realtime_factor": 450.0, "batch1000_s": 3.0},
    }


def _verdicts(data: dict) -> dict[str, str]:
    return {g["key"]: g["verdict"] for g in evaluate_goals(data)}


def test_the_round_trip_and_missed_goals_are_ratios_of_the_floor_of_the_same_run():
    v = _verdicts(_run())
    assert v["suite.rtt_p50_us"] == "PASS"  # 450 <= 1.2 x 400
    assert v["suite.rtt_p99_us"] == "PASS"  # 1300 <= 1.3 x 1000
    assert v["suite.missed_pct"] == "PASS"  # 14 <= 2 x 10
    v = _verdicts(_run(floor_p50=370.0, floor_p99=990.0, floor_missed=6.9))
    assert v["suite.rtt_p50_us"] == "MISS"  # 450 > 444
    assert v["suite.rtt_p99_us"] == "MISS"  # 1300 > 1287
    assert v["suite.missed_pct"] == "MISS"  # 14 > 13.8


def test_a_quiet_floor_still_allows_0_3_percent_of_missed_updates():
    goal = next(
        g
        for g in evaluate_goals(_run(floor_missed=0.1, missed_pct=0.29))
        if g["key"] == "suite.missed_pct"
    )
    assert goal["limit"] == pytest.approx(0.3)
    assert goal["verdict"] == "PASS"


def test_the_cpu_goals_are_absolute_and_a_lost_record_fails():
    v = _verdicts(_run(logger_lost=1))
    assert v["suite.cpu_pct.sim"] == "PASS"  # 19 <= 20
    assert v["suite.cpu_pct.controller"] == "MISS"  # 21 > 20
    assert v["suite.cpu_pct.logger"] == "PASS"
    assert v["suite.logger_lost"] == "MISS"
    assert _verdicts(_run(logger_lost=0, cpu_pct={"logger": 11.0}))["suite.cpu_pct.logger"] == (
        "MISS"
    )


def test_the_in_process_suite_is_judged_against_the_in_process_floor():
    data = _run()
    data["inprocess_floor"] = {"missed_pct": 1.0}
    data["inprocess"] = {"missed_pct": 1.5}
    assert _verdicts(data)["inprocess.missed_pct"] == "PASS"  # 1.5 <= 1.5 x 1.0
    data["inprocess"] = {"missed_pct": 1.6}
    assert _verdicts(data)["inprocess.missed_pct"] == "MISS"


def test_a_phase_that_did_not_run_is_not_judged():
    data = _run()
    del data["offline"]
    v = _verdicts(data)
    assert v["offline.realtime_factor"] == "N/A"
    assert v["offline.batch1000_s"] == "N/A"
    assert v["offline.batch1000_by_law_s.lqr"] == "N/A"


def test_every_law_of_the_registry_has_a_batch_goal():
    data = _run()
    data["offline"]["batch1000_by_law_s"] = {"apdsmc": 2.5, "lqr": 3.5}
    v = _verdicts(data)
    assert v["offline.batch1000_by_law_s.apdsmc"] == "PASS"
    assert v["offline.batch1000_by_law_s.lqr"] == "MISS"  # > 3 s
    assert v["offline.batch1000_by_law_s.pd"] == "N/A"  # not measured


def test_the_cpu_of_waking_is_wakeups_times_the_measured_price():
    data = _run()
    data["wake"] = {"us_per_wakeup": 50.0}
    data["suite"]["wakeups_per_s"] = {"plant": 4000.0, "controller": 3000.0}
    add_wake_share(data)
    assert data["suite"]["wake_cpu_pct"] == {
        "plant": pytest.approx(20.0),  # 4000/s x 50 us = 0.2 s/s
        "controller": pytest.approx(15.0),
    }
    assert "wake_cpu_pct" not in data["floor"]  # no wake-up counts there: nothing made up


def test_the_wake_probe_measures_its_own_wakeups_and_their_cpu():
    r = bench_wake.measure(0.3)
    assert r["duration_s"] >= 0.29  # until the last deadline before 0.3 s
    assert r["wakeups_per_s"] > 100  # it slept to ~300 deadlines
    assert r["cpu_pct"] > 0
    assert math.isfinite(r["us_per_wakeup"]) and r["us_per_wakeup"] > 0
    assert r["us_per_wakeup"] == pytest.approx(1e4 * r["cpu_pct"] / r["wakeups_per_s"], rel=1e-9)


def test_an_existing_out_folder_is_one_line_and_exit_2(tmp_path):
    # refused before anything starts: no node, no file (runs are never overwritten)
    import subprocess
    import sys

    from helpers import ROOT

    out = tmp_path / "bench"
    out.mkdir()
    (out / "kept.txt").write_text("x")
    argv = [sys.executable, str(ROOT / "scripts" / "bench.py"), "--phases", "offline"]
    r = subprocess.run(
        [*argv, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and f"--out {out} exists" in r.stderr, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["kept.txt"]
