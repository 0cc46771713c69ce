"""The launch file for ROS installs: installed, and naming executables and files that exist.

``ros2 launch`` is not on this machine's registries, so the file is checked statically.
"""

import ast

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


def test_every_params_file_it_names_is_installed():
    names = {
        n.value
        for n in ast.walk(_tree())
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.endswith(".yaml")
    }
    assert {"testbed.yaml", "table1.yaml"} <= names
    for name in names:
        assert (SHARE / "params" / name).is_file(), f"params/{name} not installed"
