"""The driver's parameter schema: every config field has a Param, the node's whole schema is
the link's read-only Params plus the core's, bad values are refused with a reason. Pure: no
ROS."""

import math
from dataclasses import fields

import pytest

from crane_control.driver_config import (
    CALIBRATION_PARAMS,
    CONNECTION,
    DRIVER_PARAMS,
    SCHEMA,
    DriverConfig,
    check_connection,
    check_param,
    parameter_names,
    validate_config,
)
from crane_msgs_py.runtime.schema import Param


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
        ({"trolley_sign": 0}, "trolley_sign must be -1 or 1, got 0"),
        ({"swing_sign": 2}, "swing_sign must be -1 or 1, got 2"),
        ({"force_sign": 1.0}, "force_sign must be an integer"),
        ({"trolley_zero_counts": 2**31}, "must be >= -2147483648 and <= 2147483647 counts"),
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


def test_the_nodes_schema_is_the_read_only_link_then_the_cores_tunables():
    assert SCHEMA == (*CONNECTION, *DRIVER_PARAMS)
    assert all(isinstance(p, Param) for p in SCHEMA)
    assert parameter_names() == {p.name for p in SCHEMA} and len(SCHEMA) == 24
    assert all(p.read_only for p in CONNECTION)
    assert not any(p.read_only for p in DRIVER_PARAMS)  # live; calibration only while disarmed
    assert CALIBRATION_PARAMS < {p.name for p in DRIVER_PARAMS}
    for p in DRIVER_PARAMS:
        assert ("only while disarmed" in p.description) == (p.name in CALIBRATION_PARAMS), p.name
    by_name = {p.name: p for p in SCHEMA}
    assert by_name["command_grace"].range_text() == "[0, 10]"
    assert by_name["trolley_sign"].choices == (-1, 1) and by_name["trolley_sign"].type == "int"
    assert by_name["transport"].choices == ("serial", "udp")
    assert (by_name["realtime_priority"].default, by_name["realtime_priority"].hi) == (50, 99)


@pytest.mark.parametrize(
    "name, value, reason",
    [
        ("transport", "tcp", "unknown transport 'tcp': choose one of serial, udp"),
        ("udp_port", 0, "udp_port must be >= 1 and <= 65535 port, got 0"),
        ("udp_local_port", 70000, "udp_local_port must be >= 0 and <= 65535 port, got 70000"),
        ("baud_rate", 0, "baud_rate must be >= 1 and <= 20000000 baud, got 0"),
        ("realtime_priority", 100, "realtime_priority must be >= 0 and <= 99, got 100"),
        ("udp_host", 5, "udp_host must be a string, got 5"),
    ],
)
def test_a_bad_link_value_is_refused_by_its_param(name, value, reason):
    assert {p.name: p for p in CONNECTION}[name].check(value, exact=True) == reason


def test_an_empty_device_or_host_name_is_refused():
    assert check_connection({"serial_port": ""}) == "serial_port must not be empty"
    assert check_connection({"udp_host": ""}) == "udp_host must not be empty"
    assert check_connection({"serial_port": "/dev/ttyACM0", "transport": "udp"}) == ""
