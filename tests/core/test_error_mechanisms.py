"""What a sheet-speed error is made of (mts_core.analysis.metrics.error_mechanisms), the
attribution behind `mts envelope`'s "why": each share on a signal made of that mechanism alone,
and on the closed loop, the once-per-turn share present with the rollers' run-out and gone
without it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.analysis.metrics import error_mechanisms
from mts_core.experiment import Experiment, run_experiment

T = np.arange(0.0, 4.0, 0.002)
R = 0.06
ANGLE = R / 0.010 * T  # rad, a shaft turning with the sheet
STEADY = T >= 2.4
WHOLE = T >= 0.5


def mech(v: np.ndarray) -> dict[str, float]:
    return error_mechanisms(T, v, R, ANGLE, STEADY, WHOLE).as_dict("x")


def test_each_share_finds_its_own_mechanism() -> None:
    rng = np.random.default_rng(0)
    noise = 1e-5 * rng.standard_normal(T.size)
    turn = mech(R * (1 + 0.004 * np.cos(ANGLE + 0.7)) + noise)
    assert turn["x_turn_share"] > 0.95 and turn["x_mean_share"] < 0.05 and turn["x_stall_fraction"] == 0.0
    bias = mech(R * 1.004 + noise)
    assert bias["x_mean_share"] > 0.95 and bias["x_turn_share"] < 0.05
    broadband = mech(R * (1 + 0.004 * rng.standard_normal(T.size)))
    assert broadband["x_turn_share"] < 0.05 and broadband["x_mean_share"] < 0.05
    start = mech(R * (1 + 0.05 * np.exp(-(T - 0.5) / 0.1) * (T >= 0.5)) + noise)
    assert start["x_start_share"] > 0.95
    stalled = R * (1 + 0.001 * np.sin(T))
    stalled[(T > 1.0) & (T < 1.4)] = 0.0  # the sheet stuck in the nip for 0.4 s of 3.5
    got = mech(stalled)
    assert got["x_stall_fraction"] == pytest.approx(0.4 / 3.5, abs=0.01)


def test_the_nip_forces_extremes_are_the_whole_sheets() -> None:
    """The nip force's low and high over the whole-sheet window, not before it; NaN when no
    force is given (a recording without the truth's), a force of another length refused."""
    force = 0.1 + 0.07 * np.cos(ANGLE)
    force[T < 0.5] = 5.0  # before the whole-sheet window: not counted
    got = error_mechanisms(T, np.full(T.size, R), R, ANGLE, STEADY, WHOLE, force)
    assert got.nip_force_min_n == pytest.approx(0.03, abs=1e-4) and got.nip_force_max_n == pytest.approx(
        0.17, abs=1e-4
    )
    none = error_mechanisms(T, np.full(T.size, R), R, ANGLE, STEADY, WHOLE)
    assert math.isnan(none.nip_force_min_n) and math.isnan(none.nip_force_max_n)
    with pytest.raises(ValueError, match="nip force"):
        error_mechanisms(T, np.full(T.size, R), R, ANGLE, STEADY, WHOLE, force[:10])


def test_light_force_stick_slip_is_the_adjusters_spring_swinging_the_nip_force() -> None:
    """At 0.1 N / 60 mm/s (fuzzy4, fused) the shipped spring (1000 N/m) swings the nip force with
    the rollers' run-out to a low of about 0.03 N, where the grip mu N (0.013 N) is below the
    sheet's drag (0.034 N): the sheet stalls (11 % of its time when this test was written). A
    force-set nip (the spring's stiffness 0) holds the force at 0.1 N and the same law holds the
    sheet (0.16 / 0.25 % with its own slip map; 0.26 / 1.99 % with the shipped one, made on the
    spring, 0.30 / 2.00 % with force_by_angle): the stick-slip is the spring's, not the sensing's or the law's
    (benchmarks/adjuster_assumption.py)."""

    def run(stiffness: float) -> dict[str, float]:
        return run_experiment(
            Experiment(controller="fuzzy4", profile="testbed", estimator="fused", normal_force=0.1, target=0.06,
                       seed=0, plant=(("testbed.adjuster_stiffness", stiffness),))
        )  # fmt: skip

    spring, rigid = run(1000.0), run(0.0)
    # the stall's share is the law's to move a little, the stall is not: 11 % when this was
    # written, 5.0 % with the slip map read at the load cells' force, 4.5 % with that force read
    # where the command acts (force_by_angle); on the force-set nip 0 either way
    assert spring["true_stall_fraction"] > 0.02 and spring["true_nip_force_min_n"] < 0.05, spring
    # (the whole sheet 24 % when this was written, 19 % since the slip map follows the load
    # cells' force: what the law does changes nothing of the stall)
    assert spring["true_nip_force_max_n"] > 0.15 and spring["true_whole_rms_pct"] > 10.0, spring
    assert rigid["true_stall_fraction"] == 0.0, rigid
    assert rigid["true_nip_force_min_n"] == pytest.approx(0.1) == rigid["true_nip_force_max_n"], rigid
    assert rigid["true_whole_rms_pct"] < 3.0, rigid  # against more than 10 % on the spring


def test_a_window_too_short_gives_nan_and_bad_shapes_are_refused() -> None:
    few = np.zeros(T.size, dtype=bool)
    few[:2] = True
    got = error_mechanisms(T, np.full(T.size, R), R, ANGLE, few, few)
    assert all(math.isnan(v) for v in (got.stall_fraction, got.start_share, got.turn_share, got.mean_share))
    with pytest.raises(ValueError, match="equal length"):
        error_mechanisms(T, np.full(3, R), R, ANGLE, STEADY, WHOLE)


def _turn_share(runout_mm: float) -> float:
    m = run_experiment(
        Experiment(
            controller="fuzzy4", profile="testbed", estimator="fused", normal_force=0.7, target=0.06, seed=0,
            plant=(("testbed.runout_driven", runout_mm * 1e-3), ("testbed.runout_driving", runout_mm * 1e-3)),
            controller_params=(("runout_feedforward", False),),
        )
    )  # fmt: skip
    return float(m["true_turn_share"])


def test_the_loops_once_per_turn_share_is_the_rollers_run_out() -> None:
    """At 0.7 N / 60 mm/s (a point that meets) fuzzy4's residual, the run-out feed-forward off,
    is nearly all once per turn with the test-bed's run-out (0.98 when this test was written),
    and is not without it (0.42: what the fused estimate's harmonics learn from the edges' noise
    turns with the shafts too): the share names the mechanism, not the window. (With the
    feed-forward on, it cancels the run-out down to 0.06 %, the level of the residual without
    any, 0.05 %, and the share of so small a residual names nothing.)"""
    assert _turn_share(0.038) > 0.8
    assert _turn_share(0.0) < 0.5


def test_a_result_row_keeps_its_labels_and_the_measurement_beside_them() -> None:
    from mts_core.experiment import labelled

    row = labelled({"normal_force_n": 0.7, "seed": 2}, {"normal_force_n": 0.6905, "true_steady_rms_pct": 0.2})
    assert row == {
        "normal_force_n": 0.7,
        "normal_force_n_measured": 0.6905,
        "seed": 2,
        "true_steady_rms_pct": 0.2,
    }
    assert labelled({"target_speed_mps": 0.06}, {"target_speed_mps": 0.06}) == {"target_speed_mps": 0.06}
