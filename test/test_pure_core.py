"""The pure core (model, laws, metrics) never imports rclpy or message packages."""

import subprocess
import sys

import pytest

PURE_MODULES = [
    "crane_msgs_py",
    "crane_msgs_py.domain",
    "crane_msgs_py.state",
    "crane_msgs_py.topics",
    "crane_msgs_py.childproc",
    "crane_msgs_py.paramnames",
    "crane_sim.model",
    "crane_sim.plant",
    "crane_sim.testbed_protocol",
    "crane_sim.testbed_device",
    "crane_sim.fake_testbed",
    "crane_control.laws",
    "crane_control.laws.common",
    "crane_control.laws.apdsmc",
    "crane_control.laws.lqr",
    "crane_control.laws.ecc",
    "crane_control.laws.smc",
    "crane_control.laws.pd",
    "crane_control.loop",
    "crane_control.simulate",
    "crane_control.fastloop",
    "crane_control.metrics",
    "crane_control.csvlog",
    "crane_control.batch",
    "crane_control.report",
    "crane_control.driver_core",
    "crane_control.controller_params",
    "crane_control.paramfiles",
    "crane_control.scenarios",
    "crane_control.tools.procs",
    "crane_control.tools.runs",
    "crane_control.tools.procstat",
    "crane_control.tools.graph",
    "crane_control.tools.compare",
    "crane_control.tools.bench",
    "crane_control.tools.soak",
    "crane_control.tools.failsafe",
    "crane_control.tools.failsafe_rig",
]
FORBIDDEN = ("rclpy", "sensor_msgs", "std_msgs", "rcl_interfaces", "diagnostic_msgs")


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_module_imports_no_ros(module):
    code = (
        f"import sys, importlib; importlib.import_module({module!r}); "
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]; "
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, f"{module} pulls in {r.stdout.strip()} {r.stderr[-500:]}"
