"""scripts/compare: every law x every case on the pure model, from the params/ files."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest

from crane_control.laws import LAWS
from crane_control.scenarios import CASES, load_case, table1_gains
from crane_control.tools.compare import default_out, parse_selection
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_sim.model import CraneParams

from helpers import ROOT, fresh_domain_env, load_script

SCRIPT = ROOT / "scripts" / "compare.py"
PARAMS = ROOT / "params"


@pytest.fixture(scope="module")
def compare():
    return load_script("compare")


def test_cases_come_from_the_params_files_and_the_laws_keep_the_nominal_plant():
    # what the registry says each case changes is what its file changes
    for case in CASES.values():
        plant, disturbance, nominal, target = load_case(case.name, PARAMS)
        assert plant == CraneParams(**case.plant_changes)
        assert nominal == CraneParams()
        assert target == 0.6
        assert (disturbance is not None) == (case.disturbance is not None)
        if disturbance is not None:
            d = case.disturbance
            assert (disturbance.start, disturbance.end) == (d.start, d.end)
            assert disturbance.force == pytest.approx(d.force, rel=1e-5)


def test_table1_gains_are_read_for_every_law():
    gains = table1_gains(PARAMS)
    assert set(gains) == set(LAWS)
    assert gains["apdsmc"]["sigma"] == (20.0, 20.0, 20.0)
    for law, g in gains.items():
        assert LAWS[law].validate(g) == ""


def test_compare_writes_csv_markdown_and_one_figure_per_case(tmp_path):
    out = tmp_path / "cmp"
    r = subprocess.run(
        [sys.executable, SCRIPT, "--out", str(out), "--duration", "2"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(LAWS) * len(CASES)
    assert {(row["case"], row["law"]) for row in rows} == {(c, law) for c in CASES for law in LAWS}
    assert all(math.isfinite(float(row["max_swing_deg"])) for row in rows)
    md = (out / "metrics.md").read_text()
    assert md.count("| apdsmc |") == len(CASES) and "settling_time_s" in md
    for case in CASES:
        png = out / f"compare-{case}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    # an existing, non-empty folder is never overwritten
    again = subprocess.run(
        [sys.executable, SCRIPT, "--out", str(out), "--duration", "1", "--no-plots"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert again.returncode == 2 and "exists" in again.stderr


@pytest.mark.parametrize(
    "args, says",
    [
        (["--cases", ""], "--cases '' selects nothing"),
        (["--laws", ","], "--laws ',' selects nothing"),
        (["--laws", " , "], "selects nothing"),
        (["--laws", "apdsmc,lqrr"], "unknown name 'lqrr' (did you mean lqr?)"),
        (["--cases", "heavy"], "unknown name 'heavy' (did you mean heavy_payload?)"),
        (["--dt", "30"], "--dt must be in (0, 0.01] s, got 30"),
        (["--dt", "0.011"], "--dt must be in (0, 0.01] s"),
        (["--dt", "0"], "--dt must be in (0, 0.01] s"),
        (["--dt", "nan"], "--dt must be in (0, 0.01] s"),
        (["--duration", "inf"], "--duration must be in (0, 3600] s"),
        (["--duration", "0.001", "--dt", "0.002"], "longer than --duration"),
        (["--ros", "--dt", "0.002"], "use --dt 0.001"),
    ],
)
def test_nonsense_options_are_refused_before_anything_runs(compare, tmp_path, capsys, args, says):
    out = tmp_path / "cmp"
    with pytest.raises(SystemExit) as e:
        compare.main(["--out", str(out), "--no-plots", *args])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("scripts/compare: error: ") and says in err[-1], err
    assert not out.exists()  # nothing was created


def test_a_selection_keeps_its_order_once_each_and_ignores_blanks():
    assert parse_selection(" lqr, apdsmc,lqr,", ["apdsmc", "lqr"], "laws") == (
        ["lqr", "apdsmc"],
        "",
    )


def test_default_folders_of_compares_started_at_the_same_moment_never_collide(tmp_path):
    import datetime as dt

    now = dt.datetime(2026, 5, 1, 10, 0, 0, 123456)
    first = default_out(tmp_path, now)
    second = default_out(tmp_path, now)
    third = default_out(tmp_path, now)
    assert first.name == "compare-20260501-100000-123456"
    assert (second.name, third.name) == (f"{first.name}-2", f"{first.name}-3")
    assert all(p.is_dir() and not any(p.iterdir()) for p in (first, second, third))


@pytest.mark.system
@pytest.mark.slow
def test_compare_through_the_ros_nodes_gives_the_same_numbers_as_the_pure_model(tmp_path):
    # Case 3 needs the push (8-9 s) inside the run: 10 s of APD-SMC, three processes.
    r = subprocess.run(
        [
            sys.executable,
            SCRIPT,
            "--ros",
            "--laws",
            "apdsmc",
            "--cases",
            "disturbance",
            "--duration",
            "10",
            "--no-plots",
            "--out",
            str(tmp_path / "cmp"),
        ],
        capture_output=True,
        text=True,
        timeout=170,
        stdin=subprocess.DEVNULL,
        env=fresh_domain_env(),  # a domain of its own, as from a shell
        preexec_fn=die_with_parent,  # its nodes die with this session, even in a crash
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "the same numbers" in r.stdout
    assert (tmp_path / "cmp" / "ros" / "disturbance-apdsmc" / "log.csv").is_file()
