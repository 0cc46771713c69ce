"""Helpers for tests that start nodes: installed executables, child processes, spinning."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from crane_control.tools.procs import Proc

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
"""The colcon install space (scripts/setup builds it)."""


def load_script(name: str):
    """``scripts/<name>.py`` imported as a module (its pure functions, without running it)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def fresh_domain_env() -> dict[str, str]:
    """The environment without a domain: a script run with it locks a free one of its own,
    as from a shell. (Not the session's domain: a node an earlier test killed with SIGKILL
    stays on that graph for about 20 s, and the script would refuse to start there.)"""
    from crane_msgs_py.runtime.domain import HELD_ENV

    return {k: v for k, v in os.environ.items() if k not in ("ROS_DOMAIN_ID", HELD_ENV)}


def executable(package: str, name: str) -> Path:
    """Installed path of a node executable, as ``ros2 run PACKAGE NAME`` would find it."""
    return INSTALL / package / "lib" / package / name


class NodeProcess(Proc):
    """A node executable run as a child process (:class:`~crane_control.tools.procs.Proc`,
    as the scripts run them); always stopped by its fixture. Make it from the test's own
    thread, which outlives it (the kernel kills it when that thread's process dies).
    Output goes to a log file, never a pipe that could fill up and block the node."""

    def __init__(self, argv: list[str], log_path: Path, env: dict[str, str] | None = None):
        super().__init__(Path(argv[0]).name, argv, log_path, env)
        self.argv = argv
        self.log_path = log_path
        self.returncode: int | None = None

    @property
    def proc(self) -> subprocess.Popen:
        return self.p

    @property
    def pid(self) -> int:
        return self.p.pid

    def output(self) -> str:
        self._fh.flush()
        return self.log_path.read_text(errors="replace")

    def signal(self, sig: int) -> None:
        if self.alive():
            os.killpg(self.p.pid, sig)

    def wait(self, timeout: float) -> int | None:
        try:
            self.returncode = self.p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None
        return self.returncode

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each given ``timeout`` seconds."""
        self.returncode = super().stop(timeout)
        return self.returncode


def spin_until(
    executor, predicate: Callable[[], bool], timeout: float, step: float = 0.01
) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` [s] passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return predicate()
