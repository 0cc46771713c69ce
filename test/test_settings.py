"""The simulator's parameter schema: every parameter checked by name, with a reason."""

import math
from dataclasses import fields

import pytest

from crane_sim.model import PARAM_RANGES, PARAM_UNITS, CraneParams
from crane_sim.settings import PHYSICAL, SCHEMA, SETTINGS, parameter_names, validate_settings

CURRENT = {"disturbance_start": 8.0, "disturbance_end": 9.0, "mode": "realtime"}


@pytest.mark.parametrize(
    "proposed, reason",
    [
        ({"cable_length": 0.0}, "cable_length must be >= 0.05 and <= 20 m, got 0.0"),
        ({"payload_mass": -1.0}, "payload_mass must be >= 0.01 and <= 1000 kg"),
        ({"rate": 0.0}, "rate must be >= 1 and <= 10000 Hz"),
        ({"rate": 1e9}, "rate must be >= 1 and <= 10000 Hz"),
        ({"rate": math.inf}, "rate must be finite"),
        ({"mode": "fast"}, "unknown mode 'fast': choose one of realtime, lockstep"),
        ({"command_timeout": -1.0}, "command_timeout must be >= 0 and <= 10 s"),
        ({"max_catch_up": -1.0}, "max_catch_up must be >= 0 and <= 10 s"),
        ({"initial_theta": math.nan}, "initial_theta must be finite [rad]"),
        ({"disturbance_force": math.inf}, "disturbance_force must be finite [N]"),
        ({"disturbance_start": -1.0}, "disturbance_start must be >= 0 and <= 10000 s"),
        ({"initial_x": 50.0}, "initial_x must be >= -10 and <= 10 m, got 50.0"),
        ({"initial_theta": 4.0}, "initial_theta must be >= -3.14159 and <= 3.14159 rad"),
        (
            {"lockstep_min_subscribers": 101},
            "lockstep_min_subscribers must be >= 0 and <= 100 subscribers, got 101",
        ),
        ({"disturbance_end": 7.0}, "disturbance_end (7 s) must be >= disturbance_start (8 s)"),
        ({"disturbance_start": 20.0}, "disturbance_end (9 s) must be >= disturbance_start"),
        ({"kick_theta_dot": "big"}, "kick_theta_dot must be a number [rad/s]"),
        ({"lockstep_steps": -1}, "lockstep_steps must be >= 0 and <= 2147483647 steps"),
        ({"ticks_per_step": 0}, "ticks_per_step must be >= 1 and <= 10 ticks, got 0"),
        ({"ticks_per_step": 1.5}, "ticks_per_step must be an integer [ticks], got 1.5"),
        ({"lockstep_steps": True}, "lockstep_steps must be an integer [steps], got True"),
    ],
)
def test_invalid_settings_are_refused_with_a_reason(proposed, reason):
    assert reason in validate_settings(proposed, CURRENT)


@pytest.mark.parametrize(
    "proposed",
    [
        {"cable_length": 0.6, "payload_mass": 2.05},
        {"disturbance_start": 20.0, "disturbance_end": 21.0},  # moved in one request
        {"disturbance_end": 8.0},  # an empty window is allowed
        {"mode": "lockstep", "lockstep_steps": 0, "command_timeout": 0.0},
        {"use_sim_time": True},  # not ours: accepted
    ],
)
def test_valid_settings_pass(proposed):
    assert validate_settings(proposed, CURRENT) == ""


def test_the_schema_is_the_crane_params_fields_with_the_models_ranges_then_the_settings():
    names = [p.name for p in SCHEMA]
    assert names[: len(PHYSICAL)] == [f.name for f in fields(CraneParams)]
    assert names[len(PHYSICAL) :] == [p.name for p in SETTINGS]
    assert parameter_names() == set(names)
    for p in PHYSICAL:
        assert (p.type, p.default, p.unit, (p.lo, p.hi), p.read_only) == (
            "double",
            getattr(CraneParams(), p.name),
            PARAM_UNITS[p.name],
            PARAM_RANGES[p.name],
            False,
        )
    # every default passes its own check as a ROS value, and the defaults build the plant
    assert [p.name for p in SCHEMA if p.check(p.default, exact=True)] == []
    assert validate_settings({p.name: p.default for p in SCHEMA}) == ""
    kinds = {p.name: p.type for p in SETTINGS}
    assert kinds["mode"] == "string" and kinds["lockstep_steps"] == "int"
    assert [p.name for p in SETTINGS if p.read_only] == [
        "rate",
        "mode",
        "ticks_per_step",
        "lockstep_steps",
        "start_min_subscribers",
        "lockstep_min_subscribers",
        "start_paused",
        "realtime_priority",
    ]
    assert kinds["start_paused"] == "bool"


# --- SampleClock: stamps and realtime deadlines --------------------------------------------
