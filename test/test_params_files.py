"""params/*.yaml: valid ROS 2 parameter files holding the paper's Table I and Section IV values."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from crane_control.controller_params import SCHEMA
from crane_control.driver_config import DriverConfig
from crane_control.laws import LAWS
from crane_control.paramfiles import check_files
from crane_control.scenarios import CASES, GAINS_FILE, TESTBED_FILE
from crane_msgs_py.runtime.schema import by_name
from crane_sim.model import (
    PARAM_UNITS,
    CraneParams,
    case3_disturbance,
    validate_params,
    wind_disturbance,
)
from crane_sim.settings import SCHEMA as SIM_SCHEMA
from crane_sim.settings import validate_settings

from helpers import ROOT

PARAMS = ROOT / "params"
CONTROLLER = by_name(SCHEMA)
SIM = by_name(SIM_SCHEMA)
FILES = sorted(p.name for p in PARAMS.glob("*.yaml"))

# Table I of the paper, typed in from the paper (not from the code), with the parameter
# names of this suite. sigma = diag(20, 20, 20).
TABLE_I = {
    "apdsmc": {
        "k_p": 50.0,
        "k_d": 6.0,
        "k_s": 10.0,
        "gamma": 8.0,
        "alpha": 10.0,
        "sigma": [20.0, 20.0, 20.0],
    },
    "lqr": {"k1": 35.0, "k2": 20.0, "k3": -10.0, "k4": -5.4},
    "ecc": {"k_p": 20.0, "k_xi": 6.0, "lambda_theta": 8.0},
    "smc": {"lambda_11": 1.2, "lambda_21": -2.5, "alpha_21": -0.3, "k_s": 1.3},
}
# Section IV: the testbed and its identified friction; p_d = 0.6 m.
TESTBED = {
    "trolley_mass": 7.0,
    "payload_mass": 1.025,
    "cable_length": 0.75,
    "gravity": 9.81,
    "friction_coulomb": 4.4,
    "friction_epsilon": 0.01,
    "friction_k_rx": -0.5,
}
DISTURBANCE_KEYS = {
    "disturbance_force",
    "disturbance_start",
    "disturbance_end",
    "disturbance_shape",
}


def load(name: str) -> dict:
    with open(PARAMS / name) as f:
        return yaml.safe_load(f)


def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def node_params(name: str, node: str) -> dict:
    return flatten(load(name)[node]["ros__parameters"])


def test_the_expected_files_exist():
    cases = {c.params_file for c in CASES.values() if c.params_file}
    assert len(cases) == 4  # Cases 1-3 of Section IV and wind
    assert set(FILES) >= {GAINS_FILE, TESTBED_FILE, *cases}


def is_option(node: str, key: str) -> bool:
    """A boolean of the controller's schema (apdsmc.use_sign, lqr.synthesize)."""
    return node == "crane_controller" and CONTROLLER[key].type == "bool"


def is_choice(node: str, key: str) -> bool:
    """A string with choices of the simulator's schema (disturbance_shape)."""
    return node == "crane_sim" and bool(SIM[key].choices)


@pytest.mark.parametrize("name", FILES)
def test_structure_is_node_then_ros__parameters_and_every_value_a_float_or_an_option(name):
    doc = load(name)
    assert isinstance(doc, dict) and doc
    for node, body in doc.items():
        assert node in {"crane_sim", "crane_controller"}, node
        assert list(body) == ["ros__parameters"], (name, node)
        for key, v in flatten(body["ros__parameters"]).items():
            if is_option(node, key):
                assert type(v) is bool, (name, key, v)
                continue
            if is_choice(node, key):
                assert v in SIM[key].choices, (name, key, v)
                continue
            values = v if isinstance(v, list) else [v]
            assert values and all(type(e) is float and math.isfinite(e) for e in values), (
                name,
                key,
                v,
            )


@pytest.mark.parametrize("name", FILES)
def test_rclpy_reads_every_file_as_doubles_and_the_options_as_booleans(name):
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_dict_from_yaml_file

    for node in load(name):
        params = parameter_dict_from_yaml_file(str(PARAMS / name), target_nodes=[node])
        assert set(params) == set(node_params(name, node))
        for key, p in params.items():
            if is_option(node, key):
                assert p.value.type == ParameterType.PARAMETER_BOOL, key
                continue
            if is_choice(node, key):
                assert p.value.type == ParameterType.PARAMETER_STRING, key
                continue
            assert p.value.type in (
                ParameterType.PARAMETER_DOUBLE,
                ParameterType.PARAMETER_DOUBLE_ARRAY,
            ), p.name


def test_table1_holds_exactly_the_papers_gains_under_each_law_prefix():
    values = node_params("table1.yaml", "crane_controller")
    for law, gains in TABLE_I.items():
        for gain, v in gains.items():
            assert values[f"{law}.{gain}"] == v, (law, gain)


def test_every_table1_key_names_a_real_gain_and_passes_validate():
    values = node_params("table1.yaml", "crane_controller")
    by_law: dict[str, dict] = {}
    for key, v in values.items():
        law, dot, gain = key.partition(".")
        assert dot and law in LAWS, key
        assert LAWS[law].gain_spec(gain) is not None, key
        by_law.setdefault(law, {})[gain] = v
    for law, gains in by_law.items():
        assert LAWS[law].validate(gains) == "", law
    assert set(by_law) == set(LAWS)  # pd too (its own defaults: not in the paper)


def test_the_laws_defaults_are_table_i():
    for law, gains in TABLE_I.items():
        defaults = LAWS[law].default_gains()
        for gain, v in gains.items():
            got = list(defaults[gain]) if isinstance(defaults[gain], tuple) else defaults[gain]
            assert got == v, (law, gain)


def test_pd_gains_in_table1_are_the_pd_defaults():
    values = node_params("table1.yaml", "crane_controller")
    for key, v in values.items():
        if key.startswith("pd."):
            assert LAWS["pd"].default_gains()[key[3:]] == v


def test_testbed_file_is_the_papers_testbed_for_the_simulator_and_the_controller():
    sim = node_params("testbed.yaml", "crane_sim")
    ctl = node_params("testbed.yaml", "crane_controller")
    assert sim == TESTBED
    assert set(TESTBED) == set(PARAM_UNITS)
    assert {k[len("plant.") :]: v for k, v in ctl.items() if k.startswith("plant.")} == TESTBED
    assert set(ctl) == {f"plant.{k}" for k in TESTBED} | {
        "target_position",
        "travel_min",
        "travel_max",
    }
    assert ctl["target_position"] == 0.6
    driver = DriverConfig()  # the rail the driver protects
    assert (ctl["travel_min"], ctl["travel_max"]) == (driver.travel_min, driver.travel_max)
    assert CraneParams(**sim) == CraneParams()  # the model's defaults agree
    assert validate_params(sim) == ""
    assert validate_settings(sim) == ""


@pytest.mark.parametrize(
    ("name", "expect"),
    [
        ("case1_heavy_payload.yaml", {"payload_mass": 2.05}),
        ("case2_short_cable.yaml", {"cable_length": 0.6}),
    ],
)
def test_cases_1_and_2_change_only_the_simulated_plant(name, expect):
    doc = load(name)
    assert list(doc) == ["crane_sim"]  # the controller keeps the nominal model
    sim = node_params(name, "crane_sim")
    assert sim == expect
    assert validate_settings(sim) == ""


def test_case3_is_the_1_degree_knock_of_the_model_at_8_s():
    doc = load("case3_disturbance.yaml")
    assert list(doc) == ["crane_sim"]
    sim = node_params("case3_disturbance.yaml", "crane_sim")
    assert set(sim) == DISTURBANCE_KEYS
    d = case3_disturbance()
    assert sim["disturbance_force"] == pytest.approx(d.force, rel=1e-5)
    assert (sim["disturbance_start"], sim["disturbance_end"]) == (d.start, d.end) == (8.0, 8.1)
    assert sim["disturbance_shape"] == d.shape == "half_sine"
    assert validate_settings(sim) == ""


def test_wind_is_the_1_degree_push_of_the_model_from_8_to_9_s():
    sim = node_params("case5_wind.yaml", "crane_sim")
    assert set(sim) == DISTURBANCE_KEYS
    d = wind_disturbance()
    assert sim["disturbance_force"] == pytest.approx(d.force, rel=1e-5)
    assert sim["disturbance_force"] == pytest.approx(
        1.025 * 9.81 * math.tan(math.radians(1.0)), rel=1e-5
    )
    assert (sim["disturbance_start"], sim["disturbance_end"]) == (d.start, d.end) == (8.0, 9.0)
    assert sim["disturbance_shape"] == d.shape == "constant"
    assert validate_settings(sim) == ""


@pytest.mark.parametrize("name", FILES)
def test_every_node_and_parameter_name_in_the_file_is_one_a_node_declares(name):
    assert check_files([PARAMS / name]) == []


def test_the_params_files_are_installed_with_crane_control():
    share = ROOT / "install" / "crane_control" / "share" / "crane_control" / "params"
    for name in FILES:
        assert (share / name).read_text() == Path(PARAMS / name).read_text(), name
