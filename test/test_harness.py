"""The test session's own safety nets (conftest.py): a crash leaves a stack to read."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).resolve().parent

CRASHING_TEST = """
import ctypes

import pytest


@pytest.mark.node
def test_that_crashes_after_making_an_events_executor(ros_context):
    from crane_msgs_py.runtime.executor import make_executor

    make_executor("events", context=ros_context)
    ctypes.string_at(0)  # a segfault, as in a native library
"""


@pytest.mark.node
@pytest.mark.timeout(120)
def test_a_segfault_in_a_test_prints_the_python_stack_of_the_crashing_test(tmp_path):
    # rclpy's EventsExecutor() re-enables faulthandler on sys.stderr, which during a test is
    # pytest's capture file: the stack went down with the process, and the run ended with
    # a bare "Segmentation fault". The session (this conftest, loaded as a plugin into a
    # pytest of its own) keeps it on the terminal.
    (tmp_path / "test_crash.py").write_text(CRASHING_TEST)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(TEST_DIR), os.environ.get("PYTHONPATH", "")]),
        "CRANE_TEST_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"],  # this session's own domain
    }
    argv = [sys.executable, "-m", "pytest", "-p", "conftest", "-p", "no:cacheprovider", "-q"]
    argv += ["-c", os.devnull, "--rootdir", str(tmp_path), str(tmp_path / "test_crash.py")]
    r = subprocess.run(
        argv,
        capture_output=True,
        text=True,
        timeout=100,
        env=env,
        cwd=tmp_path,
    )
    out = r.stdout + r.stderr
    assert r.returncode == -signal.SIGSEGV, out
    assert "Fatal Python error: Segmentation fault" in out, out
    assert "test_that_crashes_after_making_an_events_executor" in out, out
