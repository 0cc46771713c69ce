"""Helpers for tests that start nodes: installed executables, child processes, spinning."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from crane_msgs_py.runtime.childproc import die_with_parent

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
"""The colcon install space (scripts/setup builds it)."""


def load_script(name: str):
    """``scripts/<name>.py`` imported as a module (its pure functions, without running it)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def executable(package: str, name: str) -> Path:
    """Installed path of a node executable, as ``ros2 run PACKAGE NAME`` would find it."""
    return INSTALL / package / "lib" / package / name


class NodeProcess:
    """A node executable run as a child process; always stopped by its fixture, and
    killed by the kernel if this process dies first (:mod:`crane_msgs_py.runtime.childproc`; make
    it from the test's own thread, which outlives it).

    Output goes to a log file (never a pipe that could fill up and block the node).
    """

    def __init__(self, argv: list[str], log_path: Path, env: dict[str, str] | None = None):
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen(
            argv,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, **(env or {})},
            start_new_session=True,  # its own process group: signals reach only it
            preexec_fn=die_with_parent,  # a crashed test session leaves no node running
        )
        self.returncode: int | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def signal(self, sig: int) -> None:
        if self.alive():
            os.killpg(self.proc.pid, sig)

    def wait(self, timeout: float) -> int | None:
        try:
            self.returncode = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None
        return self.returncode

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each given ``timeout`` seconds."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self.alive():
                break
            self.signal(sig)
            if self.wait(timeout) is not None:
                break
        self.returncode = self.proc.wait(timeout=timeout)
        self._log.close()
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
