"""crane_control.paramfiles without ROS: a typo'd node or parameter name in a parameter file
is found before a run, with the closest valid name; the command line exits 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from crane_control.paramfiles import WILDCARD, check_files, main, node_parameters
from crane_msgs_py.runtime.paramnames import RCLPY_PARAMETERS, closest_name, unknown_parameter

from helpers import ROOT


def write(tmp_path, text: str, name: str = "p.yaml"):
    f = tmp_path / name
    f.write_text(text)
    return f


# --- the three typos of the issue -----------------------------------------------------------


def test_a_misspelt_gain_is_found_with_the_closest_gain(tmp_path):
    f = write(tmp_path, "crane_controller:\n  ros__parameters:\n    apdsmc:\n      k_pp: 40.0\n")
    assert check_files([f]) == [
        f"{f}: unknown parameter 'apdsmc.k_pp' for crane_controller (did you mean 'apdsmc.k_p'?)"
    ]


def test_a_misspelt_simulator_parameter_is_found_with_the_closest_name(tmp_path):
    f = write(tmp_path, "crane_sim:\n  ros__parameters:\n    payload_mas: 3.0\n")
    assert check_files([f]) == [
        f"{f}: unknown parameter 'payload_mas' for crane_sim (did you mean 'payload_mass'?)"
    ]


def test_a_misspelt_node_name_is_found_with_the_closest_node(tmp_path):
    f = write(tmp_path, "crane_controler:\n  ros__parameters:\n    target_position: 0.5\n")
    (err,) = check_files([f])
    assert err.startswith(
        f"{f}: unknown node 'crane_controler' (did you mean 'crane_controller'?)"
    )
    assert "crane_sim" in err and WILDCARD in err


# --- what is accepted ---------------------------------------------------------------------


def test_every_suite_node_and_rclpys_own_parameters_are_accepted(tmp_path):
    f = write(
        tmp_path,
        "/crane_sim:\n  ros__parameters:\n    use_sim_time: false\n    rate: 500.0\n"
        "/**/crane_logger:\n  ros__parameters:\n    duration: 5.0\n"
        "crane_driver:\n  ros__parameters:\n    transport: udp\n    max_force: 20.0\n"
        "crane_controller:\n  ros__parameters:\n    travel_max: 0.9\n"
        "    lqr: {q_x: 10.0}\n    plant: {trolley_mass: 7.0}\n"
        f"{WILDCARD}:\n  ros__parameters:\n    use_sim_time: true\n",
    )
    assert check_files([f]) == []


def test_a_wildcard_section_must_hold_names_every_node_declares(tmp_path):
    f = write(tmp_path, f"{WILDCARD}:\n  ros__parameters:\n    duration: 5.0\n    dt: 1.0\n")
    errs = check_files([f])
    assert errs[0] == (
        f"{f}: parameter 'duration' under /** is not declared by crane_controller, "
        "crane_sim, crane_driver; put it under crane_logger"
    )
    assert errs[1].startswith(f"{f}: parameter 'dt' under /** is not declared by ")
    assert len(errs) == 2


# --- values: the nodes' schemas, before a run ---------------------------------------------


def controller_file(tmp_path, body: str):
    return write(tmp_path, "crane_controller:\n  ros__parameters:\n" + body)


@pytest.mark.parametrize(
    "body, reason",
    [
        (
            "    apdsmc:\n      use_sign: 1.0\n",
            "apdsmc.use_sign is a boolean: true or false, got 1.0",
        ),
        (
            "    lqr:\n      synthesize: 0\n",
            "lqr.synthesize is a boolean: true or false, got 0",
        ),
        (
            "    apdsmc:\n      k_p: true\n",
            "apdsmc.k_p must be a number [N/m], got True",
        ),
        (
            "    apdsmc:\n      k_p: 50\n",
            "apdsmc.k_p must be a floating-point number [N/m] (write 50.0), got 50",
        ),
        (
            "    apdsmc:\n      k_p: -5.0\n",
            "apdsmc.k_p must be > 0 and <= 10000 N/m, got -5.0",
        ),
        (
            "    apdsmc:\n      sigma: [20.0, 20.0]\n",
            "apdsmc.sigma must have 3 elements [1], got 2",
        ),
        (
            "    apdsmc:\n      sigma: [20, 20, 20]\n",
            "apdsmc.sigma must be a floating-point number [1] (write 20.0), got 20",
        ),
        (
            "    plant:\n      cable_length: 0.0\n",
            "plant.cable_length must be >= 0.05 and <= 20 m, got 0.0",
        ),
        ("    max_force: .nan\n", "max_force must be finite [N], got nan"),
        (
            "    law: magic\n",
            "unknown law 'magic': choose one of apdsmc, apdsmc_plus, ecc, lqr, pd, smc",
        ),
    ],
    ids=lambda v: v.split(":")[0].strip() if v.endswith("\n") else None,
)
def test_a_value_the_schema_refuses_is_found_with_the_nodes_reason(tmp_path, body, reason):
    f = controller_file(tmp_path, body)
    assert check_files([f]) == [f"{f}: crane_controller: {reason}"]


@pytest.mark.parametrize(
    "text, error",
    [
        (
            "crane_sim:\n  ros__parameters:\n    cable_length: 0.0\n",
            "crane_sim: cable_length must be >= 0.05 and <= 20 m, got 0.0",
        ),
        (
            "crane_sim:\n  ros__parameters:\n    payload_mass: 2\n",
            "crane_sim: payload_mass must be a floating-point number [kg] (write 2.0), got 2",
        ),
        (
            "crane_sim:\n  ros__parameters:\n    mode: fast\n",
            "crane_sim: unknown mode 'fast': choose one of realtime, lockstep",
        ),
        (
            "crane_sim:\n  ros__parameters:\n    lockstep_steps: 1.5\n",
            "crane_sim: lockstep_steps must be an integer [steps], got 1.5",
        ),
        (
            "crane_logger:\n  ros__parameters:\n    flush_period: 0.0\n",
            "crane_logger: flush_period must be >= 0.001 and <= 10 s, got 0.0",
        ),
        (
            "crane_logger:\n  ros__parameters:\n    snapshot_nodes: crane_sim\n",
            "crane_logger: snapshot_nodes must be a list of strings, got 'crane_sim'",
        ),
    ],
    ids=["sim-range", "sim-int-double", "sim-choice", "sim-int", "logger-range", "logger-list"],
)
def test_the_simulators_and_the_loggers_values_are_checked_by_their_schemas(tmp_path, text, error):
    f = write(tmp_path, text)
    assert check_files([f]) == [f"{f}: {error}"]


@pytest.mark.parametrize(
    "body, reason",
    [
        (
            "    max_force: 50\n",
            "max_force must be a floating-point number [N] (write 50.0), got 50",
        ),
        ("    trolley_sign: 0\n", "trolley_sign must be -1 or 1, got 0"),
        ("    command_grace: -0.1\n", "command_grace must be >= 0 and <= 10 s, got -0.1"),
        ("    counts_per_metre: 80000\n", "counts_per_metre must be a floating-point number"),
        ("    transport: tcp\n", "unknown transport 'tcp': choose one of serial, udp"),
        ("    udp_port: 0\n", "udp_port must be >= 1 and <= 65535 port, got 0"),
    ],
    ids=lambda v: v.split(":")[0].strip() if v.endswith("\n") else None,
)
def test_a_driver_value_its_schema_refuses_is_found_with_the_drivers_reason(
    tmp_path, body, reason
):
    f = tmp_path / "testbed.yaml"
    f.write_text("crane_driver:\n  ros__parameters:\n" + body)
    (err,) = check_files([f])
    assert err.startswith(f"{f}: crane_driver: {reason}"), err
    good = (
        "    max_force: 50.0\n    trolley_sign: -1\n    transport: udp\n    command_grace: 0.0\n"
    )
    f.write_text("crane_driver:\n  ros__parameters:\n" + good)
    assert check_files([f]) == []


def test_values_of_the_right_type_are_accepted_as_rcl_reads_them(tmp_path):
    f = controller_file(
        tmp_path,
        "    law: lqr\n    max_force: 80.0\n"
        "    apdsmc: {use_sign: true, sigma: [10.0, 20.0, 30.0]}\n"
        "    lqr: {synthesize: true, r: 1e-6, q_x: 2.5E+2}\n",  # rcl: 1e-6 is a double
    )
    assert check_files([f]) == []


# --- malformed files: one line each, never a traceback -------------------------------------


@pytest.mark.parametrize(
    "text, words",
    [
        ("a: [1, 2\n", "not valid YAML at line 2"),
        ("", "not a parameter file"),
        ("- 1\n- 2\n", "not a parameter file"),
        ("crane_sim:\n  rate: 500.0\n", "expected only 'ros__parameters' under it"),
        ("crane_sim:\n  ros__parameters: 3\n", "ros__parameters must map names to values"),
    ],
)
def test_a_malformed_file_is_one_error_line(tmp_path, text, words):
    f = write(tmp_path, text)
    (err,) = check_files([f])
    assert err.startswith(f"{f}: ") and words in err and "\n" not in err, err


def test_an_unreadable_file_is_one_error_line(tmp_path):
    (err,) = check_files([tmp_path / "missing.yaml"])
    assert err == f"{tmp_path / 'missing.yaml'}: cannot read: No such file or directory"


# --- the command line ------------------------------------------------------------------------


def test_the_command_line_exits_2_with_the_errors_and_0_for_the_suites_files(tmp_path, capsys):
    bad = write(tmp_path, "crane_sim:\n  ros__parameters:\n    payload_mas: 3.0\n")
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"error: {bad}: unknown parameter 'payload_mas' for crane_sim "
        "(did you mean 'payload_mass'?)\n"
    )
    assert main([str(p) for p in sorted((ROOT / "params").glob("*.yaml"))]) == 0
    assert main([]) == 2


def test_python_m_paramfiles_is_the_same_command(tmp_path):
    bad = write(tmp_path, "crane_controler:\n  ros__parameters:\n    law: pd\n")
    r = subprocess.run(
        [sys.executable, "-m", "crane_control.paramfiles", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert "unknown node 'crane_controler' (did you mean 'crane_controller'?)" in r.stderr
    assert "Traceback" not in r.stderr


# --- the names --------------------------------------------------------------------------------


def test_the_closest_name_is_difflibs_and_none_when_nothing_is_close():
    names = {"apdsmc.k_p", "apdsmc.k_d", "ecc.k_p"}
    assert closest_name("apdsmc.k_pp", names) == "apdsmc.k_p"
    assert closest_name("zzz", names) == ""
    assert unknown_parameter("zzz", "crane_sim", names) == "unknown parameter 'zzz' for crane_sim"


def test_every_node_accepts_rclpys_own_parameters():
    for node, names in node_parameters().items():
        assert names >= RCLPY_PARAMETERS, node
