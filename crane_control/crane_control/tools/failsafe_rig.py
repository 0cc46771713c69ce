"""The rig of ``scripts/measure_driver_failsafe``: the emulated board (``fake_testbed`` as
a process, its control port and its record) and an operator node that calls the driver's
services and publishes a NaN command (rclpy, imported when it is made)."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from crane_control.tools.failsafe import RECORD_COLUMNS, RECORD_FIELDS
from crane_msgs_py.runtime.childproc import die_with_parent


def wait(pred, timeout: float, step: float = 0.01) -> bool:
    """Poll ``pred`` every ``step`` seconds until it holds or ``timeout`` passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


class Board:
    """``fake_testbed`` (the installed ``executable``) with its record in ``tmp``."""

    def __init__(self, tmp: Path, priority: int, executable: str) -> None:
        self.info_file = tmp / "board.json"
        self.record = tmp / "board.csv"
        self.log = open(tmp / "board.log", "wb")
        self.proc = subprocess.Popen(
            [
                executable,
                "--info-file",
                str(self.info_file),
                "--record",
                str(self.record),
                "--realtime-priority",
                str(priority),
            ],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=die_with_parent,
        )
        deadline = time.monotonic() + 15
        while not self.info_file.exists():
            if time.monotonic() > deadline or self.proc.poll() is not None:
                sys.exit("error: fake_testbed did not start")
            time.sleep(0.02)
        self.info = json.loads(self.info_file.read_text())
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.5)

    def control(self, text: str) -> dict:
        for _ in range(10):
            self.sock.sendto(text.encode(), ("127.0.0.1", self.info["control_port"]))
            try:
                return json.loads(self.sock.recv(65536))
            except TimeoutError:
                continue
        sys.exit(f"error: fake_testbed does not answer {text!r}")

    def mark(self) -> int:
        """The record's current end: :meth:`zero_after` reads only what is written after it."""
        return self.record.stat().st_size if self.record.exists() else 0

    def zero_after(self, t: float, start: int, timeout: float = 3.0) -> tuple[float, float] | None:
        """(arrival of the first zero command, start of the first 0 N period) after ``t``,
        reading the record from byte ``start`` on.

        It waits before reading and reads only the new tail: parsing the whole record
        (100k+ rows) every 50 ms loaded this 2-core machine exactly while the driver had
        to react, and so skewed the very latency it measures."""
        time.sleep(0.2)
        deadline = time.monotonic() + timeout
        rx = applied = None
        buf = ""
        with open(self.record) as f:
            f.seek(max(0, start - 1))
            if start and f.read(1) != "\n":
                f.readline()  # the mark fell inside a row: skip its rest
            while True:
                buf += f.read()
                *rows, buf = buf.split("\n")
                for line in rows:
                    r = line.split(",")
                    if len(r) != RECORD_FIELDS:
                        continue
                    try:
                        tm, cmd, cmd_rx, force = (float(r[i]) for i in RECORD_COLUMNS)
                    except ValueError:
                        continue
                    if tm < t:
                        continue
                    if rx is None and cmd == 0.0:
                        rx = cmd_rx
                    if applied is None and force == 0.0:
                        applied = tm
                    if rx is not None and applied is not None:
                        return rx, applied
                if time.monotonic() > deadline:
                    return None
                time.sleep(0.05)

    def stop(self) -> None:
        for sig in (signal.SIGINT, signal.SIGKILL):
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, sig)
                try:
                    self.proc.wait(3)
                except subprocess.TimeoutExpired:
                    continue
        self.log.close()


class Operator:
    """This script's own node: calls the driver's services."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from std_srvs.srv import Trigger

        from crane_msgs_py.runtime.executor import BackgroundSpin

        rclpy.init(args=[])
        self.node = rclpy.create_node("failsafe_operator")
        self._Trigger = Trigger
        self.clients = {
            n: self.node.create_client(Trigger, f"/crane_driver/{n}")
            for n in ("arm", "disarm", "reset", "emergency_stop")
        }
        from std_msgs.msg import Float64

        from crane_msgs_py.qos import CONTROL_QOS

        self._nan = Float64(data=math.nan)
        self.nan_pub = self.node.create_publisher(Float64, "force_command", CONTROL_QOS)
        from crane_control.tools.lifecycle_client import LifecycleClient

        self.lifecycle = LifecycleClient(self.node)
        self.ex = EventsExecutor()
        self.ex.add_node(self.node)
        self._spin = BackgroundSpin(self.ex)

    def call(self, name: str) -> tuple[bool, str]:
        c = self.clients[name]
        if not c.wait_for_service(timeout_sec=10.0):
            sys.exit(f"error: /crane_driver/{name} not available")
        fut = c.call_async(self._Trigger.Request())
        deadline = time.monotonic() + 5.0
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if not fut.done():
            return False, "no answer"
        return fut.result().success, fut.result().message

    def arm(self) -> tuple[bool, str]:
        """Arm through the driver's life cycle (activate, or ~/arm once active)."""
        from crane_control.tools.lifecycle_client import arm

        return arm(self.lifecycle, self.call)

    def publish_nan(self) -> None:
        self.nan_pub.publish(self._nan)

    def close(self) -> None:
        import rclpy

        self._spin.stop()
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()
