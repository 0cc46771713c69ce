"""A UDP man-in-the-middle between the driver and the board that mangles datagrams both ways.

The driver is pointed at :attr:`UdpMangler.port` (its ``udp_port``); every datagram it sends
goes on to the board's port, every answer back to the driver. With probability ``rate`` a
datagram is mangled, each way alike, by one of :data:`KINDS` (drawn evenly):

- ``drop``: not forwarded;
- ``duplicate``: forwarded twice;
- ``flip``: 1-3 random bits flipped;
- ``truncate``: cut at a random length (0 included);
- ``replay``: forwarded, then an older datagram of the same direction (up to
  :data:`HISTORY` back) sent again;
- ``inject``: forwarded, then random bytes (1-40) sent beside it.

With ``burst`` > 1 a mangling event lasts that many datagrams of its direction (one kind,
drawn once): a burst of drops is an outage of the link. Seeded (``seed``): the same rate,
burst and seed draw the same fates in the same order. Counted per direction and kind (each
datagram) in :attr:`UdpMangler.counts`. ``rate`` may change while it runs. No
rclpy: a plain thread around two sockets on 127.0.0.1 (``docs/safety.md``, "A noisy link").
"""

from __future__ import annotations

import random
import select
import socket
import threading
from collections import deque

KINDS = ("drop", "duplicate", "flip", "truncate", "replay", "inject")
HISTORY = 200
"""Datagrams kept per direction for ``replay`` (at 1 kHz: the last 0.2 s)."""

TO_BOARD, TO_HOST = "to_board", "to_host"


class UdpMangler:
    """Forward between the host (the first address that sends to :attr:`port`) and the
    board at ``127.0.0.1:board_port``, mangling a fraction ``rate`` of the datagrams."""

    def __init__(self, board_port: int, rate: float, seed: int = 1, burst: int = 1) -> None:
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"rate must be within [0, 1], got {rate!r}")
        if burst < 1:
            raise ValueError(f"burst must be >= 1, got {burst!r}")
        self.rate = rate
        self.burst = burst
        self._left = {TO_BOARD: (0, ""), TO_HOST: (0, "")}  # datagrams left of a burst
        self._rng = random.Random(seed)
        self._host_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._host_side.bind(("127.0.0.1", 0))
        self._board_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._board_side.bind(("127.0.0.1", 0))
        self._board = ("127.0.0.1", board_port)
        self._host: tuple[str, int] | None = None
        self.port = self._host_side.getsockname()[1]
        self.counts = {d: dict.fromkeys(("forwarded", *KINDS), 0) for d in (TO_BOARD, TO_HOST)}
        self._history = {TO_BOARD: deque(maxlen=HISTORY), TO_HOST: deque(maxlen=HISTORY)}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp_mangler", daemon=True)

    def start(self) -> UdpMangler:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._host_side.close()
        self._board_side.close()

    def mangled(self, direction: str | None = None) -> int:
        """Datagrams mangled so far (one direction, or both)."""
        dirs = (direction,) if direction else (TO_BOARD, TO_HOST)
        return sum(self.counts[d][k] for d in dirs for k in KINDS)

    def _run(self) -> None:
        socks = [self._host_side, self._board_side]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.05)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self._host_side:
                    self._host = addr
                    self._pass(TO_BOARD, data, self._board_side, self._board)
                elif self._host is not None:
                    self._pass(TO_HOST, data, self._host_side, self._host)

    def _pass(self, direction: str, data: bytes, out: socket.socket, to) -> None:
        rng, counts = self._rng, self.counts[direction]
        history = self._history[direction]
        sends = [data]
        left, kind = self._left[direction]
        if not left and rng.random() < self.rate:
            left, kind = self.burst, rng.choice(KINDS)
        if left:
            self._left[direction] = (left - 1, kind)
            counts[kind] += 1
            if kind == "drop":
                sends = []
            elif kind == "duplicate":
                sends = [data, data]
            elif kind == "flip":
                b = bytearray(data)
                for _ in range(rng.randint(1, 3)):
                    if b:
                        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                sends = [bytes(b)]
            elif kind == "truncate":
                sends = [data[: rng.randrange(len(data))]] if data else []
            elif kind == "replay" and history:
                sends = [data, history[rng.randrange(len(history))]]
            elif kind == "inject":
                sends = [data, rng.randbytes(rng.randint(1, 40))]
        else:
            counts["forwarded"] += 1
        history.append(data)
        for d in sends:
            try:
                out.sendto(d, to)
            except OSError:
                pass
