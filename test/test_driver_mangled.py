"""The driver behind a mangling UDP link (:mod:`crane_control.tools.mangler`, seeded: drops,
duplicates, bit flips, truncation, replay and injection, both ways): a noisy link still
brings APD-SMC to the target, a bad one latches a fault and the trolley stops, and at no
rate does the board receive a non-finite command or one above ``max_force`` (counted by the
emulator). The sweep over rates is ``scripts/measure_link_mangling`` (docs/safety.md)."""

from __future__ import annotations

import math

import pytest
from test_driver_node import AUTOSTART, TEST_TIMEOUTS, Harness, Testbed, wait_for

from crane_control.driver_config import DriverConfig
from crane_control.tools.mangler import UdpMangler

MAX_FORCE = DriverConfig().max_force


def _rig(tmp_path, start_node, ros_context, rate: float, burst: int, *driver: str):
    # The board's emulator above the driver's priority, as in the joiners' test: a board is
    # hardware of its own, and starved (the other worker's busy process) its confirmation of
    # ARM came later than the driver's ARM_CONFIRM_TIMEOUT (250 ms)
    tb = Testbed(tmp_path, ("--realtime-priority", "60"), False)
    m = UdpMangler(tb.info["udp_port"], rate, seed=1, burst=burst).start()
    link = ("-p", "transport:=udp", "-p", f"udp_port:={m.port}")
    drv = start_node("crane_control", "driver", *link, *AUTOSTART, *driver)
    h = Harness(ros_context, listen=False)
    return tb, m, drv, h


def _board_got_only_safe_commands(tb) -> None:
    st = tb.status()
    assert st["commands"] > 500
    assert st["rejected_commands"] == 0  # non-finite commands received
    assert st["max_abs_command"] <= MAX_FORCE


def _it_mangled_at_about_the_rate(m: UdpMangler, rate: float) -> None:
    # How many datagrams pass depends on how long the run takes (2 400-3 500 each way, so
    # 47-70 mangled at 2 %): a fixed count near that failed once in CI (47 against > 50).
    # The check is the fraction, with bounds more than 4 sigma away from the rate.
    for d in ("to_board", "to_host"):
        n = m.mangled(d)
        total = n + m.counts[d]["forwarded"]
        assert total > 1000, (d, m.counts)
        assert 0.25 * rate * total <= n <= 2.5 * rate * total, (d, m.counts)


@pytest.mark.node
@pytest.mark.slow
@pytest.mark.timeout(180)
def test_two_percent_mangled_both_ways_still_brings_apdsmc_to_the_target(
    tmp_path, start_node, ros_context
):
    # The test's 0.5 s watchdogs (a loaded VM pauses), as the closed-loop test without the
    # mangler (test_driver_node.py), and the controller integrating gaps up to 0.2 s.
    tb, m, drv, h = _rig(tmp_path, start_node, ros_context, 0.02, 1, *TEST_TIMEOUTS)
    try:
        ctl = start_node("crane_control", "apdsmc", "-p", "max_gap:=0.2")
        assert wait_for(lambda: h.lc.get_state() == "inactive", 30.0), drv.output()
        assert wait_for(lambda: h.arm()[0], 30.0, 0.2), f"{drv.output()}\n{ctl.output()}"
        # accepted is "ARM sent"; the board arms once a copy of the frame gets through
        # (the driver resends it until confirmed): only then is a disarm a failure
        assert wait_for(lambda: tb.status()["armed"], 5.0), f"{m.counts}\n{drv.output()}"

        def arrived() -> bool:
            st = tb.status()
            return not st["armed"] or (abs(st["x"] - 0.6) <= 0.02 and abs(st["theta"]) < 0.017)

        wait_for(arrived, 90.0, 0.1)
        st = tb.status()
        why = f"{m.counts}\n{drv.output()}\n{ctl.output()}"
        assert st["armed"], why
        assert st["x"] == pytest.approx(0.6, abs=0.02), why
        assert abs(st["theta"]) < math.radians(1.0)
        _it_mangled_at_about_the_rate(m, 0.02)
        _board_got_only_safe_commands(tb)
    finally:
        h.close()
        m.stop()
        tb.stop()


@pytest.mark.node
@pytest.mark.timeout(120)
def test_a_link_losing_bursts_latches_a_fault_zero_force_and_the_trolley_stops(
    tmp_path, start_node, ros_context
):
    # Bursts of 100 datagrams (0.1 s at 1 kHz) at a few per second: longer than the default
    # device_timeout (50 ms), so the driver must latch and the board end at 0 N.
    tb, m, drv, h = _rig(tmp_path, start_node, ros_context, 0.003, 100)
    try:
        h.force = 6.0
        assert wait_for(lambda: h.lc.get_state() == "inactive", 30.0), drv.output()
        assert wait_for(lambda: h.arm()[0], 30.0, 0.2), drv.output()
        assert wait_for(lambda: "FAULT" in drv.output(), 60.0), f"{m.counts}\n{drv.output()}"
        assert wait_for(lambda: not tb.status()["armed"], 5.0)
        assert wait_for(lambda: tb.status()["applied_force"] == 0.0, 5.0)
        assert wait_for(lambda: abs(tb.status()["x_dot"]) < 0.005, 10.0)  # friction stops it
        h.force = 8.0  # latched: a controller commanding again moves nothing
        assert not wait_for(lambda: tb.status()["applied_force"] != 0.0, 1.0)
        _board_got_only_safe_commands(tb)
    finally:
        h.close()
        m.stop()
        tb.stop()


@pytest.mark.unit
def test_the_mangler_is_seeded_counts_every_datagram_and_forwards_the_rest():
    import socket

    def run(seed: int) -> tuple[list[bytes], dict]:
        board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        board.bind(("127.0.0.1", 0))
        m = UdpMangler(board.getsockname()[1], 0.3, seed=seed).start()
        host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        got = []
        try:
            for i in range(200):
                host.sendto(b"frame-%03d" % i, ("127.0.0.1", m.port))
            board.settimeout(1.0)
            try:
                while True:  # in order: one sender, one forwarding thread, loopback
                    got.append(board.recv(100))
            except TimeoutError:
                pass
        finally:
            m.stop()
            host.close()
            board.close()
        return got, m.counts["to_board"]

    a, ca = run(7)
    b, cb = run(7)
    assert ca == cb and sum(ca.values()) == 200  # every datagram: forwarded or one kind
    assert 30 < sum(v for k, v in ca.items() if k != "forwarded") < 90  # about 30 %
    assert sum(1 for d in a if d.startswith(b"frame-")) >= ca["forwarded"]
    assert a == b  # the same seed: the same fates
    with pytest.raises(ValueError, match="rate"):
        UdpMangler(1, 1.5)
