"""The launch file for ROS installs: installed, and naming executables and files that exist.

``ros2 launch`` is not on this machine's registries, so the file is checked statically.
"""

import ast

from crane_control.scenarios import CASES, GAINS_FILE, TESTBED_FILE

from helpers import INSTALL, ROOT

SHARE = INSTALL / "crane_control" / "share" / "crane_control"
LAUNCH = SHARE / "launch" / "experiment.launch.py"


def _tree():
    return ast.parse(LAUNCH.read_text())


def test_the_launch_file_is_installed_to_share_launch():
    assert LAUNCH.is_file()
    assert LAUNCH.read_text() == (ROOT / "crane_control/launch/experiment.launch.py").read_text()


def test_it_starts_the_three_nodes_by_installed_executable():
    nodes = []
    for call in ast.walk(_tree()):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node":
            kw = {k.arg: k.value.value for k in call.keywords if isinstance(k.value, ast.Constant)}
            nodes.append((kw["package"], kw["executable"], kw["name"]))
    assert sorted(n[2] for n in nodes) == ["crane_controller", "crane_logger", "crane_sim"]
    for pkg, exe, _ in nodes:
        assert (INSTALL / pkg / "lib" / pkg / exe).is_file(), f"{pkg}/{exe} not installed"


def test_its_cases_and_files_come_from_the_registry_of_cases():
    imported = {
        alias.name
        for n in ast.walk(_tree())
        if isinstance(n, ast.ImportFrom) and n.module == "crane_control.scenarios"
        for alias in n.names
    }
    assert {"CASES", "TESTBED_FILE", "GAINS_FILE"} <= imported
    literals = {
        n.value
        for n in ast.walk(_tree())
        if isinstance(n, ast.Constant) and isinstance(n.value, str)
    }
    assert not [s for s in literals if s.endswith(".yaml")], "a file written out again"
    assert literals & set(CASES) <= {"nominal"}, "a case written out again (but the default)"


def test_every_params_file_of_the_cases_is_installed():
    names = {TESTBED_FILE, GAINS_FILE} | {c.params_file for c in CASES.values() if c.params_file}
    for name in names:
        assert (SHARE / "params" / name).is_file(), f"params/{name} not installed"
