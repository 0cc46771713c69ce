"""``fake_testbed``: the testbed's motion board, emulated, for the driver to talk to.

A plain Python process (no ROS): :class:`~crane_sim.testbed_device.TestbedDevice` runs
the crane model at 1 kHz and speaks ``docs/testbed-protocol.md`` over
(:mod:`crane_sim.fake_testbed_ports`)

* a pseudo-terminal (``--pty``; ``--pty-link PATH`` makes a symlink to it), the serial
  transport of the driver (pyserial opens the pty like ``/dev/ttyUSB0``), and
* UDP on 127.0.0.1 (``--udp-port``, 0 picks a free port): states go to the address of
  the last valid host frame, as the real board does.

Faults are injected from the command line (``--estop``, ``--drop-every`` ...) or at run
time through a small text protocol on a UDP control port on 127.0.0.1 (``--control-port``):
one command per datagram, one JSON reply. Commands::

    status                       device state and counters
    estop 0|1                    the emergency-stop button
    amp_fault 0|1                the amplifier fault line
    limit left|right 0|1|auto    force an end switch (auto: from the position)
    drop N                       do not send the next N state frames
    corrupt N                    flip one payload bit in each of the next N state frames
    garbage N                    write N random bytes into the stream (pty) / a datagram (udp)
    silence S                    send nothing for S seconds (0 ends it)
    kick W                       add W [rad/s] to the swing rate
    push F                       horizontal force F [N] on the payload until changed
    disarm                       the board drops ARMED on its own
    quit                         exit

``--record PATH`` writes one CSV row per period with the host monotonic time, the force
applied, and the command in force with its arrival time, so a test or
``scripts/measure_driver_failsafe`` can tell when the board saw zero force. When ready,
the process prints one JSON line (``{"ready": true, "udp_port": ..., "pty": ...}``) and
writes the same to ``--info-file``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import selectors
import signal
import socket
import sys
import time
from pathlib import Path

from crane_msgs_py.runtime.realtime import check_priority, request_fifo
from crane_sim.fake_testbed_ports import PtyLink, UdpLink
from crane_sim.model import CraneParams, PlantState
from crane_sim.testbed_device import DeviceConfig, TestbedDevice
from crane_sim.testbed_link import Sender
from crane_sim.testbed_protocol import HEADER_SIZE

RECORD_HEADER = (
    "t_mono_s,device_time_us,x_m,x_dot_mps,theta_rad,theta_dot_radps,force_applied_n,"
    "force_cmd_n,cmd_rx_mono_s,armed,status\n"
)
MAX_CATCH_UP = 50
"""Periods run back to back after a stall; beyond this the schedule is reset [periods]."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    d = DeviceConfig()
    p = argparse.ArgumentParser(
        prog="fake_testbed",
        description="Emulated testbed motion board (docs/testbed-protocol.md) over a pty "
        "and/or UDP on 127.0.0.1, backed by the crane model at 1 kHz.",
    )
    p.add_argument("--udp-port", type=int, default=0, help="UDP port on 127.0.0.1 (0: pick)")
    p.add_argument("--no-udp", action="store_true", help="no UDP link")
    p.add_argument("--pty", action="store_true", help="also serve a pseudo-terminal")
    p.add_argument("--pty-link", type=Path, help="symlink to the pty (implies --pty)")
    p.add_argument("--control-port", type=int, default=0, help="control port (0: pick)")
    p.add_argument("--info-file", type=Path, help="write the ready JSON here too")
    p.add_argument("--record", type=Path, help="CSV of every period")
    p.add_argument("--duration", type=float, default=0.0, help="exit after S seconds (0: never)")
    p.add_argument("--seed", type=int, default=1, help="random seed (corruption, garbage)")
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        help="run the loop under SCHED_FIFO at this priority, as a board's firmware would "
        "run undisturbed (0: normal scheduling; needs CAP_SYS_NICE)",
    )
    g = p.add_argument_group("board and encoders")
    g.add_argument("--period", type=float, default=d.period, help="[s] (0.001)")
    g.add_argument("--counts-per-metre", type=float, default=d.counts_per_metre)
    g.add_argument("--counts-per-radian", type=float, default=d.counts_per_radian)
    g.add_argument("--trolley-zero-counts", type=int, default=d.trolley_zero_counts)
    g.add_argument("--swing-zero-counts", type=int, default=d.swing_zero_counts)
    g.add_argument("--trolley-sign", type=int, default=d.trolley_sign, choices=(-1, 1))
    g.add_argument("--swing-sign", type=int, default=d.swing_sign, choices=(-1, 1))
    g.add_argument("--force-sign", type=int, default=d.force_sign, choices=(-1, 1))
    g.add_argument("--limit-left", type=float, default=d.limit_left, help="[m] x-min switch")
    g.add_argument("--limit-right", type=float, default=d.limit_right, help="[m] x-max switch")
    g.add_argument("--link-timeout", type=float, default=d.link_timeout, help="[s] (0.1)")
    g.add_argument("--command-hold", type=float, default=d.command_hold, help="[s] (0.05)")
    g.add_argument("--max-force", type=float, default=d.max_force, help="[N] amplifier limit")
    g.add_argument("--time-offset-us", type=int, default=0, help="board clock at start [µs]")
    g = p.add_argument_group("plant")
    g.add_argument("--x0", type=float, default=0.0, help="initial trolley position [m]")
    g.add_argument("--theta0", type=float, default=0.0, help="initial swing angle [rad]")
    g.add_argument("--payload-mass", type=float, default=CraneParams().payload_mass)
    g.add_argument("--cable-length", type=float, default=CraneParams().cable_length)
    g.add_argument("--hold", action="store_true", help="freeze the plant (calibration)")
    g = p.add_argument_group("faults at start")
    g.add_argument("--estop", action="store_true", help="emergency stop pressed")
    g.add_argument("--amp-fault", action="store_true", help="amplifier fault")
    g.add_argument("--drop-every", type=int, default=0, help="drop every N-th state frame")
    g.add_argument("--corrupt-every", type=int, default=0, help="corrupt every N-th frame")
    a = p.parse_args(argv)
    reason = check_priority(a.realtime_priority)
    if reason:
        p.error(reason)
    if a.no_udp and not (a.pty or a.pty_link):
        p.error("--no-udp needs --pty or --pty-link: the board must have a link")
    return a


class FakeTestbed:
    """The I/O loop around one :class:`TestbedDevice`."""

    def __init__(self, a: argparse.Namespace) -> None:
        cfg = DeviceConfig(
            period=a.period,
            counts_per_metre=a.counts_per_metre,
            counts_per_radian=a.counts_per_radian,
            trolley_zero_counts=a.trolley_zero_counts,
            swing_zero_counts=a.swing_zero_counts,
            trolley_sign=a.trolley_sign,
            swing_sign=a.swing_sign,
            force_sign=a.force_sign,
            limit_left=a.limit_left,
            limit_right=a.limit_right,
            link_timeout=a.link_timeout,
            command_hold=a.command_hold,
            max_force=a.max_force,
            time_offset_us=a.time_offset_us,
        )
        plant = CraneParams(payload_mass=a.payload_mass, cable_length=a.cable_length)
        self.device = TestbedDevice(
            cfg, plant.checked(), PlantState(a.x0, 0.0, a.theta0, 0.0), hold=a.hold
        )
        inj = self.device.inject
        inj.estop, inj.amp_fault = a.estop, a.amp_fault
        inj.drop_every, inj.corrupt_every = a.drop_every, a.corrupt_every
        self.rng = random.Random(a.seed)
        self.sender = Sender()
        self.links: list[PtyLink | UdpLink] = []
        if a.pty or a.pty_link:
            self.links.append(PtyLink(a.pty_link))
        if not a.no_udp:
            self.links.append(UdpLink(a.udp_port))
        self.control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.control.bind(("127.0.0.1", a.control_port))
        self.control.setblocking(False)
        self.record = open(a.record, "w", buffering=1 << 16) if a.record else None
        if self.record:
            self.record.write(RECORD_HEADER)
        self.duration = a.duration
        self.running = True
        self.overruns = 0
        self.sent = {"send": 0, "drop": 0, "corrupt": 0, "silent": 0}
        self.garbage_bytes = 0

    def info(self) -> dict[str, object]:
        out: dict[str, object] = {"ready": True, "pid": os.getpid()}
        out["control_port"] = self.control.getsockname()[1]
        for link in self.links:
            if isinstance(link, UdpLink):
                out["udp_port"] = link.port
            else:
                out["pty"] = link.path
                out["pty_link"] = str(link.link) if link.link else None
        return out

    # --- control channel ----------------------------------------------------------------

    def status(self) -> dict[str, object]:
        d = self.device
        p = d.plant
        out: dict[str, object] = {
            "t_mono_s": time.monotonic(),
            "x": p.x,
            "x_dot": p.x_dot,
            "theta": p.theta,
            "theta_dot": p.theta_dot,
            "armed": d.armed,
            "host_timeout": d.host_timeout,
            "applied_force": d.config.force_sign * d.applied,
            "command": d.command,
            "status_bits": int(d.sample().status),
            "ticks": d.ticks,
            "overruns": self.overruns,
            "frames": dict(self.sent),
            "garbage_bytes_sent": self.garbage_bytes,
            **{k: getattr(d.counters, k) for k in d.counters.__slots__},
        }
        for link in self.links:
            kind = "udp" if isinstance(link, UdpLink) else "pty"
            out[f"{kind}_rx"] = link.receiver.counters.as_dict()
        return out

    def command(self, text: str, now: float) -> dict[str, object]:
        words = text.split()
        if not words:
            return {"ok": False, "error": "empty command"}
        cmd, args = words[0], words[1:]
        d, inj = self.device, self.device.inject

        def flag(i: int = 0) -> bool:
            if args[i] not in ("0", "1"):
                raise ValueError(f"expected 0 or 1, got {args[i]!r}")
            return args[i] == "1"

        try:
            if cmd == "status":
                return {"ok": True, **self.status()}
            if cmd == "estop":
                inj.estop = flag()
            elif cmd == "amp_fault":
                inj.amp_fault = flag()
            elif cmd == "limit":
                side, val = args[0], args[1]
                if side not in ("left", "right") or val not in ("0", "1", "auto"):
                    raise ValueError("usage: limit left|right 0|1|auto")
                setattr(inj, f"limit_{side}", None if val == "auto" else val == "1")
            elif cmd == "drop":
                inj.drop = int(args[0])
            elif cmd == "corrupt":
                inj.corrupt = int(args[0])
            elif cmd == "garbage":
                self.send_garbage(int(args[0]))
            elif cmd == "silence":
                s = float(args[0])
                inj.silent_until = now + s if s > 0 else -math.inf
            elif cmd == "kick":
                d.kick(float(args[0]))
            elif cmd == "push":
                inj.payload_force = float(args[0])
            elif cmd == "disarm":
                d.armed = False
            elif cmd == "quit":
                self.running = False
            else:
                return {"ok": False, "error": f"unknown command {cmd!r}"}
        except (IndexError, ValueError) as e:
            return {"ok": False, "error": f"{text!r}: {e}"}
        return {"ok": True}

    def send_garbage(self, n: int) -> None:
        data = bytes(self.rng.randrange(256) for _ in range(n))
        self.garbage_bytes += n
        for link in self.links:
            link.send(data)

    def poll_control(self, now: float) -> None:
        while True:
            try:
                data, addr = self.control.recvfrom(4096)
            except (BlockingIOError, InterruptedError, OSError):
                return
            reply = self.command(data.decode(errors="replace").strip(), now)
            try:
                self.control.sendto(json.dumps(reply).encode(), addr)
            except OSError:
                pass

    # --- the loop -----------------------------------------------------------------------

    def poll_link(self, link: PtyLink | UdpLink, now: float) -> None:
        for data in link.read():
            msgs = link.receiver.feed(data)
            if msgs and isinstance(link, UdpLink):
                link.accepted()
            for r in msgs:
                self.device.handle(r.seq, r.msg, now)

    def emit(self, now: float) -> None:
        step = self.device.step(now)
        fate = self.device.frame_fate(now)
        _, frame = self.sender.frame(step.state)
        self.sent[fate] += 1
        if fate == "corrupt":
            b = bytearray(frame)
            bit = self.rng.randrange(8 * (len(b) - HEADER_SIZE - 2))
            b[HEADER_SIZE + bit // 8] ^= 1 << (bit % 8)
            frame = bytes(b)
        if fate in ("send", "corrupt"):
            for link in self.links:
                link.send(frame)
        if self.record:
            p, st = step.plant, step.state
            self.record.write(
                f"{now:.6f},{st.time_us},{p.x:.7f},{p.x_dot:.6f},{p.theta:.7f},"
                f"{p.theta_dot:.6f},{step.force:.6g},{step.command:.6g},"
                f"{step.command_rx_time:.6f},{int(self.device.armed)},{st.status}\n"
            )

    def run(self) -> int:
        sel = selectors.SelectSelector()  # select() sleeps to the µs; epoll rounds to ms
        for link in self.links:
            sel.register(link.fileno(), selectors.EVENT_READ, link)
        sel.register(self.control.fileno(), selectors.EVENT_READ, None)
        period = self.device.config.period
        t0 = time.monotonic()
        next_tick = t0 + period
        last_flush = t0
        while self.running:
            now = time.monotonic()
            if self.duration and now - t0 >= self.duration:
                break
            for key, _ in sel.select(max(0.0, next_tick - now)):
                now = time.monotonic()
                if key.data is None:
                    self.poll_control(now)
                else:
                    self.poll_link(key.data, now)
            now = time.monotonic()
            n = 0
            while now >= next_tick and n < MAX_CATCH_UP:
                self.emit(now)
                next_tick += period
                n += 1
            if now - next_tick > MAX_CATCH_UP * period:
                self.overruns += 1
                next_tick = now + period
            if self.record and now - last_flush > 0.05:
                self.record.flush()
                last_flush = now
        return 0

    def close(self) -> None:
        if self.record:
            self.record.close()
        for link in self.links:
            link.close()
        self.control.close()


def main(argv: list[str] | None = None) -> int:
    a = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        bed = FakeTestbed(a)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    def _stop(signum, frame):
        bed.running = False

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    granted, scheduling = request_fifo(a.realtime_priority)
    if a.realtime_priority and not granted:
        print(f"warning: {scheduling}", file=sys.stderr)
    info = bed.info()
    info["scheduling"] = scheduling
    line = json.dumps(info)
    if a.info_file:
        tmp = a.info_file.with_suffix(".tmp")
        tmp.write_text(line + "\n")
        tmp.replace(a.info_file)
    print(line, flush=True)
    try:
        return bed.run()
    finally:
        bed.close()


if __name__ == "__main__":
    sys.exit(main())
