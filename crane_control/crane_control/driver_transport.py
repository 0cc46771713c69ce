"""The byte links between the driver and the board: UDP datagrams or a serial stream.

Both are non-blocking and waited on with ``select()`` for the time ``read`` is given, so
the device thread (:mod:`crane_control.driver_link`) wakes at its watchdog deadlines. A
link that cannot be opened is a :class:`~crane_msgs_py.runtime.executor.StartupError`
with the reason (exit status 2, one line).
"""

from __future__ import annotations

import ipaddress
import select
import socket
from collections.abc import Mapping

from crane_control.driver_link import Transport
from crane_msgs_py.runtime.executor import StartupError


class UdpTransport:
    """One frame per datagram, to and from the board's address only (connected socket).

    Binds to 127.0.0.1 when the board's address is a loopback one (the emulator), else to
    every interface, on ``local_port`` (0: any free port; the board answers the source).
    """

    stream = False

    def __init__(self, host: str, port: int, local_port: int) -> None:
        try:
            addr = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
        except OSError as e:
            raise StartupError(f"udp_host '{host}' does not resolve: {e}") from e
        loopback = ipaddress.ip_address(addr[0]).is_loopback
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # A deep receive queue rides out a stall of this process (1 s of frames).
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.sock.bind(("127.0.0.1" if loopback else "0.0.0.0", local_port))
            self.sock.connect(addr)
        except OSError as e:
            self.sock.close()
            raise StartupError(
                f"cannot use UDP {addr[0]}:{port} from local port {local_port}: {e}"
            ) from e
        # Non-blocking, waited on with select(): a socket timeout would also apply to
        # each datagram of the drain loop below and stall it.
        self.sock.setblocking(False)
        self.describe = f"udp {addr[0]}:{port} (local port {self.sock.getsockname()[1]})"

    def read(self, timeout: float) -> list[bytes]:
        if not select.select([self.sock], [], [], timeout)[0]:
            return []
        out = []
        for _ in range(256):  # drain what queued up, without waiting
            try:
                out.append(self.sock.recv(2048))
            except (BlockingIOError, ConnectionRefusedError):  # refused: no board (yet)
                break
        return out

    def write(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # no board listening (yet), or a full queue: the watchdogs handle both

    def close(self) -> None:
        self.sock.close()


class SerialTransport:
    """A byte stream through pyserial (a USB-serial adapter, or a pty from the emulator)."""

    stream = True

    def __init__(self, port: str, baud_rate: int) -> None:
        import serial  # pyserial; imported here so a UDP-only install need not have it

        try:
            # Non-blocking, waited on with select() for the time read() is given.
            self.ser = serial.Serial(
                port, baud_rate, timeout=0, write_timeout=0.01, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as e:
            raise StartupError(
                f"cannot open serial port '{port}' at {baud_rate} baud: {e} (is the board "
                "plugged in, and is your user in the 'dialout' group?)"
            ) from e
        self.ser.reset_input_buffer()  # drop whatever queued before we listened
        self.describe = f"serial {port} @ {baud_rate} baud"

    def read(self, timeout: float) -> list[bytes]:
        if not select.select([self.ser.fileno()], [], [], timeout)[0]:
            return []
        data = self.ser.read(self.ser.in_waiting or 1)
        return [data] if data else []

    def write(self, data: bytes) -> None:
        self.ser.write(data)

    def close(self) -> None:
        self.ser.close()


def open_transport(values: Mapping[str, object]) -> Transport:
    """The link the ``transport`` parameter names, opened with the connection parameters
    of :data:`crane_control.driver_config.CONNECTION`."""
    if values["transport"] == "udp":
        return UdpTransport(
            str(values["udp_host"]), int(values["udp_port"]), int(values["udp_local_port"])
        )
    return SerialTransport(str(values["serial_port"]), int(values["baud_rate"]))
