"""The workspace installs as three ament_python packages that ROS 2 tooling can find."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import INSTALL, ROOT

PACKAGES = ("crane_msgs_py", "crane_sim", "crane_control")
EXECUTABLES = {
    "crane_sim": ("sim", "fake_testbed"),
    "crane_control": ("controller", "apdsmc", "logger", "driver", "bringup", "dashboard"),
}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_each_package_is_in_the_ament_index(pkg):
    marker = INSTALL / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg
    assert marker.is_file()
    assert (INSTALL / pkg / "share" / pkg / "package.xml").is_file()


@pytest.mark.parametrize("pkg", PACKAGES)
def test_sourcing_setup_bash_puts_the_package_on_ament_prefix_path(pkg):
    out = subprocess.run(
        ["bash", "-c", f"source '{INSTALL}/setup.bash' && echo $AMENT_PREFIX_PATH"],
        capture_output=True,
        text=True,
        check=True,
        env={k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"},
    ).stdout
    assert str(INSTALL / pkg) in out.strip().split(":")


def test_colcon_sees_three_ament_python_packages():
    out = subprocess.run(
        [str(Path(sys.executable).parent / "colcon"), "list"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for pkg in PACKAGES:
        assert f"{pkg}\t{pkg}\t(ros.ament_python)" in out


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_is_format_3_and_parses_strictly(pkg):
    from catkin_pkg.package import parse_package

    warnings: list[str] = []
    p = parse_package(ROOT / pkg / "package.xml", warnings=warnings)
    assert p.package_format == 3
    assert p.name == pkg
    assert warnings == []
    assert (ROOT / pkg / "resource" / pkg).is_file()


@pytest.mark.parametrize("pkg, exe", [(p, e) for p, exes in EXECUTABLES.items() for e in exes])
def test_executables_install_where_ros2_run_looks(pkg, exe):
    path = INSTALL / pkg / "lib" / pkg / exe
    assert path.is_file() and os.access(path, os.X_OK)


def test_scripts_force_localhost_discovery():
    env_sh = (ROOT / "scripts" / "_env.sh").read_text()
    assert "export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in env_sh
    for script in (ROOT / "scripts").iterdir():
        if script.is_file() and not script.name.startswith("_") and script.suffix != ".py":
            assert "_env.sh" in script.read_text(), f"{script.name} does not source _env.sh"


def test_ci_runs_exactly_the_readme_test_command():
    assert "exec scripts/test\n" in (ROOT / ".ci" / "run").read_text()
    assert "scripts/test" in (ROOT / "README.md").read_text()


def test_the_test_session_itself_runs_on_localhost_and_a_private_domain():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 100
