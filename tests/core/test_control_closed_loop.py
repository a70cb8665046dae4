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


def test_the_law_reading_the_truth_attributes_fig_11_to_the_counted_lines() -> None:
    """sheet_source="truth" (benchmarks/estimate_or_control.py): the law reads the plant's
    true sheet state where it read the estimate, the estimator still gating it. fuzzy2 on the
    test-bed's counted lines is the limit cycle of Fig. 11 (about 11 % RMS); on the truth the
    same law, rule base and plant hold the sheet, so the counting window is what fails."""
    from mts_core.experiment import metrics_of

    runs = {
        src: run_closed_loop(
            "fuzzy2",
            0.7,
            TARGET,
            seconds=5.5,
            seed=0,
            profile="testbed",
            estimator="counting",
            sheet_source=src,
        )
        for src in ("estimate", "truth")
    }
    m = {src: metrics_of(run) for src, run in runs.items()}
    assert m["estimate"]["true_steady_rms_pct"] > 5.0
    assert m["truth"]["true_steady_rms_pct"] < 0.5
    # the estimate the run keeps is still the estimator's (the counted window's quantised speed)
    est = np.asarray(runs["truth"].estimated_all)[np.asarray(runs["truth"].meas, dtype=bool)]
    tru = np.asarray(runs["truth"].truth_all)[np.asarray(runs["truth"].meas, dtype=bool)]
    assert np.max(np.abs(est - tru)) > 1e-3


def test_an_unknown_sheet_source_is_refused_naming_the_choices() -> None:
    with pytest.raises(ValueError, match=r"sheet_source 'oracle' must be one of estimate, truth"):
        run_closed_loop("fuzzy4", 0.7, TARGET, seconds=0.1, sheet_source="oracle")
