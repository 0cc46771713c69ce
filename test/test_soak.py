"""scripts/soak: its options and figures, without running the nodes (test_reliability runs it)."""

from __future__ import annotations

import json
import math

import pytest

from crane_control.tools.soak import json_text, rate_drift

from helpers import load_script

soak = load_script("soak")  # its own argument parsing


def _samples(times: list[float], rate_hz: float = 1000.0) -> list[dict]:
    return [{"t": t, "rows": round(t * rate_hz)} for t in times]


def test_a_short_run_gets_a_sampling_period_that_fits_it():
    a = soak.parse_args(["--duration", "5"])
    assert a.sample == pytest.approx(0.5)
    assert soak.parse_args([]).sample == 10.0  # the 10-minute soak keeps its period


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--duration", "5", "--sample", "10"], "less than two --sample periods"),
        (["--duration", "30", "--sample", "11", "--warmup", "10"], "--sample 10 or less"),
        (["--duration", "inf"], "finite"),
        (["--duration", "nan"], "finite"),
        (["--sample", "0"], "> 0"),
    ],
)
def test_a_run_too_short_for_its_sampling_is_refused_up_front(argv, says, capsys):
    with pytest.raises(SystemExit) as e:
        soak.parse_args(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    # argparse's usage, then the reason on one line
    assert err[0].startswith("usage:") and err[-1].startswith("scripts/soak: error: "), err
    assert says in err[-1], err


def test_without_the_drift_check_a_run_shorter_than_its_sampling_is_allowed():
    a = soak.parse_args(["--duration", "5", "--sample", "10", "--max-drift-pct", "inf"])
    assert a.sample == 10.0


def test_the_rate_drift_compares_the_two_halves_after_the_warm_up():
    samples = _samples([0.0, 10.0, 20.0, 30.0])
    samples[-1]["rows"] -= 100  # the second half 1 % slower
    first, second, drift = rate_drift(samples, warmup=10.0)
    assert (first, second) == (1000.0, 990.0)
    assert drift == pytest.approx(-1.0)


@pytest.mark.parametrize(
    "times, warmup",
    [
        ([0.0, 5.0], 1.67),  # scripts/soak --duration 5 with the old 10 s sampling
        ([0.0, 5.0, 6.0], 1.0),
        ([], 0.0),
        ([3.0, 3.0, 3.0], 0.0),  # halves of no length
    ],
)
def test_a_drift_that_cannot_be_measured_is_none_not_nan(times, warmup):
    first, second, drift = rate_drift(_samples(times), warmup)
    assert drift is None
    for v in (first, second):
        assert v is None or math.isfinite(v)


def test_no_rows_in_the_first_half_gives_no_drift():
    samples = [{"t": 0.0, "rows": 0}, {"t": 1.0, "rows": 0}, {"t": 2.0, "rows": 500}]
    assert rate_drift(samples, 0.0) == (0.0, 500.0, None)


def test_the_json_figures_never_hold_nan():
    fig = {"a": math.nan, "b": [1.0, math.inf, {"c": -math.inf}], "d": (2, "x"), "e": None}
    text = json_text(fig)
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in the JSON")) == {
        "a": None,
        "b": [1.0, None, {"c": None}],
        "d": [2, "x"],
        "e": None,
    }
