"""The paper's velocity computation (counting method) on synthetic edge streams, against its
closed forms: resolution one edge over the window, the window's and the filter's lag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.estimation.counting import CountingConfig, CountingEstimator, make_estimator
from mts_core.estimation.estimator import Estimator, EstimatorConfig
from mts_core.estimation.lut import LineTable

PITCH, FIRST, THICK = 0.6e-3, 9e-3, 0.3e-3
TABLE = LineTable.uniform(460, PITCH, FIRST, THICK)
T = 0.002


def edges_for(x_of_t, t_end: float) -> list[tuple[float, int, bool]]:
    """Edges of both sensors for a sheet coordinate x(t) under the sensors, sampled finely."""
    feats = np.empty(2 * 460)
    feats[0::2] = TABLE.leading
    feats[1::2] = TABLE.trailing
    ts = np.arange(0.0, t_end, 1e-5)
    xs = x_of_t(ts)
    out = []
    for k, f in enumerate(feats):
        i = np.searchsorted(xs, f)
        if 0 < i < ts.size:
            t = ts[i - 1] + (f - xs[i - 1]) / (xs[i] - xs[i - 1]) * (ts[i] - ts[i - 1])
            for sensor in (0, 1):
                out.append((float(t), sensor, k % 2 == 0))
    return sorted(out)


def run(est: CountingEstimator, edges, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    ts, vs = [], []
    j = 0
    for k in range(1, round(t_end / T) + 1):
        t = k * T
        while j < len(edges) and edges[j][0] <= t:
            est.on_edge(*edges[j])
            j += 1
        e = est.predict(t)
        ts.append(t)
        vs.append(e.velocity if e.sheet_present else math.nan)
    return np.array(ts), np.array(vs)


def test_constant_speed_is_read_within_one_edge_over_the_window() -> None:
    v0, W = 0.06, 0.5
    edges = edges_for(lambda t: FIRST - 1e-4 + v0 * t, 3.0)
    est = CountingEstimator(EstimatorConfig(table=TABLE), CountingConfig(window=W, filter_time=0.05))
    t, v = run(est, edges, 3.0)
    steady = (t > 1.5) & np.isfinite(v)
    q = THICK / W  # m/s, one edge (0.3 mm) over the window
    assert np.max(np.abs(v[steady] - v0)) <= q
    assert abs(np.mean(v[steady]) - v0) < 0.1 * q  # unbiased


def test_a_speed_step_comes_through_after_the_window_and_the_filter() -> None:
    """Moving-window difference: a step at t_s becomes a ramp over [t_s, t_s + W]; the low-pass
    adds tau. Half-way at t_s + W/2 + tau (within a few samples), settled after W + 5 tau."""
    v1, v2, ts_, W, tau = 0.06, 0.066, 1.0, 0.5, 0.05

    def x(t: np.ndarray) -> np.ndarray:
        return FIRST - 1e-4 + np.where(t < ts_, v1 * t, v1 * ts_ + v2 * (t - ts_))

    edges = edges_for(x, 3.0)
    est = CountingEstimator(EstimatorConfig(table=TABLE), CountingConfig(window=W, filter_time=tau))
    t, v = run(est, edges, 3.0)
    half = t[np.argmax(np.nan_to_num(v) >= 0.5 * (v1 + v2))]
    assert half - ts_ == pytest.approx(W / 2 + tau, abs=0.04)
    late = t >= ts_ + W + 5 * tau
    assert np.max(np.abs(v[late] - v2)) <= THICK / W


def test_a_missed_switch_is_counted_by_its_polarity() -> None:
    v0 = 0.06
    edges = edges_for(lambda t: FIRST - 1e-4 + v0 * t, 2.0)
    del edges[301]  # one switch of one sensor lost
    est = CountingEstimator(EstimatorConfig(table=TABLE))
    t, v = run(est, edges, 2.0)
    steady = (t > 1.2) & np.isfinite(v)
    assert np.max(np.abs(v[steady] - v0)) <= THICK / 0.5


def test_the_sheet_is_gone_a_few_edge_intervals_after_its_last_line() -> None:
    v0 = 0.06
    edges = edges_for(lambda t: FIRST - 1e-4 + v0 * t, 6.0)
    est = CountingEstimator(EstimatorConfig(table=TABLE))
    t, v = run(est, edges, 6.0)
    t_last = edges[-1][0]
    present = np.isfinite(v)
    assert present[(t > 1.0) & (t < t_last)].all()
    assert not present[t > t_last + 0.05].any()


def test_make_estimator_picks_the_method_and_names_the_choices() -> None:
    cfg = EstimatorConfig(table=TABLE)
    assert isinstance(make_estimator(cfg, "kalman"), Estimator)
    assert isinstance(make_estimator(cfg, "counting"), CountingEstimator)
    with pytest.raises(ValueError, match="kalman, counting"):
        make_estimator(cfg, "median")
    with pytest.raises(ValueError, match="window"):
        CountingConfig(window=0.0)
