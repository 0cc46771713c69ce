"""The design tools on tiny studies: plant grids and samples, the search space from the
gain schema, the cost, and the two command lines (robustness, tune) with their bad input
refused in one line, exit 2, nothing written. Pure (the ROS check: test_design_system)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from crane_control.design import grid as gr
from crane_control.design.cost import DEFAULT_WEIGHTS, DIVERGED, parse_weights, run_costs
from crane_control.design.kernel import COLUMNS
from crane_control.design.space import SpaceError, parse_gain_range, search_space
from crane_control.laws import LAWS
from crane_control.metrics import METRIC_KEYS
from crane_control.paramfiles import check_files
from crane_control.tools import robustness, tune
from crane_sim.model import CraneParams

TINY = ["--duration", "2", "--quiet"]


def test_grid_axis_and_the_plants_of_a_grid():
    ax = gr.parse_axis("payload_mass=0.5:3.0:11")
    assert ax.name == "payload_mass" and len(ax.values) == 11
    assert (ax.values[0], ax.values[-1]) == (0.5, 3.0)
    plants = gr.grid_plants([ax, gr.parse_axis("cable_length=0.4:1.2:9")], CraneParams())
    assert len(plants) == 99
    assert (plants[0].payload_mass, plants[0].cable_length) == (0.5, 0.4)
    assert (plants[1].payload_mass, plants[1].cable_length) == (0.5, 0.5)  # 2nd axis fastest
    assert plants[0].trolley_mass == CraneParams().trolley_mass


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("payload_mass=0.5:3.0", "NAME=start:stop:count"),
        ("payload_mas=0.5:3:4", "did you mean payload_mass"),
        ("payload_mass=0.5:x:4", "stop 'x' is not a number"),
        ("payload_mass=0.5:3:0", "count must be"),
        ("payload_mass=0.5:3:2.5", "not a whole number"),
        ("cable_length=0.01:1:3", "outside its range"),
        ("friction_coulomb=3:nan:4", "must be finite"),
    ],
)
def test_bad_grid_specs_name_the_problem(spec, says):
    with pytest.raises(gr.SpecError, match=says):
        gr.parse_axis(spec)


def test_the_same_seed_gives_the_same_plants_within_the_ranges():
    a = gr.sample_plants(gr.DEFAULT_RANGES, 50, 7, CraneParams())
    assert a == gr.sample_plants(gr.DEFAULT_RANGES, 50, 7, CraneParams())
    assert a != gr.sample_plants(gr.DEFAULT_RANGES, 50, 8, CraneParams())
    for name, (lo, hi) in gr.DEFAULT_RANGES.items():
        vals = [getattr(p, name) for p in a]
        assert lo <= min(vals) and max(vals) <= hi and max(vals) - min(vals) > 0.5 * (hi - lo)


def test_search_space_is_the_schema_gains_the_law_reads():
    apd = search_space("apdsmc", {}, CraneParams())
    labels = [d.label for d in apd.dims]
    assert labels[:5] == ["k_p", "k_d", "k_s", "gamma", "alpha"]
    assert {"sigma[0]", "sigma[1]", "sigma[2]"} <= set(labels)
    assert "transfer_tau" not in labels and "use_sign" not in labels
    k_p = apd.dims[0]
    assert k_p.lo > 0.0 and k_p.hi == LAWS["apdsmc"].gain_spec("k_p").hi  # strict_lo
    # LQR's weights only act with synthesize on: without it they are not searched
    lqr = [d.label for d in search_space("lqr", {}, CraneParams()).dims]
    assert lqr == ["k1", "k2", "k3", "k4"]
    syn = [d.label for d in search_space("lqr", {"synthesize": True}, CraneParams()).dims]
    assert "q_x" in syn and "k1" not in syn
    # the start point maps back to the starting gains
    g = apd.gains(apd.start())
    for k, v in LAWS["apdsmc"].default_gains().items():
        assert np.allclose(g[k], v, rtol=1e-12) if not isinstance(v, bool) else g[k] == v


def test_gain_ranges_must_lie_within_the_schema():
    assert parse_gain_range("lqr", "k1=1:200") == ("k1", 1.0, 200.0)
    for spec, says in [
        ("k1=-5:200", "outside the schema"),
        ("k9=1:2", "no numeric gain 'k9'"),
        ("k1=3:2", "lo <= hi"),
        ("k1", "NAME=lo:hi"),
    ]:
        with pytest.raises(SpaceError, match=says):
            parse_gain_range("lqr", spec)
    space = search_space("lqr", {}, CraneParams(), {"k1": (1.0, 20.0)})
    assert math.sinh(space.start()[0]) == pytest.approx(20.0)  # 35 clipped into the range


def test_cost_terms_constraint_and_divergence():
    row = np.zeros(len(COLUMNS))
    row[COLUMNS.index("settling_time_s")] = 10.0
    row[COLUMNS.index("max_swing_deg")] = 5.0
    row[COLUMNS.index("final_error_m")] = -0.02
    row[COLUMNS.index("effort_n2s")] = 1000.0
    row[COLUMNS.index("peak_raw_force_n")] = 50.0
    w = dict(DEFAULT_WEIGHTS)
    m = np.array([row, row, row, row])
    m[1, COLUMNS.index("settling_time_s")] = math.nan  # never settled: 2 x duration
    m[2, COLUMNS.index("peak_raw_force_n")] = 150.0  # asks 50 % more than max_force
    m[3, COLUMNS.index("diverged")] = 1.0
    j = run_costs(m, w, 20.0, 100.0)
    assert j[0] == pytest.approx(3.1)
    assert j[1] == pytest.approx(3.1 + 3.0)
    assert j[2] == pytest.approx(3.1 + 10.0 * 1.5)
    assert j[3] == DIVERGED
    assert parse_weights("effort=0,worst=1")["effort"] == 0.0
    for bad in ("worst=2", "swng=1", "effort=x", "settling=-1"):
        with pytest.raises(ValueError, match="--weights"):
            parse_weights(bad)


def test_robustness_writes_csv_summary_and_heatmaps(tmp_path):
    out = tmp_path / "rb"
    argv = [
        "--law",
        "pd,lqr",
        "--grid",
        "payload_mass=0.5:3:2",
        "cable_length=0.4:1.2:2",
        "--out",
        str(out),
        *TINY,
    ]
    assert robustness.main(argv) == 0
    df = pd.read_csv(out / "robustness.csv")
    assert list(df.columns) == ["law", "payload_mass", "cable_length", *METRIC_KEYS]
    assert list(df.law) == ["pd"] * 4 + ["lqr"] * 4
    assert sorted(set(df.payload_mass)) == [0.5, 3.0]
    summary = (out / "summary.md").read_text()
    assert "| pd | 4 |" in summary and "| lqr | 4 |" in summary
    for law in ("pd", "lqr"):
        for m in ("max_swing_deg", "settling_time_s", "final_error_m"):
            assert (out / f"heatmap-{law}-{m}.png").stat().st_size > 1000
    assert (out / "heatmaps.png").is_file()


def test_robustness_monte_carlo_is_reproducible(tmp_path):
    args = ["--law", "lqr", "--samples", "3", "--seed", "4", "--range", "payload_mass=1:2", *TINY]
    assert robustness.main([*args, "--out", str(tmp_path / "a")]) == 0
    assert robustness.main([*args, "--out", str(tmp_path / "b")]) == 0
    a = (tmp_path / "a" / "robustness.csv").read_text()
    assert a == (tmp_path / "b" / "robustness.csv").read_text()
    assert a.splitlines()[0] == "law,payload_mass," + ",".join(METRIC_KEYS)
    assert len(a.splitlines()) == 4


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--grid", "payload_mass=0.5:3"], "NAME=start:stop:count"),
        (["--grid", "payload_mas=0.5:3:4"], "unknown plant parameter"),
        (["--grid", "cable_length=0.4:99:4"], "outside its range"),
        (["--law", "apdmsc", "--grid", "payload_mass=1:2:2"], "unknown name 'apdmsc'"),
        (["--samples", "0"], "--samples must be"),
        (["--samples", "3", "--range", "gravity=0:9"], "outside its range"),
        (["--grid", "payload_mass=1:2:2", "--samples", "3"], "either --grid"),
        (["--grid", "payload_mass=1:2:2", "--duration", "0"], "--duration"),
    ],
)
def test_robustness_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, argv, says):
    out = tmp_path / "rb"
    assert robustness.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1 and err.startswith("scripts/robustness")
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--law", "apdsmc", "--budget", "0"], "--budget must be"),
        (["--law", "nolaw"], "unknown name 'nolaw'"),
        (["--law", "lqr", "--gain-range", "k1=-1:5"], "outside the schema"),
        (["--law", "lqr", "--weights", "swing=-1"], "--weights"),
        (["--law", "lqr", "--plant-range", "payload_mass=0:5"], "outside its range"),
        (["--law", "lqr", "--cases", "nominal,windy"], "unknown name 'windy'"),
    ],
)
def test_tune_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, argv, says):
    out = tmp_path / "t"
    assert tune.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1 and err.startswith("scripts/tune")
    assert not out.exists()


def test_tune_improves_writes_a_checked_params_file_and_is_reproducible(tmp_path):
    args = [
        "--law",
        "pd",
        "--budget",
        "17",
        "--plants",
        "2",
        "--seed",
        "3",
        "--no-ros",
        "--cases",
        "nominal,heavy_payload",
        *TINY,
    ]
    assert tune.main([*args, "--out", str(tmp_path / "a")]) == 0
    rep = json.loads((tmp_path / "a" / "report.json").read_text())
    assert rep["evaluations"] == 17  # the start + two generations of 8
    assert rep["cost_tuned"] < rep["cost_initial"]
    assert rep["gains_initial"]["k_p"] == 40.0 and rep["gains_tuned"] != rep["gains_initial"]
    assert set(rep["metrics_tuned"]) == {"nominal", "heavy_payload", "plant-0", "plant-1"}
    assert check_files([tmp_path / "a" / "gains.yaml"]) == []
    from crane_control.design.gainfile import read_gains

    back = read_gains(tmp_path / "a" / "gains.yaml", ["pd"])["pd"]
    assert back == {k: v for k, v in rep["gains_tuned"].items()}  # bit for bit
    assert (tmp_path / "a" / "convergence.png").stat().st_size > 1000
    assert tune.main([*args, "--out", str(tmp_path / "b")]) == 0
    again = json.loads((tmp_path / "b" / "report.json").read_text())
    assert again["history"] == rep["history"] and again["gains_tuned"] == rep["gains_tuned"]
