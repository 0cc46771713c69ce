"""The dashboard's wire (crane_control.dashboard.protocol) and its settings, pure."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from crane_control.dashboard import protocol as pr
from crane_control.dashboard.settings import CRANE_NODES, SCHEMA
from crane_control.laws import LAW_IDS, LAW_NAMES
from crane_control.paramdoc import section, table
from crane_msgs_py.controller_state import (
    CONTROLLER_STATE_HEADER,
    RecordDecoder,
    RecordEncoder,
)
from crane_msgs_py.runtime.schema import Param

from helpers import ROOT


def test_a_state_message_names_what_the_issue_asks_from_a_real_record():
    labels = (*CONTROLLER_STATE_HEADER, "s_mps", "P_hat_1_kg", "P_hat_2_n", "f_transfer_n")
    values = [12.5, 7, 8, LAW_IDS["apdsmc"], 0.3, 0.1, 0.02, -0.1, 0.6, 120.0, 100.0, 1.0]
    values += [0.5, 1.1, float("nan"), 0.0]
    buf = RecordEncoder(labels).encode(values)
    m = pr.state_message(*RecordDecoder().decode(buf), LAW_NAMES)
    assert m["type"] == "state"
    assert (m["t"], m["x"], m["theta"], m["force"], m["target"]) == (12.5, 0.3, 0.02, 100.0, 0.6)
    assert m["law"] == "apdsmc" and m["saturated"] is True and m["force_raw"] == 120.0
    assert m["p_hat"] == [1.1, None] and m["p_hat_labels"] == ["P_hat_1_kg", "P_hat_2_n"]
    assert m["record"] == {"s_mps": 0.5, "P_hat_1_kg": 1.1, "P_hat_2_n": None, "f_transfer_n": 0.0}
    json.loads(pr.dumps(m))  # NaN became null: valid JSON


def test_a_law_without_estimates_has_an_empty_p_hat():
    labels = (*CONTROLLER_STATE_HEADER, "e_x_m")
    m = pr.state_message(labels, [0.0] * len(labels), LAW_NAMES)
    assert m["p_hat"] == [] and m["record"] == {"e_x_m": 0.0}


@pytest.mark.parametrize(
    "text, reason",
    [
        ("{not json", "malformed JSON"),
        ("[1, 2]", "JSON object"),
        ('{"type": "shell", "cmd": "ls"}', "unknown type 'shell'"),
        ('{"type": "set_parameter", "node": "/crane_controller", "value": 1}', "needs 'name'"),
        ('{"type": "set_parameter", "node": "/crane_controller", "name": "a"}', "needs 'value'"),
        ('{"type": "call_service", "node": 5, "service": "kick"}', "needs 'node'"),
        (b"\x00\x01", "binary frames"),
        ('{"type": "refresh", "pad": "' + "x" * pr.MAX_REQUEST_BYTES + '"}', "longer than"),
    ],
)
def test_a_bad_request_gets_a_reason(text, reason):
    msg, why = pr.parse_request(text)
    assert msg is None and reason in why


def test_good_requests_pass():
    for text in (
        '{"type": "set_parameter", "node": "/crane_controller", "name": "apdsmc.k_p", '
        '"value": 40.0}',
        '{"type": "call_service", "node": "/crane_sim", "service": "kick", "id": 3}',
        '{"type": "refresh"}',
    ):
        msg, why = pr.parse_request(text)
        assert why == "" and msg == json.loads(text)


def test_json_numbers_become_the_parameters_ros_type():
    assert pr.coerce_value("double", 40) == (40.0, "")
    assert isinstance(pr.coerce_value("double", 40)[0], float)
    assert pr.coerce_value("int", 3.0) == (3, "")
    assert pr.coerce_value("double_array", [1, 2.5]) == ([1.0, 2.5], "")
    assert pr.coerce_value("bool", True) == (True, "")
    for kind, bad in (("double", True), ("double", "40"), ("int", 2.5), ("bool", 1)):
        value, reason = pr.coerce_value(kind, bad)
        assert value is None and reason, (kind, bad)
    assert pr.coerce_value("string_array", ["a", 1])[1]


def test_the_unit_and_choices_come_from_our_descriptors_text():
    p = Param("apdsmc.k_p", 50.0, "N/m", "gain", 0.0, 1e4, strict_lo=True)
    assert pr.unit_of(p.full_description()) == "N/m"
    arr = Param("sigma", (20.0, 20.0), "1/s", "rates", 0.0, 1e3)
    assert pr.unit_of(arr.full_description()) == "1/s"
    law = Param("law", "apdsmc", "", "the law", choices=("apdsmc", "lqr"))
    assert pr.unit_of(law.full_description() + " (one of: apdsmc, lqr)") == ""
    assert pr.choices_of("one of: apdsmc, lqr") == ["apdsmc", "lqr"]
    e = pr.param_entry("sign", 2, 1, "sign", additional_constraints="one of: -1, 1")
    assert e["choices"] == [-1, 1] and e["type"] == "int"


def test_only_the_dashboards_own_address_is_a_host_and_an_origin():
    hosts = pr.allowed_hosts("127.0.0.1", 8080)
    assert hosts == {"127.0.0.1:8080", "localhost:8080"}
    assert pr.origin_allowed("http://127.0.0.1:8080", hosts)
    assert pr.origin_allowed("http://localhost:8080", hosts)
    for origin in (None, "", "null", "http://evil.example", "http://127.0.0.1:8081",
                   "https://127.0.0.1:8080", "http://127.0.0.1:8080.evil.example"):  # fmt: skip
        assert not pr.origin_allowed(origin, hosts), origin
    assert pr.allowed_hosts("192.168.1.5", 9000) == {"192.168.1.5:9000"}


def test_the_reachable_nodes_are_the_crane_nodes_names():
    from crane_control import controller_params, driver_config
    from crane_control.csvlog import settings as logger_settings
    from crane_sim import settings as sim_settings

    modules = (controller_params, driver_config, logger_settings, sim_settings)
    assert set(CRANE_NODES) == {m.NODE_NAME for m in modules}


def test_the_settings_defaults_are_the_issues():
    d = {p.name: p for p in SCHEMA}
    assert d["host"].default == "127.0.0.1" and d["port"].default == 8080
    assert d["rate"].hi <= 60.0 and all(p.read_only for p in SCHEMA)


def test_docs_dashboard_md_holds_the_schemas_table():
    text = (ROOT / "docs" / "dashboard.md").read_text()
    assert section(text, "dashboard") == table("dashboard"), (
        "docs/dashboard.md is stale: python -m crane_control.paramdoc dashboard --update "
        "docs/dashboard.md"
    )


@pytest.mark.parametrize(
    "module",
    ["crane_control.dashboard.protocol", "crane_control.dashboard.settings",
     "crane_control.dashboard.server"],
)  # fmt: skip
def test_the_dashboards_pure_parts_import_no_ros(module):
    code = (
        f"import sys, importlib; importlib.import_module({module!r}); "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces', "
        "'std_msgs', 'diagnostic_msgs')]; print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr[-500:]


@pytest.mark.parametrize("args", [["--phases", "nope"], ["--duration", "0"]])
def test_bench_dashboard_refuses_bad_options_with_status_2(args):
    script = ROOT / "scripts" / "bench_dashboard.py"
    r = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "unknown phase" in r.stderr or "--duration must be > 0" in r.stderr
