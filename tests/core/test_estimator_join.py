"""An estimator that starts (or is respawned) with a sheet already under the sensors cannot
know which printed line it sees: the first edge it gets is not line 0. Both methods must then
report the sheet present at JOINED_QUALITY (no measurement: below every controller's
min_quality) until the sheet has gone, and read the next sheet, whose blank margin they see
pass, at full quality. Found when a respawned estimator drove the controller 19 % off target.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mts_core.estimation.counting import CountingEstimator
from mts_core.estimation.estimator import JOINED_QUALITY, Estimator, EstimatorConfig
from mts_core.estimation.lut import load_lut
from mts_core.simulation import edges as sy

LUT = Path(__file__).resolve().parents[2] / "mts_bringup" / "config" / "line_lut.csv"
V = 0.06  # m/s
SAMPLE = 0.001  # s, the rate the estimate is read at (a DAQ / the node's timer)


@pytest.fixture(scope="module")
def table():
    return load_lut(LUT)


def two_sheets(table, gap: float = 1.0):
    """Two sheets at V, the second ``gap`` s after the first has gone (u0 -1 mm at t0)."""
    first = sy.edges(table, sy.constant_speed(V, 5.2), jitter=2e-6)
    t2 = float(first.t[-1]) + gap
    m2 = sy.Motion(u0=-1e-3, v0=V, segments=((5.2, 0.0),), t0=t2)
    return first, sy.edges(table, m2, jitter=2e-6, seed=1), t2


def read(est, stream, t_start: float, t_end: float):
    """The estimate at every SAMPLE from t_start, edges before t_start never given."""
    keep = stream.t >= t_start
    ts, ss, rs = stream.t[keep], stream.sensor[keep], stream.rising[keep]
    out, i = [], 0
    for t in np.arange(t_start, t_end, SAMPLE):
        while i < ts.size and ts[i] <= t:
            est.on_edge(float(ts[i]), int(ss[i]), bool(rs[i]))
            i += 1
        e = est.predict(float(t))
        out.append((t, e.sheet_present, e.quality, e.velocity))
    return np.array(out)


@pytest.mark.parametrize("method", ["kalman", "counting"])
@pytest.mark.parametrize("join_at", [0.7, 2.35, 4.0])
def test_a_sheet_joined_part_way_is_no_measurement_and_the_next_sheet_is(table, method, join_at) -> None:
    first, second, t2 = two_sheets(table)
    stream = first.concat(second)
    config = EstimatorConfig(table=table)
    est = Estimator(config) if method == "kalman" else CountingEstimator(config)
    rows = read(est, stream, join_at, float(stream.t[-1]) + 0.5)
    on_first = rows[(rows[:, 0] < t2) & (rows[:, 1] > 0)]
    on_second = rows[(rows[:, 0] >= t2 + 1.0) & (rows[:, 1] > 0)]
    assert len(on_first) > 100 and len(on_second) > 1000
    # the joined sheet: present, never a measurement
    assert on_first[:, 2].max() <= JOINED_QUALITY
    assert est.joined_sheets == 1
    # the next sheet, seen from its margin: full quality, on speed
    assert np.median(on_second[:, 2]) == 1.0
    assert np.abs(on_second[on_second[:, 2] >= 0.6][:, 3] - V).max() < 0.01 * V


@pytest.mark.parametrize("method", ["kalman", "counting"])
def test_listening_before_the_sheet_arrives_reads_it_from_line_0(table, method) -> None:
    """The normal start: the estimator is asked for the state before the first edge (the
    blank margin, 10 mm at 60 mm/s: 0.17 s of silence)."""
    first, _, _ = two_sheets(table)
    config = EstimatorConfig(table=table)
    est = Estimator(config) if method == "kalman" else CountingEstimator(config)
    rows = read(est, first, 0.0, float(first.t[-1]))
    assert est.joined_sheets == 0
    assert np.median(rows[rows[:, 1] > 0][:, 2]) == 1.0


def test_no_history_at_all_is_a_join(table) -> None:
    """The first thing the estimator is given is an edge (the first sample after a respawn
    carries edges): nothing says the sheet starts there."""
    first, _, _ = two_sheets(table)
    est = Estimator(EstimatorConfig(table=table))
    for t, s, r in zip(first.t, first.sensor, first.rising, strict=True):
        est.on_edge(float(t), int(s), bool(r))
    assert est.joined_sheets == 1 and est.predict(float(first.t[-1])).quality <= JOINED_QUALITY


def test_start_quiet_lines_is_checked() -> None:
    with pytest.raises(ValueError, match="start_quiet_lines"):
        EstimatorConfig(table=load_lut(LUT), start_quiet_lines=-1.0)


@pytest.mark.parametrize("method", ["kalman", "counting"])
def test_a_sheet_that_stops_part_way_and_goes_on_after_the_lost_timeout_is_joined(table, method) -> None:
    """The motor stops with the sheet in the nip (watchdog, e-stop) for longer than the lost
    timeout and then feeds on: the edges resume mid-pattern, after a long silence that looks
    like a new sheet's margin. They are the same sheet: no measurement until it has gone."""
    stop = sy.Motion(-1e-3, V, ((1.5, 0.0), (0.06, -1.0), (3.0, 0.0), (0.06, 1.0), (4.0, 0.0)))
    stream = sy.edges(table, stop, jitter=2e-6)
    config = EstimatorConfig(table=table)
    est = Estimator(config) if method == "kalman" else CountingEstimator(config)
    rows = read(est, stream, 0.0, float(stream.t[-1]))
    before = rows[(rows[:, 0] > 0.5) & (rows[:, 0] < 1.5)]
    after = rows[(rows[:, 0] > 5.0) & (rows[:, 1] > 0)]
    assert np.median(before[:, 2]) == 1.0  # read from line 0
    assert len(after) > 1000 and after[:, 2].max() <= JOINED_QUALITY
    assert est.joined_sheets == 1
