"""How ``scripts/measure_driver_failsafe`` reads its figures: the machine-pause probe, the
driver log's watchdog trips, and the board record's tail. Pure functions, no processes."""

from __future__ import annotations

import math

import pytest

from crane_control.tools import failsafe


@pytest.fixture(scope="module")
def fs():
    return failsafe


def test_a_pause_counts_only_where_it_overlaps_the_window_beyond_the_probes_own_sleep(fs):
    pauses = [(10.000, 10.010), (10.050, 10.060), (11.0, 11.5)]
    # the first pause lies before the window; the second covers 10.051..10.060, of which
    # the window [10.055, 10.1] holds 5 ms; the third lies after it
    assert fs.paused_within(pauses, 10.055, 10.1) == pytest.approx(0.005)
    assert fs.paused_within(pauses, 10.02, 10.04) == 0.0
    assert fs.paused_within(pauses, 9.0, 12.0) == pytest.approx(0.009 + 0.009 + 0.499)


def test_the_pause_file_is_read_back_and_a_torn_last_line_is_ignored(fs, tmp_path):
    f = tmp_path / "pauses.txt"
    f.write_text("1.000000 1.004000\n2.500000 2.530000\n3.1")
    assert fs.read_pauses(f) == [(1.0, 1.004), (2.5, 2.53)]
    assert fs.read_pauses(tmp_path / "missing.txt") == []


LOG = """\
[INFO] [1797082012.617360852] [crane_driver]: arming: ARM sent
[ERROR] [1797082012.940777830] [crane_driver]: FAULT command_timeout: no force_command \
(20.4 ms; command_timeout 20 ms) (was armed); 0 N, DISARM
[ERROR] [1797082020.100000000] [crane_driver]: FAULT command_timeout: no force_command \
(31.0 ms; command_timeout 20 ms) (was armed); 0 N, DISARM
[WARN] [1797082030.020300000] [crane_driver.command_gap]: command gap: no force_command \
(20.3 ms; command_timeout 20 ms): 0 N, still armed; the command_timeout fault latches at 520 ms \
without one
[ERROR] [1797082030.520100000] [crane_driver]: FAULT command_timeout: no force_command \
(520.1 ms; command_timeout 20 ms + command_grace 500 ms) (was armed); 0 N, DISARM
"""


def test_watchdog_trips_are_read_with_their_wall_time_and_command_age(fs):
    # the moments the force went to 0 N: two latches without grace, one gap's start (its
    # latch after command_grace came later, with the force at 0 N already)
    assert fs.command_trips(LOG) == [
        (1797082012.940777830, 20.4),
        (1797082020.1, 31.0),
        (1797082030.0203, 20.3),
    ]


def test_a_kill_is_split_into_delivery_watchdog_and_board_time(fs):
    t_kill = 1797082012.9200
    ((a, b, c),) = fs.kill_parts([t_kill], [21.5], LOG)
    (missing,) = fs.kill_parts([1797082040.0], [21.0], LOG)
    ((ga, gb, gc),) = fs.kill_parts([1797082030.0], [21.0], LOG)
    assert (ga, gb, gc) == pytest.approx((0.0, 20.3, 0.7), abs=1e-3)  # from the gap, not the latch
    # the trip came 20.78 ms after the kill with a command age of 20.4 ms: the last command
    # reached the driver 0.38 ms after the kill; the board applied 0 N 0.72 ms after the trip
    assert (a, b, c) == pytest.approx((0.3778, 20.4, 0.7222), abs=1e-3)
    assert all(math.isnan(v) for v in missing)  # no trip near that kill: no parts invented


def test_an_unknown_fault_name_is_refused(fs):
    with pytest.raises(Exception, match="unknown fault"):
        fs.fault_list("kill,bogus")
    assert fs.fault_list("kill,nan") == "kill,nan"


def test_the_pauses_of_both_cpus_are_merged_into_one_timeline(fs):
    cpu0 = [(1.0, 1.010), (2.0, 2.004)]
    cpu1 = [(1.005, 1.020), (3.0, 3.030)]
    assert fs.merge_pauses([cpu0, cpu1]) == [(1.0, 1.020), (2.0, 2.004), (3.0, 3.030)]
    assert fs.merge_pauses([[], []]) == []
