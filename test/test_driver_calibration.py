"""What the driver measures: the velocity filter and the board clock on the host's.
Pure: no ROS (the calibration through the core: test_driver_core.py)."""

import itertools
import math
import random

import pytest

from crane_control.driver_calibration import DeviceClock, FilteredDerivative

T0_NS = 1_700_000_000 * 10**9  # host clock: an epoch-sized stamp, as in real runs


def test_filtered_derivative_recovers_a_ramp_slope_exactly():
    f = FilteredDerivative(20.0)
    for k in range(400):
        v = f.update(0.3 * k * 1e-3 - 0.1, k * 1e-3)
    assert v == pytest.approx(0.3, rel=1e-9)


def test_filtered_derivative_is_about_3_db_down_at_its_cutoff():
    fc = 20.0
    f = FilteredDerivative(fc)
    w = 2 * math.pi * fc
    peak = 0.0
    for k in range(2000):
        t = k * 1e-3
        v = f.update(math.sin(w * t), t)
        if t > 1.0:
            peak = max(peak, abs(v))
    assert peak / w == pytest.approx(1 / math.sqrt(2), abs=0.04)


def test_filtered_derivative_ignores_a_repeated_timestamp():
    f = FilteredDerivative(20.0)
    f.update(0.0, 0.0)
    v = f.update(1.0, 0.001)
    assert f.update(5.0, 0.001) == v


def test_board_clock_unwraps_the_u32_and_stamps_keep_its_spacing():
    c = DeviceClock()
    rng = random.Random(5)
    start_us = 2**32 - 5_000  # wraps after 5 frames
    stamps, board, raw = [], [], []
    for k in range(400):
        true_ns = T0_NS + k * 1_000_000
        latency = 900_000 if k == 0 else rng.randrange(60_000, 600_000)
        b, s, restarted = c.update((start_us + k * 1000) % 2**32, true_ns + latency)
        assert not restarted
        stamps.append(s - true_ns)
        board.append(b)
        raw.append(s)
    spacing = [s2 - s1 for s1, s2 in itertools.pairwise(raw[200:])]
    # 1 ms, plus at most the 200 ppm creep, except where a new minimum latency pulls back.
    regular = [d for d in spacing if 1_000_000 <= d <= 1_000_200]
    assert len(regular) >= 0.9 * len(spacing)
    assert board[-1] == pytest.approx(0.399, abs=1e-12)
    assert all(b2 > b1 for b1, b2 in itertools.pairwise(board))
    # After a few hundred frames the stamp sits at the minimum latency, not the jitter.
    assert 60_000 <= stamps[-1] < 80_000


def test_stamps_strictly_increase_even_when_the_offset_drops():
    c = DeviceClock()
    _, s1, _ = c.update(0, T0_NS + 5_000_000)  # a very late first frame
    _, s2, _ = c.update(1000, T0_NS + 1_000_100)  # then an early one
    assert s2 > s1
