"""Closed loop through the core (plant + encoders + estimator + law) at 0.7 N, 60 mm/s."""

from __future__ import annotations

import numpy as np
import pytest
from mts_core.simulation.closed_loop import run_closed_loop

TARGET = 0.060


def _steady_mean(run) -> float:
    n = len(run.t)
    return float(np.mean(run.sheet_speed[int(0.6 * n) :]))  # last 40 % of the measured span


def test_fuzzy4_holds_the_sheet_within_half_a_percent_where_open_loop_is_off_by_the_slip() -> None:
    fz = run_closed_loop("fuzzy4", 0.7, TARGET, seconds=5.5, seed=0)
    ol = run_closed_loop("open_loop", 0.7, TARGET, seconds=5.5, seed=0)
    assert len(fz.t) > 2000  # the sheet was measured for more than 4 s
    assert abs(_steady_mean(fz) - TARGET) / TARGET < 0.005
    slip_error = (TARGET - _steady_mean(ol)) / TARGET
    assert slip_error > 0.01  # open loop runs slow by the slip (about 3 % here)
    # fuzzy4 commands the rollers faster than the target by about that slip
    assert np.mean(fz.command[-500:]) == pytest.approx(TARGET / (1 - slip_error), rel=0.005)
