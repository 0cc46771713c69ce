"""The emulated board's ends of its two transports, for ``fake_testbed``.

:class:`PtyLink` is a pseudo-terminal whose slave the driver opens as a serial port
(pyserial opens it like ``/dev/ttyUSB0``); :class:`UdpLink` is a UDP socket on 127.0.0.1
that answers the address of the last valid host frame, as the real board does. Each holds
the :class:`~crane_sim.testbed_link.Receiver` of its direction; neither blocks.
"""

from __future__ import annotations

import os
import socket
import tty
from pathlib import Path

from crane_sim.testbed_link import Receiver
from crane_sim.testbed_protocol import HOST_TO_DEVICE


class PtyLink:
    """The device end of a pseudo-terminal: the driver opens the slave as a serial port."""

    def __init__(self, link: Path | None) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a binary link
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        self.link = link
        if link is not None:
            if link.is_symlink() or link.exists():
                link.unlink()
            link.symlink_to(self.path)
        self.receiver = Receiver(HOST_TO_DEVICE, stream=True)
        self.tx_overflow = 0  # frames not written because nobody reads the pty

    def fileno(self) -> int:
        return self.master

    def read(self) -> list[bytes]:
        try:
            return [os.read(self.master, 4096)]
        except (BlockingIOError, OSError):
            return []

    def send(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except (BlockingIOError, OSError):
            self.tx_overflow += 1

    def close(self) -> None:
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()
        os.close(self.master)
        os.close(self._slave)


class UdpLink:
    """The device end of UDP: bound to 127.0.0.1, replying to the last valid host."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None
        self.receiver = Receiver(HOST_TO_DEVICE, stream=False)
        self._pending_peer: tuple[str, int] | None = None
        self.tx_errors = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> list[bytes]:
        out = []
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            self._pending_peer = addr
            out.append(data)
        return out

    def accepted(self) -> None:
        """The datagrams just read held a valid host frame: answer that address."""
        if self._pending_peer is not None:
            self.peer = self._pending_peer

    def send(self, data: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            self.tx_errors += 1

    def close(self) -> None:
        self.sock.close()
