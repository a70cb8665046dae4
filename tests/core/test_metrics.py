"""Step-response metrics against responses whose metrics are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.analysis.metrics import step_metrics


def test_constant_offset_gives_its_steady_error_and_iae() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    v = np.full_like(t, 0.057)  # 5 % slow, never corrected
    m = step_metrics(t, v, 0.06)
    assert m.steady_state_error_pct == pytest.approx(-5.0, abs=1e-9)
    assert math.isnan(m.rise_time_s) and math.isnan(m.settling_time_s)
    assert m.iae_m == pytest.approx(0.003 * 4.0, rel=1e-9)
    assert m.overshoot_pct == 0.0


def test_first_order_rise_time_is_tau_ln10() -> None:
    tau, r, v0 = 0.2, 0.06, 0.054
    t = np.linspace(0.0, 3.0, 30001)
    v = r - (r - v0) * np.exp(-t / tau)
    m = step_metrics(t, v, r)
    assert m.rise_time_s == pytest.approx(tau * math.log(10.0), abs=2e-4)
    assert m.overshoot_pct == pytest.approx(0.0, abs=1e-9)
    assert m.steady_state_error_pct == pytest.approx(0.0, abs=1e-3)  # exp(-9) residue
    # IAE of a first-order approach: (r - v0) * tau (1 - exp(-T/tau))
    assert m.iae_m == pytest.approx((r - v0) * tau * (1 - math.exp(-3.0 / tau)), rel=1e-5)
    # settling into 2 % of r: |r - v0| exp(-t/tau) = 0.02 r
    assert m.settling_time_s == pytest.approx(tau * math.log((r - v0) / (0.02 * r)), abs=2e-4)


def test_second_order_overshoot_matches_damping() -> None:
    zeta, wn, r, v0 = 0.3, 20.0, 0.06, 0.054
    t = np.linspace(0.0, 3.0, 60001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    v = v0 + (r - v0) * y
    m = step_metrics(t, v, r)
    expected = 100.0 * (r - v0) * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)) / r
    assert m.overshoot_pct == pytest.approx(expected, rel=1e-3)


def test_bad_input_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="target must be > 0"):
        step_metrics([0, 1], [0, 1], 0.0)
    with pytest.raises(ValueError, match="equal length"):
        step_metrics([0, 1, 2], [0, 1], 0.06)


def _two_clocks(n: int) -> tuple[np.ndarray, np.ndarray]:
    """s, ``n`` sample instants 2 ms apart as the core loop has them (float sums of the period)
    and as the graph's stamps give them (integer ns over 1e9)."""
    summed, t = [], 0.0
    for _ in range(n):
        t += 0.002
        summed.append(t)
    return np.array(summed), np.arange(1, n + 1) * 2_000_000 / 1e9


def test_the_steady_window_takes_the_same_samples_on_float_sums_and_on_nanoseconds() -> None:
    """The core loop's sample instants are float sums of the 2 ms period, the graph's integer
    nanoseconds over 1e9. A steady window's start computed from its ends can fall exactly on
    an instant; steady_start takes it less 1 ns, so both clocks select the same samples. The
    start as the ends give it (t0 + 0.6 (t1 - t0)) splits them at some windows: a verify at
    0.2 N / 150 mm/s, seed 0, was one sample apart (1.8e-4 % of steady RMS)."""
    from mts_core.analysis.metrics import steady_start

    n = 1200
    floats, stamps = _two_clocks(n)
    split_raw = split = 0
    for i0 in range(0, 200, 3):
        for i1 in range(900, 1100, 7):
            raw = [x >= x[i0] + 0.6 * (x[i1] - x[i0]) for x in (floats, stamps)]
            eps = [x >= steady_start(float(x[i0]), float(x[i1]), 0.4) for x in (floats, stamps)]
            split_raw += bool((raw[0] != raw[1]).any())
            split += bool((eps[0] != eps[1]).any())
    assert split_raw > 0  # the tie is there to be broken
    assert split == 0


def test_the_whole_sheet_window_takes_the_same_samples_on_float_sums_and_on_nanoseconds() -> None:
    """The whole sheet starts 0.5 s after the first sample the sheet is present: a sample
    instant plus 0.5 s is an instant, the same tie as the steady window's start (a float sum
    of periods plus 0.5 falls on either side of the float sum 250 periods on)."""
    from mts_core.analysis.report import WHOLE_SHEET_DELAY, whole_window

    n = 1200
    floats, stamps = _two_clocks(n)
    in_nip = np.ones(n, dtype=bool)
    split_raw = split = 0
    for i0 in range(0, 600):
        present = np.arange(n) >= i0
        raw = [x >= x[i0] + WHOLE_SHEET_DELAY for x in (floats, stamps)]
        windows = [whole_window(x, present, x, in_nip) for x in (floats, stamps)]
        starts = [
            int(np.searchsorted(x, w[0], side="left")) for x, w in zip((floats, stamps), windows, strict=True)
        ]
        split_raw += bool((raw[0] != raw[1]).any())
        split += starts[0] != starts[1]
    assert split_raw > 0  # the tie is there to be broken
    assert split == 0
