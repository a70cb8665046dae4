"""Velocity accuracy of the line-sensor estimator against an exact edge stream.

The plant's irregular pattern (lines.generate, sigma = 3 % of the pitch), 10 us timestamp
jitter (the plant's default), both sensors, constant 60 mm/s unless stated. Errors are RMS
over the estimator's output at every accepted edge, after the first 20 lines, in % of speed.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from mts_core.estimation import Estimator, EstimatorConfig, LineTable, load_lut
from mts_core.estimation.calibration import write_edges_csv
from mts_core.lines import generate
from mts_core.simulation import edges as syn

V = 0.06
JITTER = 10e-6
PATTERN = generate(0)
TRUE = LineTable.from_pattern(PATTERN)
SPAN = float(TRUE.leading[-1] - TRUE.leading[0])


def velocity_rms_pct(table: LineTable, stream: syn.EdgeStream, motion: syn.Motion, **cfg: float) -> float:
    tr = syn.run_estimator(Estimator(EstimatorConfig(table=table, **cfg)), stream)  # type: ignore[arg-type]
    m = tr.at_edge & (tr.t > tr.t[0] + 20 * 0.6e-3 / V)
    err = (tr.velocity[m] - motion.velocity(tr.t[m])) / V
    return float(100 * np.sqrt(np.mean(err**2)))


@pytest.fixture(scope="module")
def constant_run() -> tuple[syn.Motion, syn.EdgeStream]:
    motion = syn.constant_speed(V, 4.9)
    return motion, syn.edges(TRUE, motion, jitter=JITTER, seed=1)


def test_true_table_velocity_rms_at_most_0p1_percent(constant_run: tuple[syn.Motion, syn.EdgeStream]) -> None:
    motion, stream = constant_run
    rms = velocity_rms_pct(TRUE, stream, motion)
    print(f"velocity RMS error, true table: {rms:.3f} %")
    assert rms <= 0.1


def test_table_from_mts_calibrate_velocity_rms_at_most_0p2_percent(
    constant_run: tuple[syn.Motion, syn.EdgeStream], tmp_path
) -> None:
    # a separate constant-speed calibration run (its own jitter), through the CLI verb
    cal = syn.edges(TRUE, syn.constant_speed(V, 4.9), jitter=JITTER, seed=7)
    edges_csv, lut_csv = tmp_path / "run.csv", tmp_path / "lut.csv"
    write_edges_csv(zip(cal.t.tolist(), cal.sensor.tolist(), cal.rising.tolist(), strict=True), edges_csv)
    out = subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", "calibrate", "lut", "--from-edges", str(edges_csv),
         "--length", repr(SPAN), "--first", repr(float(TRUE.leading[0])), "--validate-seed", "0", "--out", str(lut_csv)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    print(out.stdout)
    assert "RMS" in out.stdout
    built = load_lut(lut_csv)
    assert np.sqrt(np.mean((built.leading - TRUE.leading) ** 2)) < 2e-6  # m
    motion, stream = constant_run
    rms = velocity_rms_pct(built, stream, motion)
    print(f"velocity RMS error, table from `mts calibrate lut`: {rms:.3f} %")
    assert rms <= 0.2


def test_uncorrected_table_error_is_shown_and_is_percent_level(
    constant_run: tuple[syn.Motion, syn.EdgeStream],
) -> None:
    motion, stream = constant_run
    nominal = LineTable.from_pattern(PATTERN.nominal())
    rms = velocity_rms_pct(nominal, stream, motion, position_noise=15e-6, gate_min=60e-6)
    rms_true = velocity_rms_pct(TRUE, stream, motion)
    print(
        f"velocity RMS error without correction (uniform pitch): {rms:.3f} %  (true table {rms_true:.3f} %)"
    )
    assert rms > 1.0
    assert rms > 10 * rms_true


def test_position_is_the_table_position_under_sensor_0(
    constant_run: tuple[syn.Motion, syn.EdgeStream],
) -> None:
    motion, stream = constant_run
    tr = syn.run_estimator(Estimator(EstimatorConfig(table=TRUE)), stream, period=2e-3)
    m = tr.present & (tr.t > 0.5)
    err = tr.position[m] - motion.position(tr.t[m])
    assert np.max(np.abs(err)) < 5e-6  # m, also between edges (extrapolated)


def test_ramp_is_tracked_within_0p5_percent_away_from_its_corners() -> None:
    motion = syn.Motion(-1e-3, 0.03, ((0.5, 0.0), (0.5, 0.12), (1.0, 0.0)))  # 30 -> 90 mm/s in 0.5 s
    stream = syn.edges(TRUE, motion, jitter=JITTER, seed=2)
    tr = syn.run_estimator(Estimator(EstimatorConfig(table=TRUE)), stream)
    v_true = motion.velocity(tr.t)
    rel = np.abs(tr.velocity - v_true) / v_true
    corners = (np.abs(tr.t - 0.5) < 0.1) | (np.abs(tr.t - 1.0) < 0.1)
    m = tr.at_edge & (tr.t > 0.45) & (tr.t < 1.9)  # the sheet arrives at 0.33 s
    print(
        f"ramp: max error {100 * rel[m & ~corners].max():.3f} % away from corners, {100 * rel[m].max():.3f} % at them"
    )
    assert rel[m & ~corners].max() < 0.005
    # at a corner the change shows only after an edge or two (10 ms apart at 30 mm/s)
    assert rel[m].max() < 0.05
    mid = tr.at_edge & (tr.t > 0.7) & (tr.t < 0.95)
    assert abs(float(np.mean(tr.acceleration[mid])) - 0.12) < 0.01  # m/s^2


def test_skew_from_the_two_sensors() -> None:
    skew = 2e-3  # rad: sensor 1 reads 0.1 mm behind sensor 0
    motion = syn.constant_speed(V, 2.0)
    stream = syn.edges(TRUE, motion, skew=skew, jitter=JITTER, seed=3)
    tr = syn.run_estimator(Estimator(EstimatorConfig(table=TRUE)), stream)
    m = tr.at_edge & (tr.t > 0.5)
    assert abs(float(np.median(tr.skew[m])) - skew) < 0.05e-3


def test_stop_then_resume_decays_speed_and_reacquires() -> None:
    # 60 mm/s, brake to rest in 60 ms, stand 0.5 s, accelerate back to 60 mm/s
    motion = syn.Motion(-1e-3, V, ((0.5, 0.0), (0.06, -1.0), (0.5, 0.0), (0.06, 1.0), (1.0, 0.0)))
    stream = syn.edges(TRUE, motion, jitter=JITTER, seed=4)
    tr = syn.run_estimator(Estimator(EstimatorConfig(table=TRUE)), stream, period=2e-3)
    still = (tr.t > 0.66) & (tr.t < 1.06)
    assert np.all(tr.present[still])  # a stop is not a departure
    # no edge: the speed is bounded by (distance to the edge max_missed + 1 ahead) / time, ~1/t
    decay = still & (tr.t > 0.75) & ~tr.at_edge
    assert np.all(np.diff(np.abs(tr.velocity[decay])) <= 0.0)
    assert np.max(np.abs(tr.velocity[still & (tr.t > 1.0)])) < 0.004  # m/s
    moving = (tr.t > 1.3) & (tr.t < 2.1)
    rel = np.abs(tr.velocity[moving] - V) / V
    assert np.max(rel) < 0.01
    last = int(np.flatnonzero(tr.at_edge)[-1])
    assert tr.line_index[last] == int(np.searchsorted(TRUE.leading, motion.position(tr.t[last])[0]) - 1)


def test_smooth_reversal_is_followed() -> None:
    # 60 mm/s forward, decelerate at 0.5 m/s^2 through zero to 30 mm/s backward
    motion = syn.Motion(-1e-3, V, ((0.5, 0.0), (0.18, -0.5), (0.3, 0.0)))
    stream = syn.edges(TRUE, motion, jitter=JITTER, seed=5)
    tr = syn.run_estimator(Estimator(EstimatorConfig(table=TRUE)), stream)
    back = tr.at_edge & (tr.t > 0.75)
    assert np.all(tr.velocity[back] < 0.0)
    assert np.max(np.abs(tr.velocity[back] - motion.velocity(tr.t[back]))) < 0.03 * V
    assert np.max(np.abs(tr.position[back] - motion.position(tr.t[back]))) < 20e-6  # m


def test_sheet_leaving_clears_presence_and_quality() -> None:
    motion = syn.constant_speed(V, 6.0)  # the whole pattern passes, then 0.7 s of nothing
    stream = syn.edges(TRUE, motion, jitter=JITTER, seed=6)
    est = Estimator(EstimatorConfig(table=TRUE))
    syn.run_estimator(est, stream)
    t_last = float(stream.t[-1])
    assert est.predict(t_last + 0.5 * 0.6e-3 / V).sheet_present  # within a line period: still there
    gone = est.predict(t_last + 4 * 0.6e-3 / V)
    assert not gone.sheet_present and gone.quality == 0.0
    # the next sheet starts again at line 0
    again = syn.edges(TRUE, syn.Motion(-1e-3, V, ((1.0, 0.0),), t0=t_last + 1.0), jitter=JITTER, seed=7)
    tr = syn.run_estimator(est, again)
    assert tr.line_index[0] == 0 and tr.present[-1]
    assert abs(tr.velocity[-1] - V) / V < 0.005


def test_filter_is_selectable_and_alpha_beta_also_tracks(
    constant_run: tuple[syn.Motion, syn.EdgeStream],
) -> None:
    motion, stream = constant_run
    assert velocity_rms_pct(TRUE, stream, motion, filter="alpha_beta", alpha=0.5) < 0.2  # type: ignore[arg-type]


def test_bad_config_is_refused_with_its_name() -> None:
    with pytest.raises(ValueError, match="jerk_psd"):
        EstimatorConfig(table=TRUE, jerk_psd=-1.0)
    with pytest.raises(ValueError, match="pulse_fraction"):
        EstimatorConfig(table=TRUE, spot_size=1e-3, pulse_fraction=0.9)


@pytest.mark.parametrize("speed", [0.06, 0.15])
def test_without_a_table_the_nominal_pitch_is_trusted_only_to_the_printing_tolerance(speed: float) -> None:
    """No look-up table (the node's fallback): the nominal pitch, with the position noise
    floored at the printing's irregularity (``uncalibrated``). With the table's 2 um the
    filter slipped lines at 150 mm/s and peaked 152 % off; now 4.5-8 % peak, 1.6-2.1 % RMS
    (the uneven spacing itself, which only a table removes), the index within one line."""
    from mts_core.estimation.estimator import UNCALIBRATED_POSITION_NOISE, uncalibrated
    from mts_core.lines import FIRST_LINE, LINE_THICKNESS, N_LINES, NOMINAL_PITCH

    nominal = LineTable.uniform(N_LINES, NOMINAL_PITCH, FIRST_LINE, LINE_THICKNESS)
    config = uncalibrated(EstimatorConfig(table=nominal))
    assert config.position_noise == UNCALIBRATED_POSITION_NOISE
    assert uncalibrated(EstimatorConfig(table=nominal, position_noise=5e-5)).position_noise == 5e-5
    motion = syn.constant_speed(speed, 0.25 / speed)
    stream = syn.edges(TRUE, motion, jitter=2e-6, seed=1)
    tr = syn.run_estimator(Estimator(config), stream, period=2e-3)
    m = tr.present & (tr.t > 0.3 * 0.06 / speed)
    rel = np.abs(tr.velocity[m] - speed) / speed
    edge = tr.at_edge & tr.present
    true_line = np.searchsorted(TRUE.leading, motion.position(tr.t[edge])) - 1
    print(
        f"\nno table, {speed * 1e3:.0f} mm/s: peak {100 * rel.max():.2f} %, RMS {100 * np.sqrt(np.mean(rel**2)):.2f} %"
    )
    # (with 2 um: 60 mm/s peak 11.8 %, RMS 3.2 %; 150 mm/s peak 152 %, RMS 7.2 %, two lines off)
    assert rel.max() < 0.10 and np.sqrt(np.mean(rel**2)) < 0.025
    assert np.max(np.abs(tr.line_index[edge] - true_line)) <= 1


def test_the_counted_lines_end_a_sheet_at_the_same_sample_in_floats_and_in_integer_ns() -> None:
    """Edges and samples on the DAQ's grid put t - last edge exactly on leave_periods edge
    intervals: at that tie the sheet is still present, whether the times are the core's floats
    or the graph's integer nanoseconds (they once broke it apart, the sheet gone one sample
    apart at its end, 1e-3 % of a verify's steady RMS)."""
    from mts_core.estimation.counting import CountingEstimator
    from mts_core.estimation.estimator import EstimatorConfig
    from mts_core.estimation.lut import LineTable

    table = LineTable.uniform(4, 1.0e-3, 0.0)  # 4 lines: 8 edges a sensor
    ns = lambda t: round(t * 1e9) * 1e-9  # noqa: E731  (the graph: integer ns, read back as seconds)
    for clock in (lambda t: t, ns):
        # edges every 3 ms on the DAQ's grid (summed in floats as the plant's times are), both
        # sensors alike; the last at 21 ms + 0.3 ms of start
        edges = [clock(0.0003 + 0.003 * k) for k in range(8)]
        est = CountingEstimator(EstimatorConfig(table=table))
        for k, te in enumerate(edges):
            for sensor in (0, 1):
                est.on_edge(te, sensor, k % 2 == 0)
        last = edges[-1]
        tie = clock(last + 3 * 0.003)  # exactly leave_periods (3) edge intervals after the last
        assert est.config.leave_periods == 3.0
        est.predict(clock(tie - 0.002))
        est.predict(tie)
        assert est.present, "gone at the tie"
        est.predict(clock(tie + 0.002))
        assert not est.present
