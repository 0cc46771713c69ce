"""The vectorised APD-SMC batch is the scalar law on the scalar model, run for run."""

import numpy as np
import pytest

from crane_control.batch import simulate_apdsmc_batch
from crane_control.laws import LAWS
from crane_control.simulate import simulate
from crane_sim.model import CraneParams

MASSES = np.array([1.025, 2.05, 0.6])
LENGTHS = np.array([0.75, 0.6, 1.1])


@pytest.fixture(scope="module")
def batch():
    return simulate_apdsmc_batch(MASSES, LENGTHS, duration=12.0)


@pytest.mark.parametrize("i", range(len(MASSES)))
def test_each_batch_run_equals_the_scalar_closed_loop(batch, i):
    plant = CraneParams(payload_mass=float(MASSES[i]), cable_length=float(LENGTHS[i]))
    law = LAWS["apdsmc"]()
    tr = simulate(law, plant=plant, duration=12.0)
    assert batch.x[i] == pytest.approx(tr.x[-1], abs=1e-9)
    assert batch.theta[i] == pytest.approx(tr.theta[-1], abs=1e-9)
    assert batch.max_swing[i] == pytest.approx(np.abs(tr.theta).max(), abs=1e-9)
    assert batch.peak_force[i] == pytest.approx(np.abs(tr.force).max(), abs=1e-9)
    assert batch.p_hat[i] == pytest.approx(np.array(law.p_hat), abs=1e-9)


@pytest.mark.parametrize(
    "gains, max_force",
    [
        ({"sigma": (0.05, 0.05, 0.05), "p_hat_limit": (2.0, 1.0, 0.05)}, 100.0),  # the box
        ({"k_p": 200.0, "k_d": 30.0, "sigma": (0.5, 0.5, 0.5)}, 5.0),  # saturated force
    ],
    ids=["p_hat_projection", "saturation"],
)
def test_the_batch_follows_the_scalar_loop_through_projection_and_saturation(gains, max_force):
    res = simulate_apdsmc_batch(MASSES, LENGTHS, duration=8.0, gains=gains, max_force=max_force)
    for i in range(len(MASSES)):
        plant = CraneParams(payload_mass=float(MASSES[i]), cable_length=float(LENGTHS[i]))
        law = LAWS["apdsmc"](gains)
        tr = simulate(law, plant=plant, duration=8.0, max_force=max_force)
        assert res.x[i] == pytest.approx(tr.x[-1], abs=1e-9)
        assert res.theta[i] == pytest.approx(tr.theta[-1], abs=1e-9)
        assert res.peak_force[i] == pytest.approx(np.abs(tr.force).max(), abs=1e-9)
        assert res.p_hat[i] == pytest.approx(np.array(law.p_hat), abs=1e-9)


def test_the_batch_brings_every_plant_near_the_target(batch):
    assert np.all(np.abs(batch.x - 0.6) < 0.02)


@pytest.mark.parametrize(
    "mp, l, reason",
    [
        ([1.0, 2.0], [0.7], "equal length"),
        ([1.0, -2.0], [0.7, 0.7], "payload_mass must be finite and > 0"),
        ([1.0], [float("nan")], "cable_length must be finite and > 0"),
    ],
)
def test_bad_batch_input_is_refused_with_a_reason(mp, l, reason):
    with pytest.raises(ValueError, match=reason):
        simulate_apdsmc_batch(np.array(mp), np.array(l), duration=0.01)
