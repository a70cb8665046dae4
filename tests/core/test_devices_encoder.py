"""Encoder logic (mts_core.devices.encoder): wrap, angle, windowed M-method velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.devices.encoder import EncoderChannel, wrap_delta

CPR = 10_000
R = 0.010


def counts_at(v: float, t: float, c0: float = 0.0) -> int:
    """Register value (floor of the true count, mod 2^32) for surface speed v at time t."""
    return int(math.floor(c0 + v / R / (2 * math.pi) * CPR * t)) % 2**32


def test_wrap_delta_is_the_shortest_way_round():
    assert wrap_delta(5, 2**32 - 3) == 8
    assert wrap_delta(2**32 - 3, 5) == -8
    assert wrap_delta(100, 40) == 60
    assert wrap_delta(3, 65533, modulus=65536) == 6


def test_60_mm_per_s_steady_state_is_within_0_25_percent_every_sample():
    # about 19.1 counts per 2 ms sample: one sample alone would be +-5 %
    ch = EncoderChannel(CPR, R)
    errs = []
    for k in range(500):
        t = 0.002 * k
        s = ch.update(counts_at(0.06, t, c0=0.37), t)
        assert s is not None
        if t > 0.1:
            errs.append(s.surface_speed / 0.06 - 1.0)
    assert max(abs(e) for e in errs) < 1 / 400
    assert abs(np.mean(errs)) < 2e-4


@pytest.mark.parametrize("v", [0.03, 0.12, 0.15])
def test_paper_speeds_are_within_0_5_percent(v):
    ch = EncoderChannel(CPR, R)
    for k in range(300):
        s = ch.update(counts_at(v, 0.002 * k, 0.5), 0.002 * k)
    assert s is not None and s.surface_speed == pytest.approx(v, rel=0.005)


def test_window_is_the_shortest_holding_min_counts_and_capped():
    ch = EncoderChannel(CPR, R, min_counts=400, max_window=0.1)
    for k in range(200):
        s = ch.update(counts_at(0.06, 0.002 * k), 0.002 * k)
    # 9549.3 counts/s: 400 counts take 41.9 ms -> 21 samples of 2 ms = 42 ms (401 counts)
    assert s.window == pytest.approx(0.042, abs=1e-9)
    ch2 = EncoderChannel(CPR, R, min_counts=400, max_window=0.1)
    for k in range(200):
        s2 = ch2.update(counts_at(0.001, 0.002 * k), 0.002 * k)
    assert s2.window == pytest.approx(0.1, abs=0.0021)


def test_wrap_around_2_32_is_seamless_and_position_is_unwrapped():
    ch = EncoderChannel(CPR, R, min_counts=1)
    c0 = 2**32 - 100.0
    out = [ch.update(counts_at(0.06, 0.002 * k, c0), 0.002 * k) for k in range(20)]
    assert all(s is not None for s in out)
    pos = [s.position for s in out]
    assert all(b > a for a, b in zip(pos, pos[1:], strict=False))
    # total travel: 19 samples x 19.1 counts
    travel = (pos[-1] - pos[0]) / (2 * math.pi) * CPR
    assert travel == pytest.approx(0.06 / R / (2 * math.pi) * CPR * 0.038, abs=1.0)


def test_reverse_rotation_and_direction_sign():
    ch = EncoderChannel(CPR, R, direction=-1, min_counts=1)
    ch.update(1000, 0.0)
    s = ch.update(1000 - 19, 0.002)
    assert s.surface_speed == pytest.approx(19 / 0.002 / CPR * 2 * math.pi * R)


@pytest.mark.parametrize(
    "raw,t,why",
    [
        (-5, 0.004, "negative_count"),
        (2**32, 0.004, "count_out_of_range"),
        (10, 0.002, "time_backwards"),
        (10, 0.001, "time_backwards"),
        (10, math.nan, "bad_time"),
    ],
)
def test_invalid_samples_are_dropped_with_a_reason(raw, t, why):
    ch = EncoderChannel(CPR, R)
    ch.update(0, 0.0)
    ch.update(5, 0.002)
    assert ch.update(raw, t) is None
    assert ch.last_rejection == why
    assert ch.update(24, 0.004) is not None  # the stream continues


def test_standstill_reads_zero():
    ch = EncoderChannel(CPR, R)
    for k in range(100):
        s = ch.update(777, 0.002 * k)
    assert s.velocity == 0.0 and s.surface_speed == 0.0


class _ScanReference:
    """The M-method window as first written: a deque of (t, count), the window's start found
    by scanning back from the newest sample (the definition the channel's bisection must
    reproduce)."""

    def __init__(self, ch: EncoderChannel) -> None:
        from collections import deque

        self.ch = ch
        self.hist: deque[tuple[float, int]] = deque()

    def velocity(self, t: float, count: int) -> tuple[float, float]:
        hist, ch = self.hist, self.ch
        hist.append((t, count))
        while len(hist) > 2 and t - hist[1][0] >= ch.max_window:
            hist.popleft()
        if len(hist) < 2:
            return 0.0, 0.0
        t_k, n_k = hist[-1]
        j = len(hist) - 2
        while j > 0:
            t_j, n_j = hist[j]
            if abs(n_k - n_j) >= ch.min_counts or t_k - hist[j - 1][0] > ch.max_window:
                break
            j -= 1
        t_j, n_j = hist[j]
        return (n_k - n_j) * ch.rad_per_count / (t_k - t_j), t_k - t_j


@pytest.mark.parametrize("seed", range(6))
def test_the_window_is_the_scan_backs_bit_for_bit_through_stalls_reversals_and_gaps(seed: int) -> None:
    """The channel finds its window by bisection while the counts have not fallen (the
    usual case) and by the scan otherwise: the same window and speed as the scan, sample for
    sample, through ramps, stalls, reversals, dither, jumps, irregular sampling and gaps
    longer than the window, near the register's wrap."""
    rng = np.random.default_rng(seed)
    ch = EncoderChannel(
        CPR, R, min_counts=int(rng.choice([1, 7, 400])), max_window=float(rng.choice([0.01, 0.1]))
    )
    ref = _ScanReference(ch)
    t, count = 0.0, int(rng.integers(0, 2**32))
    unwrapped = count - 2**32 if count >= 2**31 else count
    for k in range(6000):
        phase = (k // 500) % 6
        step = {0: 19, 1: 0, 2: -15, 3: int(rng.integers(-2, 3)), 4: int(rng.integers(0, 60)), 5: 3}[phase]
        if k % 997 == 0:
            step += int(rng.integers(-3000, 3000))  # a jump
        t += float(rng.choice([0.002, 0.002, 0.0013, 0.0051])) + (0.25 if k % 1409 == 0 else 0.0)
        count = (count + step) % 2**32
        unwrapped += step
        got = ch.update(count, t)
        assert got is not None
        want_v, want_w = ref.velocity(t, unwrapped)
        assert (got.velocity, got.window) == (want_v, want_w), (seed, k, phase)
