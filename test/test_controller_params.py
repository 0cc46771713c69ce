"""The controller's parameters without ROS: physical ranges, the target within the rail,
atomic sets, and LQR synthesis failures as refusals (crane_control.controller_params)."""

from __future__ import annotations

import math

import pytest

from crane_control.controller_params import (
    DEFAULT_TARGET,
    PLANT_PREFIX,
    REFERENCE,
    SETTINGS,
    parameter_names,
    validate_config,
    validate_set,
)
from crane_control.driver_config import DriverConfig
from crane_control.laws import LAWS
from crane_control.laws.lqr import LQRLaw
from crane_sim.model import PARAM_UNITS, CraneParams


def defaults(law: str = "apdsmc") -> dict[str, object]:
    """Every parameter of the node at its default, as the node holds them."""
    values: dict[str, object] = {"law": law}
    values.update({name: s.default for name, s in SETTINGS.items()})
    values.update({p.name: p.default for p in REFERENCE})
    plant = CraneParams()
    values.update({PLANT_PREFIX + f: getattr(plant, f) for f in PARAM_UNITS})
    for name, cls in LAWS.items():
        values.update({f"{name}.{g}": v for g, v in cls.default_gains().items()})
    assert set(values) == parameter_names()
    return values


def test_the_defaults_are_a_valid_configuration_for_every_law():
    for law in LAWS:
        assert validate_config(defaults(law), LAWS) == "", law


def test_the_travel_limits_default_to_the_drivers():
    driver = DriverConfig()
    assert (SETTINGS["travel_min"].default, SETTINGS["travel_max"].default) == (
        driver.travel_min,
        driver.travel_max,
    )
    assert driver.travel_min <= DEFAULT_TARGET <= driver.travel_max


def test_a_target_of_9_m_is_refused_naming_the_travel_limits():
    reason = validate_set({"target_position": 9.0}, defaults(), LAWS)
    assert reason == (
        "target_position must be within the travel limits [-0.05, 1.05] m "
        "(travel_min, travel_max), got 9.0"
    )
    assert validate_set({"target_position": 1.05}, defaults(), LAWS) == ""  # inclusive
    assert validate_set({"target_position": -0.3}, defaults(), LAWS) != ""


def test_a_travel_limit_that_would_exclude_the_current_target_is_refused():
    current = defaults()  # target 0.6 m
    reason = validate_set({"travel_max": 0.5}, current, LAWS)
    assert "travel_max 0.5 m would leave target_position 0.6 m outside" in reason, reason
    assert "set both in one request" in reason
    reason = validate_set({"travel_min": 0.7}, current, LAWS)
    assert (
        "travel_min 0.7 m would leave target_position 0.6 m outside the travel limits " in reason
    )
    # moved together, the rail and the target are fine
    assert validate_set({"travel_max": 0.5, "target_position": 0.4}, current, LAWS) == ""
    # a wider rail then allows a farther target
    wider = {**current, "travel_max": 10.0}
    assert validate_set({"target_position": 9.0}, wider, LAWS) == ""


def test_travel_min_must_stay_below_travel_max():
    reason = validate_set({"travel_min": 1.0, "travel_max": 1.0}, defaults(), LAWS)
    assert reason == "travel_min must be < travel_max, got 1.0 m and 1.0 m"


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("plant.trolley_mass", 1e-300, "plant.trolley_mass must be >= 0.1 and <= 1000 kg"),
        ("plant.trolley_mass", 1e300, "plant.trolley_mass must be >= 0.1 and <= 1000 kg"),
        ("plant.payload_mass", 0.0, "plant.payload_mass must be >= 0.01"),
        ("plant.cable_length", 1e-9, "plant.cable_length must be >= 0.05 and <= 20 m"),
        ("plant.gravity", 1e-300, "plant.gravity must be >= 0.1 and <= 30 m/s^2"),
        ("plant.friction_epsilon", 1e-12, "plant.friction_epsilon must be >= 0.001"),
        ("plant.friction_coulomb", 5e3, "plant.friction_coulomb must be >= 0 and <= 1000 N"),
        ("target_position", math.inf, "target_position must be finite [m]"),
        ("travel_max", 500.0, "travel_max must be >= -100 and <= 100 m"),
        ("stale_timeout", 0.0, "stale_timeout must be > 0"),
    ],
)
def test_a_physical_value_out_of_its_range_is_refused_with_the_reason(name, value, words):
    reason = validate_set({name: value}, defaults(), LAWS)
    assert words in reason, reason
    assert f"got {value!r}" in reason


def test_an_atomic_set_with_one_bad_value_is_refused_as_a_whole():
    current = defaults()
    good = {"target_position": 0.3, "apdsmc.k_d": 8.0, "travel_max": 0.9}
    assert validate_set(good, current, LAWS) == ""
    for bad in ({"plant.trolley_mass": 1e-300}, {"target_position": 9.0}, {"travel_min": 0.5}):
        reason = validate_set({**good, **bad}, current, LAWS)
        assert reason, bad


def test_lqr_synthesis_that_fails_is_a_clear_value_error():
    broken = CraneParams(trolley_mass=1e-300)  # not .checked(): the law must still refuse
    with pytest.raises(ValueError, match=r"^lqr synthesis failed for these weights/plant \("):
        LQRLaw({"synthesize": True}, broken)


# In range, yet the Riccati solver gives up (found by a random search over the ranges with
# the pinned SciPy): the set must be refused with the synthesis' reason, not raise.
ILL_CONDITIONED = {
    "plant.trolley_mass": 0.22608458242670035,
    "plant.payload_mass": 662.1439872111231,
    "plant.cable_length": 0.06501361538537437,
    "plant.gravity": 24.44162698424243,
    "lqr.q_x": 0.0004805794968385836,
    "lqr.q_xdot": 1.4742561529323195e-05,
    "lqr.q_theta": 0.0,
    "lqr.q_thetadot": 0.0,
    "lqr.r": 29266461.774434738,
}


def test_lqr_synthesis_failure_in_a_set_is_a_refusal_and_no_exception():
    current = {**defaults("lqr"), "lqr.synthesize": True}
    assert validate_config(current, LAWS) == ""
    for name, value in ILL_CONDITIONED.items():
        assert validate_set({name: value}, current, LAWS, complete=False) == "", name
    reason = validate_set(ILL_CONDITIONED, current, LAWS)
    assert reason.startswith(
        "law 'lqr' cannot run with these settings: lqr synthesis failed for these "
        "weights/plant (q_x 0.000480579"
    ), reason
    # the same values with the Table I gains (no synthesis) are fine
    assert validate_set(ILL_CONDITIONED, defaults("lqr"), LAWS) == ""
