"""The pure core (model, laws, metrics) never imports rclpy or message packages."""

import re
import subprocess
import sys
from pathlib import Path

PURE_MODULES = [
    "crane_msgs_py",
    "crane_msgs_py.runtime.domain",
    "crane_msgs_py.state",
    "crane_msgs_py.topics",
    "crane_msgs_py.runtime.childproc",
    "crane_msgs_py.runtime.paramnames",
    "crane_msgs_py.cdr",
    "crane_msgs_py.controller_state",
    "crane_msgs_py.runtime.schema",
    "crane_msgs_py.runtime.realtime",
    "crane_sim.model",
    "crane_sim.pacing",
    "crane_sim.plant",
    "crane_sim.settings",
    "crane_sim.sim_diagnostics",
    "crane_sim.testbed_protocol",
    "crane_sim.testbed_link",
    "crane_sim.testbed_device",
    "crane_sim.fake_testbed",
    "crane_sim.fake_testbed_ports",
    "crane_control.laws",
    "crane_control.laws.common",
    "crane_control.laws.apdsmc",
    "crane_control.laws.lqr",
    "crane_control.laws.ecc",
    "crane_control.laws.smc",
    "crane_control.laws.pd",
    "crane_control.loop",
    "crane_control.simulate",
    "crane_control.compiled",
    "crane_control.metrics",
    "crane_control.csvlog",
    "crane_control.csvlog.columns",
    "crane_control.csvlog.seqtrack",
    "crane_control.csvlog.pairing",
    "crane_control.csvlog.files",
    "crane_control.csvlog.paramlog",
    "crane_control.csvlog.runlog",
    "crane_control.batch",
    "crane_control.report",
    "crane_control.driver_config",
    "crane_control.driver_calibration",
    "crane_control.driver_faults",
    "crane_control.driver_core",
    "crane_control.driver_diagnostics",
    "crane_control.driver_link",
    "crane_control.controller_params",
    "crane_control.paramfiles",
    "crane_control.scenarios",
    "crane_control.tools.procs",
    "crane_control.tools.runs",
    "crane_control.tools.procstat",
    "crane_control.tools.graph",
    "crane_control.tools.compare",
    "crane_control.tools.bench",
    "crane_control.tools.bench_ab",
    "crane_control.record_batch",
    "crane_control.tools.soak",
    "crane_control.tools.failsafe",
    "crane_control.tools.failsafe_rig",
    "crane_control.paramdoc",
    "crane_control.design.kernel",
    "crane_control.design.runs",
    "crane_control.design.grid",
    "crane_control.design.space",
    "crane_control.design.cost",
    "crane_control.design.tuning",
    "crane_control.design.robustness",
    "crane_control.design.gainfile",
    "crane_control.design.dask_runner",
    "crane_control.tools.design_cli",
    "crane_control.tools.robustness",
    "crane_control.tools.tune",
]
FORBIDDEN = ("rclpy", "sensor_msgs", "std_msgs", "rcl_interfaces", "diagnostic_msgs")


def test_pure_modules_import_no_ros():
    # One interpreter imports them in turn and names, for each ROS module that appears,
    # the pure module whose import brought it in (one process instead of one per module:
    # an interpreter start costs ~0.4 s).
    code = (
        "import sys, importlib\n"
        f"forbidden = {FORBIDDEN!r}\n"
        "bad = []\n"
        "for mod in sys.argv[1:]:\n"
        "    before = set(sys.modules)\n"
        "    importlib.import_module(mod)\n"
        "    new = sorted(m for m in set(sys.modules) - before if m.split('.')[0] in forbidden)\n"
        "    if new:\n"
        "        bad.append(f'{mod} pulls in {new[0]}')\n"
        "print('; '.join(bad))\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code, *PURE_MODULES], capture_output=True, text=True)
    assert r.returncode == 0, f"{r.stdout.strip()} {r.stderr[-500:]}"


PLAIN_PATH = [
    "crane_control.laws",
    "crane_control.loop",
    "crane_control.simulate",
    "crane_sim.plant",
]


def test_the_plain_path_never_loads_numba():
    """The nodes run the laws and the model as plain Python: numba (and its start-up cost)
    is loaded only by the compiled path."""
    code = (
        "import sys, importlib\n"
        "for mod in sys.argv[1:]:\n"
        "    importlib.import_module(mod)\n"
        "    if 'numba' in sys.modules:\n"
        "        sys.exit(mod + ' loads numba')\n"
    )
    r = subprocess.run([sys.executable, "-c", code, *PLAIN_PATH], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-500:]


def test_the_friction_of_eq_3_is_written_once_in_production_code():
    """f_rx = f0rx tanh(x'/eps) - k_rx |x'| x' appears in crane_sim.model.friction_rx only;
    every other user calls it."""
    root = Path(__file__).resolve().parents[1]
    pattern = re.compile(r"tanh\(.*\).*abs\(")
    hits = [
        f"{path.relative_to(root)}:{i}"
        for pkg in ("crane_sim", "crane_control", "crane_msgs_py", "scripts")
        for path in sorted((root / pkg).rglob("*.py"))
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == ["crane_sim/crane_sim/model.py:" + str(_friction_line(root))], hits


def _friction_line(root: Path) -> int:
    lines = (root / "crane_sim/crane_sim/model.py").read_text().splitlines()
    found = [i for i, line in enumerate(lines, 1) if "# eq. (3)" in line and "tanh" in line]
    return found[0] if found else -1
