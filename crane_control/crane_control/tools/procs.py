"""Node processes of the scripts: each in its own process group with a log file, stopped
the way ``ros2 launch`` stops them (SIGINT first), and killed by the kernel if the script
dies first (:mod:`crane_msgs_py.runtime.childproc`). No rclpy."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from crane_msgs_py.runtime.childproc import die_with_parent


def executable(install: Path, package: str, name: str) -> str:
    """Installed path of a node executable, as ``ros2 run PACKAGE NAME`` finds it; exits
    with the reason when it is not installed (before anything is started)."""
    path = install / package / "lib" / package / name
    if not path.exists():
        sys.exit(f"error: {path} is not installed; run scripts/setup")
    return str(path)


class Proc:
    """A node process with its own process group and a log file in the run folder."""

    def __init__(
        self, name: str, argv: list[str], log: Path, env: dict[str, str] | None = None
    ) -> None:
        """``env`` adds to (or overrides) this process's environment."""
        self.name = name
        self.log = log
        self._fh = open(log, "wb")
        self.p = subprocess.Popen(
            argv,
            stdout=self._fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, **env} if env else None,
            start_new_session=True,  # its own process group: signals reach only it
            preexec_fn=die_with_parent,  # dies with the script that started it
        )

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, timeout: float = 5.0) -> int:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.p.poll() is not None:
                break
            os.killpg(self.p.pid, sig)
            try:
                self.p.wait(timeout)
                break
            except subprocess.TimeoutExpired:
                print(f"  {self.name} did not stop on {sig.name}", file=sys.stderr)
        rc = self.p.wait()
        self._fh.close()
        return rc

    def tail(self, n: int = 15) -> str:
        self._fh.flush()
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])


def stop_all(procs: list[Proc]) -> dict[str, int]:
    """Stop ``procs`` in the order given; {name: exit status}."""
    return {p.name: p.stop() for p in procs}


def exit_reason(p: Proc, when: str) -> str:
    """Why ``p`` exited: its status and the line of its log that says why (a node that
    refuses a start parameter prints one ``error: ...`` line and exits 2)."""
    text = p.log.read_text(errors="replace") if p.log.exists() else ""
    lines = [ln.strip() for ln in text.splitlines()[-40:] if ln.strip()]
    said = [ln for ln in lines if ln.startswith("error:") or "Error" in ln] or lines[-1:]
    why = said[-1] if said else "no output"
    return f"{p.name} exited {when} (status {p.p.returncode}): {why}"


def ended(procs: list[Proc], when: str = "during start-up") -> str:
    """:func:`exit_reason` of the first of ``procs`` that has exited, or ""."""
    return next((exit_reason(p, when) for p in procs if not p.alive()), "")


def wait_for(pred: Callable[[], bool], timeout: float, procs: list[Proc], what: str) -> None:
    """Wait until ``pred()`` holds; RuntimeError when one of ``procs`` exits first (with
    its log's tail) or after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        dead = [p for p in procs if not p.alive()]
        if dead:
            p = dead[0]
            raise RuntimeError(f"{p.name} exited while waiting for {what}:\n{p.tail()}")
        time.sleep(0.05)
    raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}")


def json_line(log: Path, tag: str) -> dict:
    """The JSON of a node's ``TAG {...}`` log line (the simulator's ``LOOP_TIMING``);
    RuntimeError with the log's tail when there is none."""
    m = re.search(tag + r" (\{.*\})", log.read_text(errors="replace"))
    if not m:
        raise RuntimeError(f"no {tag} line in {log}:\n{log.read_text(errors='replace')[-1500:]}")
    return json.loads(m.group(1))
