"""The parameter schema without ROS (crane_msgs_py.runtime.schema): types, the check's reasons, and
the controller's schema built from it (crane_control.controller_params)."""

from __future__ import annotations

import math

import pytest

from crane_control.controller_params import PLANT, SCHEMA, SETTINGS, schema
from crane_control.laws import LAWS
from crane_msgs_py.runtime.schema import Param, by_name, check_values, markdown_table
from crane_sim.model import PARAM_RANGES, CraneParams

GAIN = Param("k_p", 50.0, "N/m", "gain", 0.0, 1e4, strict_lo=True)
OPTION = Param("use_sign", False, "", "tanh or sign")
VECTOR = Param("sigma", (20.0, 20.0, 20.0), "1", "diagonal", 0.0, 1e6, strict_lo=True)
CHOICE = Param("law", "pd", "", "control law", choices=("apdsmc", "pd"))


def test_the_ros_type_follows_the_default_unless_given():
    assert [p.type for p in (GAIN, OPTION, VECTOR, CHOICE)] == [
        "double",
        "bool",
        "double_array",
        "string",
    ]
    assert Param("n", 3).type == "int" and Param("names", ["a"]).type == "string_array"
    assert VECTOR.length == 3 and GAIN.length == 0
    assert Param("v", [1.0, 2.0]).default == (1.0, 2.0)  # a list is kept as a tuple
    with pytest.raises(ValueError, match="unknown type"):
        Param("x", 1.0, type="float")


def test_a_bool_is_refused_for_a_double_and_a_number_for_a_bool_with_the_reason():
    assert GAIN.check(True) == "k_p must be a number [N/m], got True"
    assert OPTION.check(1.0) == "use_sign is a boolean: true or false, got 1.0"
    assert OPTION.check(0) == "use_sign is a boolean: true or false, got 0"
    assert OPTION.check(True) == "" and OPTION.check(False) == ""


def test_an_integer_for_a_double_is_refused_only_as_a_ros_value():
    assert GAIN.check(50) == ""  # a Python caller (a law's set_gains)
    assert GAIN.check(50, exact=True) == (
        "k_p must be a floating-point number [N/m] (write 50.0), got 50"
    )
    assert Param("n", 3, lo=0, hi=10).check(2.0) == "n must be an integer, got 2.0"


@pytest.mark.parametrize(
    "value, reason",
    [
        (math.nan, "k_p must be finite [N/m], got nan"),
        (-math.inf, "k_p must be finite [N/m], got -inf"),
        (0.0, "k_p must be > 0 and <= 10000 N/m, got 0.0"),
        (1e5, "k_p must be > 0 and <= 10000 N/m, got 100000.0"),
        ("50", "k_p must be a number [N/m], got '50'"),
        (None, "k_p must be a number [N/m], got None"),
    ],
)
def test_a_bad_number_is_refused_with_the_name_the_bound_and_the_unit(value, reason):
    assert GAIN.check(value) == reason


def test_an_array_is_checked_for_its_length_and_every_element():
    assert VECTOR.check([1.0, 2.0, 3.0]) == "" and VECTOR.check((1.0, 2.0, 3.0)) == ""
    assert VECTOR.check([1.0, 2.0]) == "sigma must have 3 elements [1], got 2"
    assert VECTOR.check(20.0) == "sigma must be a list of 3 numbers [1], got 20.0"
    assert VECTOR.check([1.0, 0.0, 3.0]) == "sigma must be > 0 and <= 1e+06, got 0.0"
    assert VECTOR.check([1.0, math.nan, 3.0]).startswith("sigma must be finite")
    assert Param("names", ("a",), length=0).check(["a", "b", "c"]) == ""


def test_a_string_must_be_one_of_the_choices():
    assert CHOICE.check("apdsmc") == ""
    assert CHOICE.check("magic") == "unknown law 'magic': choose one of apdsmc, pd"
    assert CHOICE.check(3) == "law must be a string, got 3"


def test_a_number_with_choices_names_them_and_an_int_bound_is_written_exactly():
    sign = Param("trolley_sign", 1, "1", "direction", choices=(-1, 1))
    assert sign.check(1) == "" and sign.check(-1) == ""
    assert sign.check(0) == "trolley_sign must be -1 or 1, got 0"
    assert Param("n", 1, choices=(1, 2, 4)).check(3) == "n must be 1, 2 or 4, got 3"
    assert sign.range_text() == "one of -1, 1"
    counts = Param("zero", 0, "counts", "reading", -(2**31), 2**31 - 1)
    assert counts.range_text() == "[-2147483648, 2147483647]"
    assert counts.check(2**31) == (
        "zero must be >= -2147483648 and <= 2147483647 counts, got 2147483648"
    )
    assert Param("p", 50, "1", "priority", 0, 99).check(100) == "p must be >= 0 and <= 99, got 100"


def test_coerce_gives_the_type_the_schema_holds():
    assert GAIN.coerce(50) == 50.0 and type(GAIN.coerce(50)) is float
    assert VECTOR.coerce([1, 2, 3]) == (1.0, 2.0, 3.0)
    assert OPTION.coerce(True) is True


def test_the_description_carries_the_strict_bound_the_unit_and_an_arrays_range():
    assert GAIN.full_description() == "gain (> 0) [N/m]"
    assert VECTOR.full_description() == "diagonal (> 0) [1], each element in (0, 1e+06]"
    assert OPTION.full_description() == "tanh or sign"


def test_an_integers_bounds_are_written_with_every_digit_and_an_empty_default_visibly():
    steps = Param("steps", 0, "steps", "limit", 0, 2**31 - 1)
    assert steps.range_text() == "[0, 2147483647]"
    assert steps.check(-1) == "steps must be >= 0 and <= 2147483647 steps, got -1"
    assert Param("t", 0.0, "s", "", 0.0, 1e6).range_text() == "[0, 1e+06]"  # doubles: %g
    assert '| `folder` | string | `""` |' in markdown_table([Param("folder", "")])


def test_check_values_leaves_names_outside_the_schema_to_the_caller():
    params = by_name((GAIN, OPTION))
    assert check_values(params, {"use_sim_time": 3, "k_p": 10.0}) == ""
    assert check_values(params, {"k_p": 10.0, "use_sign": 1.0}).startswith("use_sign is a")
    with pytest.raises(ValueError, match="declared twice"):
        by_name((GAIN, GAIN))


# --- the controller's schema ----------------------------------------------------------------


def test_every_controller_default_passes_its_own_check_as_a_ros_value():
    for p in SCHEMA:
        assert p.check(p.default, exact=True) == "", p.name


def test_the_controller_schema_is_the_law_settings_plant_and_every_laws_gains():
    names = [p.name for p in SCHEMA]
    assert names[0] == "law" and names[1 : 1 + len(SETTINGS)] == list(SETTINGS)
    assert {p.name for p in PLANT} == {f"plant.{f}" for f in PARAM_RANGES}
    for law_name, cls in LAWS.items():
        for g in cls.GAINS:
            p = by_name(SCHEMA)[f"{law_name}.{g.name}"]
            assert (p.type, p.default, p.lo, p.hi, p.unit) == (
                g.type,
                g.default,
                g.lo,
                g.hi,
                g.unit,
            )
    assert by_name(SCHEMA)["apdsmc.use_sign"].type == "bool"
    assert by_name(SCHEMA)["lqr.synthesize"].type == "bool"
    plant = by_name(SCHEMA)["plant.cable_length"]
    assert (plant.default, plant.lo, plant.hi) == (CraneParams().cable_length, 0.05, 20.0)
    assert by_name(schema(LAWS, default_law="pd"))["law"].default == "pd"
