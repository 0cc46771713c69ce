"""The driver's parameter table: every config field has a schema row, bad values are
refused with a reason. Pure: no ROS."""

import math
from dataclasses import fields

import pytest

from crane_control.driver_config import DRIVER_PARAMS, DriverConfig, check_param, validate_config


def test_the_parameter_schema_names_every_config_field_in_order():
    assert [p.name for p in DRIVER_PARAMS] == [f.name for f in fields(DriverConfig)]
    for p in DRIVER_PARAMS:
        assert check_param(p.name, p.default) == "", p.name
        assert getattr(DriverConfig(), p.name) == p.default


@pytest.mark.parametrize(
    "values, reason",
    [
        ({"counts_per_metre": 0.0}, "counts_per_metre must be > 0"),
        ({"counts_per_radian": -3.0}, "counts_per_radian must be > 0"),
        ({"trolley_sign": 0}, "trolley_sign must be -1 or +1"),
        ({"swing_sign": 2}, "swing_sign must be -1 or +1"),
        ({"trolley_zero_counts": 1.5}, "must be an integer"),
        ({"command_timeout": math.nan}, "must be finite"),
        ({"command_grace": -0.1}, "command_grace must be >= 0 and <= 10 s"),
        ({"command_grace": 10.5}, "command_grace must be >= 0 and <= 10 s"),
        ({"max_force": "fifty"}, "must be a number"),
        ({"max_swing": 2.0}, "max_swing must be > 0 and <= 1.5708 rad"),
        ({"velocity_cutoff_hz": 0.0}, "velocity_cutoff_hz must be > 0"),
        ({"travel_min": 0.5, "travel_max": 0.5}, "travel_min must be < travel_max"),
        ({"bogus": 1.0}, "unknown driver parameter 'bogus'"),
    ],
)
def test_bad_parameters_are_rejected_with_a_reason(values, reason):
    assert reason in validate_config(values)
