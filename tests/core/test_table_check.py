"""The line table's check: the spacing irregularity read from the edges is the sheet's
fingerprint (mts_core.estimation.tablecheck). Edges from the plant core, open loop."""

from __future__ import annotations

import math

import pytest
from mts_core.estimation.counting import make_estimator
from mts_core.estimation.estimator import EstimatorConfig
from mts_core.estimation.lut import LineTable
from mts_core.estimation.stage import EstimatorStage
from mts_core.estimation.tablecheck import MATCH, MISMATCH, PENDING, TableCheck
from mts_core.plant.config import load_plant_config
from mts_core.plant.plant import Plant

Edge = tuple[float, int, bool]


def sheet_samples(
    seed: int, speed: float, profile: str, force: float = 0.7
) -> tuple[list[tuple[float, list[Edge]]], LineTable]:
    """One sheet's samples (time, edges) at a constant roller speed, from 0.3 s before the
    feed, and the sheet's own (true) table."""
    plant = Plant(load_plant_config(None, {"profile": profile, "contact.normal_force": force}), seed=seed)
    rate = speed / plant.R1 / plant.step_angle
    t = 0.0
    while t < 0.5:
        plant.step(rate * min(1.0, (t + 0.002) / 0.2), True, 0.002)
        t += 0.002
    samples = []
    for _ in range(150):
        samples.append((plant.step(rate, True, 0.002).t, []))
    plant.feed_sheet()
    end = float(plant.lines.trailing[-1]) + 1e-3 + plant.config.line_sensors.x_sensor
    while plant.t < 30.0 and plant.s < end:
        s = plant.step(rate, True, 0.002)
        samples.append((s.t, s.line_edges))
    return samples, LineTable.from_pattern(plant.lines)


def sheet_edges(seed: int, speed: float, profile: str, force: float = 0.7) -> tuple[list[Edge], LineTable]:
    """One sheet's edges at a constant roller speed, and the sheet's own (true) table."""
    samples, table = sheet_samples(seed, speed, profile, force)
    return [e for _, edges in samples for e in edges], table


@pytest.fixture(scope="module")
def tables() -> dict[int, LineTable]:
    return {seed: sheet_edges(seed, 0.06, "ideal")[1] for seed in (0, 4)}


def check(edges: list[Edge], table: LineTable) -> TableCheck:
    c = TableCheck(table)
    for te, sensor, rising in edges:
        c.on_edge(te, sensor, rising, sheet=1)
    c.finish()
    return c


@pytest.mark.parametrize(
    ("profile", "speed"),
    [("ideal", 0.06), ("testbed", 0.03), ("testbed", 0.06), ("testbed", 0.15), ("testbed", 0.2)],
)
def test_the_sheets_own_table_matches_and_another_sheets_does_not(
    tables: dict[int, LineTable], profile: str, speed: float
) -> None:
    """Exact edge times and the test-bed's 1 kHz DAQ, 30-200 mm/s: the sheet's own table
    matches, seed 4's table does not, each decided (never pending) over the sheet."""
    edges, own = sheet_edges(0, speed, profile)
    ok, wrong = check(edges, own).verdict, check(edges, tables[4]).verdict
    assert ok.verdict == MATCH, ok
    assert wrong.verdict == MISMATCH, wrong
    assert abs(wrong.r) < 0.2 < ok.r, (ok, wrong)
    # the expected correlation is the sheet's own: what the timing noise leaves of the fingerprint
    assert ok.r == pytest.approx(ok.expected, abs=0.15)
    assert "does not match" in wrong.describe() and "calibrate" in wrong.describe()


def test_a_uniform_table_does_not_match_an_irregular_sheet(tables: dict[int, LineTable]) -> None:
    edges, own = sheet_edges(0, 0.06, "testbed")
    uniform = LineTable.uniform(
        own.n_lines, own.pitch, float(own.leading[0]), float(own.trailing[0] - own.leading[0])
    )
    c = TableCheck(uniform)
    for te, sensor, rising in edges:
        c.on_edge(te, sensor, rising, sheet=1)
    # the nominal table has no fingerprint to find: neither match nor mismatch, and said so
    v = c.finish()
    assert c.uniform and v.verdict == PENDING and "uniform" in v.describe(), v


def test_a_stick_slipping_sheet_is_left_pending_not_called_a_mismatch() -> None:
    """At 0.1 N the sheet sticks and slips: the intervals vary far more than the printing,
    so the check cannot tell, and says so (pending), with its own table too."""
    edges, own = sheet_edges(0, 0.06, "testbed", force=0.1)
    v = check(edges, own).verdict
    assert v.verdict in (PENDING, MATCH), v
    assert v.verdict != MISMATCH


def test_a_slipped_count_shows_as_the_match_at_another_line_offset(tables: dict[int, LineTable]) -> None:
    edges, own = sheet_edges(0, 0.06, "ideal")
    # both sensors miss the first line: every later line is counted one early
    first_fall = {s: next(i for i, e in enumerate(edges) if e[1] == s and not e[2]) for s in (0, 1)}
    dropped = [e for i, e in enumerate(edges) if i > first_fall[e[1]]]
    v = check(dropped, own).verdict
    assert abs(v.lag) == 1 and v.best_r > 0.9 > v.r, v
    # the table is the sheet's: a match, the slipped count said, no advice to recalibrate
    assert v.verdict == MATCH and "a count slipped" in v.describe() and "calibrate" not in v.describe()


def test_the_stage_checks_the_table_of_every_method_and_forgets_a_joined_sheet(
    tables: dict[int, LineTable],
) -> None:
    samples, own = sheet_samples(0, 0.06, "testbed")
    for method in ("kalman", "counting", "fused"):
        for table, verdict in ((own, MATCH), (tables[4], MISMATCH)):
            stage = EstimatorStage(make_estimator(EstimatorConfig(table=table), method))
            for t, edges in samples:
                stage.on_sample(t, edges)
            check = stage.table_check
            check.finish()
            # the Kalman filter, its positions off, drops most edges and ends the sheet early;
            # the check reads the edges it dropped too and calls the first part a mismatch
            seen = MISMATCH if check.mismatches else check.verdict.verdict
            assert seen == verdict, (method, check.verdict, check.mismatches)
    # a sheet joined part-way (the estimator started with it under the sensors): not checked
    stage = EstimatorStage(make_estimator(EstimatorConfig(table=own), "counting"))
    for t, edges in samples[len(samples) // 3 :]:
        stage.on_sample(t, edges)
    v = stage.table_check.finish()
    assert stage.est.joined_sheets == 1 and v.joined and v.verdict == PENDING, v
    assert "joined" in v.describe()


def test_bad_edges_are_ignored() -> None:
    edges, own = sheet_edges(0, 0.06, "ideal")
    c = TableCheck(own)
    c.on_edge(math.nan, 0, True, sheet=1)
    c.on_edge(0.1, 7, True, sheet=1)
    for te, sensor, rising in edges:
        c.on_edge(te, sensor, rising, sheet=1)
    assert c.finish().verdict == MATCH


@pytest.mark.parametrize("speed", [0.06, 0.15])
def test_a_pause_in_the_middle_of_the_sheet_does_not_blind_the_check(
    tables: dict[int, LineTable], speed: float
) -> None:
    """The sheet stops for 0.2 s half-way (stick-slip at a light nip, a paused drive): one
    interval a hundred times its neighbours is left out, not read as the spread."""
    edges, own = sheet_edges(0, speed, "testbed")
    half = edges[len(edges) // 2][0]
    paused = [(te + (0.2 if te > half else 0.0), s, r) for te, s, r in edges]
    assert check(paused, own).verdict.verdict == MATCH
    assert check(paused, tables[4]).verdict.verdict == MISMATCH


def test_a_table_calibrated_from_a_run_matches_its_sheet() -> None:
    """The table a lab makes (mts calibrate lut: a constant-speed run's edges,
    table_from_edges) is the sheet's: it matches; another sheet's run does not."""
    from mts_core.estimation.calibration import table_from_edges
    from mts_core.simulation.calibration_run import simulate_run

    tables = {}
    for seed in (0, 4):
        cal_edges, truth = simulate_run(0.06, seed)
        tables[seed] = table_from_edges(cal_edges, float(truth.leading[-1] - truth.leading[0]), sensor=0)
    edges, _ = sheet_edges(0, 0.09, "testbed")
    assert check(edges, tables[0]).verdict.verdict == MATCH
    assert check(edges, tables[4]).verdict.verdict == MISMATCH


def test_an_edge_stamped_before_its_sensors_last_is_ignored(tables: dict[int, LineTable]) -> None:
    edges, own = sheet_edges(0, 0.06, "testbed")
    c = TableCheck(own)
    for i, (te, sensor, rising) in enumerate(edges):
        c.on_edge(te, sensor, rising, sheet=1)
        if i % 50 == 25:
            c.on_edge(te - 0.5, sensor, not rising, sheet=1)  # a backwards stamp: the estimator drops it
    assert c.finish().verdict == MATCH
