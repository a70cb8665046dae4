"""Missed, spurious and bouncing edges must not move the velocity estimate by more
than 1 % for more than one line period; invalid timestamps are dropped and counted."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.estimation import Estimator, EstimatorConfig, LineTable
from mts_core.lines import generate
from mts_core.simulation import edges as syn

V = 0.06
LINE_PERIOD = 0.6e-3 / V  # s
TRUE = LineTable.from_pattern(generate(0))
MOTION = syn.constant_speed(V, 4.9)
CLEAN = syn.edges(TRUE, MOTION, jitter=10e-6, seed=11)


def longest_excursion(stream: syn.EdgeStream) -> tuple[float, syn.Trace, Estimator]:
    """Longest time (s) the estimate (at edges and every 1 ms) stays more than 1 % off."""
    est = Estimator(EstimatorConfig(table=TRUE))
    tr = syn.run_estimator(est, stream, period=1e-3)
    m = tr.t > CLEAN.t[0] + 20 * LINE_PERIOD
    t, bad = tr.t[m], np.abs(tr.velocity[m] - V) / V > 0.01
    longest, start = 0.0, None
    for ti, b in zip(t, bad, strict=True):
        if b and start is None:
            start = ti
        elif not b and start is not None:
            longest, start = max(longest, ti - start), None
    if start is not None:
        longest = max(longest, t[-1] - start)
    return longest, tr, est


def final_index_is_right(tr: syn.Trace) -> bool:
    i = int(np.flatnonzero(tr.at_edge)[-1])
    true_line = int(np.searchsorted(TRUE.leading, MOTION.position(tr.t[i])[0] + 1e-9) - 1)
    return int(tr.line_index[i]) == true_line


def injection_points(n: int, seed: int) -> np.ndarray:
    """n edges well apart (>= 7 line periods), after the start-up."""
    rng = np.random.default_rng(seed)
    idx = np.arange(200, len(CLEAN) - 200, 30)
    return np.sort(rng.choice(idx, size=n, replace=False))


def test_clean_stream_never_leaves_1_percent() -> None:
    longest, _, est = longest_excursion(CLEAN)
    assert longest == 0.0
    assert est.counts == {}


@pytest.mark.parametrize("n_missing", [1, 2, 3])
def test_missed_edges(n_missing: int) -> None:
    # at 25 places, 1..3 consecutive edges of sensor 0 go missing
    s0 = np.flatnonzero(CLEAN.sensor == 0)
    starts = injection_points(25, seed=n_missing)
    starts = starts[np.isin(starts, s0)]
    drop = np.concatenate([s0[np.searchsorted(s0, k) + np.arange(n_missing)] for k in starts])
    stream = syn.drop_edges(CLEAN, drop)
    longest, tr, _ = longest_excursion(stream)
    print(f"{len(starts)} x {n_missing} missed edges: longest 1 % excursion {longest * 1e3:.1f} ms")
    assert longest <= LINE_PERIOD
    assert final_index_is_right(tr)  # the index advanced by what the speed implied


def test_spurious_specks_in_the_gaps() -> None:
    # 40 dark specks (30 um: a 0.5 ms pulse) at random places on sensor 0
    rng = np.random.default_rng(3)
    times = np.sort(rng.uniform(CLEAN.t[300], CLEAN.t[-300], 40))
    stream = syn.add_specks(CLEAN, times, width=30e-6 / V, sensor=0)
    longest, tr, est = longest_excursion(stream)
    print(f"40 specks: longest 1 % excursion {longest * 1e3:.1f} ms, rejected {est.counts}")
    assert longest <= LINE_PERIOD
    assert est.edges_rejected >= 40
    assert final_index_is_right(tr)


@pytest.mark.parametrize("n_pairs", [1, 3])
def test_bouncing_edges(n_pairs: int) -> None:
    # 40 edges chatter for 0.3 ms (n_pairs extra edge pairs) on either sensor
    which = injection_points(40, seed=4)
    stream = syn.add_bounce(CLEAN, which, chatter=0.3e-3, n_pairs=n_pairs)
    longest, tr, est = longest_excursion(stream)
    print(f"40 bounces x {n_pairs}: longest 1 % excursion {longest * 1e3:.1f} ms, rejected {est.counts}")
    assert longest <= LINE_PERIOD
    assert est.counts.get("bounce", 0) == 40 * 2 * n_pairs
    assert final_index_is_right(tr)


def test_nan_and_backwards_timestamps_are_dropped_and_counted() -> None:
    est = Estimator(EstimatorConfig(table=TRUE))
    for i in range(200):
        est.on_edge(float(CLEAN.t[i]), int(CLEAN.sensor[i]), bool(CLEAN.rising[i]))
    before = est.predict(float(CLEAN.t[199]))
    assert est.on_edge(math.nan, 0, True) is None
    assert est.on_edge(math.inf, 1, False) is None
    assert est.on_edge(float(CLEAN.t[100]), 0, True) is None  # older than the last one on sensor 0
    assert est.on_edge(float(CLEAN.t[199]), 2, True) is None  # no sensor 2
    assert est.counts == {"nan_stamp": 2, "backwards_stamp": 1, "bad_sensor": 1}
    after = est.predict(float(CLEAN.t[199]))
    assert after.velocity == before.velocity and after.position == before.position
    assert after.edges_rejected == 4


def test_a_false_pulse_after_a_missed_edge_gives_way_to_the_real_edge() -> None:
    """One sensor, its leading edge of a line missed, then a light flicker inside that line
    60 um before its trailing edge: the gate, widened by the missed edge, takes the flicker's
    falling edge as the trailing edge, and the real one came inside the bounce window and was
    rejected (48 ms beyond 1 %, 153 um off before the fix). The real edge, nearer the
    predicted crossing, now replaces it: beyond 1 % only until it arrives (about 1 ms)."""
    one = syn.edges(TRUE, MOTION, jitter=10e-6, seed=11, sensors=(0,))
    worst_t, worst_x = 0.0, 0.0
    for k in range(40, 400, 37):
        lead = np.flatnonzero((one.line == k) & one.leading)[0]
        t_trail = float(one.t[np.flatnonzero((one.line == k) & ~one.leading)[0]])
        keep = np.ones(len(one), dtype=bool)
        keep[lead] = False
        tf = t_trail - 60e-6 / V
        flicker = syn.EdgeStream(np.array([tf, tf + 20e-6 / V]), np.array([0, 0]), np.array([False, True]),
                                 np.array([-1, -1]), np.array([False, False]))  # fmt: skip
        stream = one.select(keep).concat(flicker)
        longest, tr, est = longest_excursion(stream)
        after = (tr.t > t_trail + 2 * LINE_PERIOD) & (tr.t < t_trail + 0.2)
        x_err = np.abs(tr.position[after] - (MOTION.u0 + V * tr.t[after]))
        worst_t, worst_x = max(worst_t, longest), max(worst_x, float(x_err.max()))
        assert est.counts.get("replaced", 0) == 1, est.counts
    print(f"\nfalse pulse after a missed edge: longest beyond 1 % {worst_t * 1e3:.1f} ms, "
          f"position after the real edge within {worst_x * 1e6:.1f} um")  # fmt: skip
    assert worst_t <= LINE_PERIOD  # the documented bound: one line period
    assert worst_x < 30e-6
