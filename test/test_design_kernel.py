"""The design tools' compiled metrics kernel equals the metrics of the plain ``simulate``.

Every law of the registry, the cases of the registry (their plants and payload forces) and
a few off-nominal plants: each column of :func:`crane_control.design.runs.evaluate` is
held equal to :func:`crane_control.metrics.metrics_of_trajectory` of the plain Python loop
(1e-9 relative; NaN where NaN). Short runs keep it quick.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from crane_control.design.kernel import COLUMNS
from crane_control.design.runs import RunSet, Settings, case_runs, evaluate, force_row
from crane_control.laws import LAWS
from crane_control.metrics import METRIC_KEYS, metrics_of_trajectory
from crane_control.scenarios import table1_gains
from crane_control.simulate import simulate
from crane_sim.model import CraneParams

from helpers import ROOT

PARAMS = ROOT / "params"
TABLE1 = table1_gains(PARAMS)


def same(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


@pytest.mark.parametrize("name", list(LAWS))
def test_kernel_metrics_equal_plain_simulate(name):
    settings = Settings(duration=10.0)
    cases = case_runs(PARAMS)
    plants = [c.plant for c in cases] + [
        CraneParams(payload_mass=2.8, cable_length=0.45),
        CraneParams(payload_mass=0.5, cable_length=1.2, friction_coulomb=5.7),
    ]
    forces = np.array([force_row(c.payload_force, settings) for c in cases])
    idx = [*range(len(cases)), 0, 0]  # the nominal case has no payload force
    assert not forces[0].any()
    gains = TABLE1[name] or {}
    got = evaluate(RunSet(name, gains, cases[0].nominal, plants, settings, forces, idx))
    assert got.shape == (len(plants), len(COLUMNS))
    for i, plant in enumerate(plants):
        pf = cases[i].payload_force if i < len(cases) else None
        law = LAWS[name](gains or None, cases[0].nominal)
        tr = simulate(law, plant, settings.duration, settings.dt, payload_force=pf)
        want = metrics_of_trajectory(tr)
        for j, key in enumerate(METRIC_KEYS):
            assert same(got[i, j], want[key]), (i, key, got[i, j], want[key])
        raw = tr.force_raw[np.isfinite(tr.force_raw)]
        assert same(got[i, COLUMNS.index("peak_raw_force_n")], float(np.abs(raw).max()))
        assert got[i, COLUMNS.index("diverged")] == 0.0


def test_diverging_run_is_flagged_not_a_number():
    # stiff gains on the smallest crane the schema allows: the 1 kHz loop blows up
    gains = {"k_p": 1e4, "k_d": 0.0, "k_theta": 1e4, "k_omega": 1e4}
    tiny = CraneParams(trolley_mass=0.1, payload_mass=0.01, cable_length=0.05)
    got = evaluate(RunSet("pd", gains, tiny, [tiny], Settings(duration=20.0, max_force=1e5)))
    assert got[0, COLUMNS.index("diverged")] == 1.0
    assert all(math.isnan(v) for v in got[0, : len(METRIC_KEYS)])


def test_evaluate_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown law"):
        evaluate(RunSet("nolaw", {}, CraneParams(), [CraneParams()]))
    with pytest.raises(ValueError, match="k_p"):
        evaluate(RunSet("apdsmc", {"k_p": -1.0}, CraneParams(), [CraneParams()]))
