"""The opt-in composed process (crane_control.compose): plant + controller in one process.

In lock-step it must give the pure model's run exactly, with the logger as a process of
its own reading the controller's batched records; bad input is one line and exit 2.
"""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

from crane_control.scenarios import GAINS_FILE, TESTBED_FILE
from crane_control.tools.checkout import PARAMS

from helpers import NodeProcess

pytestmark = [pytest.mark.system, pytest.mark.timeout(120)]

STEPS = 2000


def test_sim_and_controller_composed_in_lockstep_are_the_pure_model(start_node, tmp_path):
    from crane_control.laws import LAWS
    from crane_control.simulate import simulate

    run = tmp_path / "run"
    # plant_samples: the logger reads the plant's samples too, so the plant's gate of two
    # readers below waits for it
    logger = start_node(
        "crane_control", "logger", "-p", f"output_dir:={run}", "-p", f"duration:={STEPS / 1e3}",
        "-p", "plant_samples:=true",
    )  # fmt: skip
    composed = NodeProcess(
        [
            sys.executable, "-m", "crane_control.compose", "sim", "--ros-args",
            "--params-file", str(PARAMS / TESTBED_FILE),
            "--params-file", str(PARAMS / GAINS_FILE),
            "-p", "crane_sim:mode:=lockstep",
            "-p", "crane_sim:lockstep_min_subscribers:=2",  # the controller and the logger
            "-p", f"crane_sim:lockstep_steps:={STEPS + 100}",
            "-p", "crane_controller:record_batch:=10",
        ],
        tmp_path / "compose.log",
    )  # fmt: skip
    try:
        assert logger.wait(90) == 0, logger.output()
        assert composed.wait(30) == 0, composed.output()
    finally:
        composed.stop()
    out = (tmp_path / "compose.log").read_text(errors="replace")
    assert "stopped: last command 0 N" in out, out
    df = pd.read_csv(run / "log.csv")
    assert len(df) >= STEPS and list(df["seq"][:STEPS]) == list(range(STEPS))
    tr = simulate(LAWS["apdsmc"](), duration=STEPS / 1e3)
    assert max(abs(df["x_m"].to_numpy()[:STEPS] - tr.x[:STEPS])) < 1e-9
    assert max(abs(df["force_n"].to_numpy()[:STEPS] - tr.force[:STEPS])) < 1e-9


@pytest.mark.parametrize("args", [[], ["robot"], ["--ros-args"]])
def test_a_missing_or_unknown_plant_is_one_line_and_exit_2(args):
    r = subprocess.run(
        [sys.executable, "-m", "crane_control.compose", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "usage: python -m crane_control.compose {sim|driver}" in r.stderr
