"""The line table checked against the sheet in a recorded graph run (real processes, DDS):
the estimator node reports on /diagnostics whether the table's spacing fingerprint is the
sheet's, and the run's summary says so (mts_core.estimation.tablecheck)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mts_bringup.experiments.analyze import analyze
from mts_bringup.experiments.common import run_recorded
from mts_bringup.graph.files import config_dir
from mts_core.analysis.series import load_run

pytestmark = pytest.mark.graph


@pytest.mark.parametrize(("seed", "own"), [(4, False), (4, True)])
def test_a_sheet_read_through_another_sheets_table_is_reported(tmp_path: Path, seed: int, own: bool) -> None:
    """Seed 4's sheet through seed 0's shipped table (graph.yaml's) is a mismatch: WARN on
    /diagnostics, a warning in the estimator's log, the summary's line_table; through its own
    table (what every experiment run writes, experiments.common.sheet_table) it matches."""
    overrides = {} if own else {"line_velocity_estimator": {"lut_file": str(config_dir() / "line_lut.csv")}}
    res = run_recorded(
        tmp_path,
        {"controller": "fuzzy4", "normal_force": "0.7", "seed": str(seed), "profile": "testbed"},
        overrides=overrides,
        max_sim_time=2.5,
        settle_after=0.0,
    )
    run = load_run(res.bag)
    assert run.line_table is not None
    summary = analyze(res.bag, tmp_path / "report", run=run)
    log = "".join(f.read_text() for f in (tmp_path / "logs").glob("*.log"))  # composed or not
    if own:
        assert run.line_table.startswith("matches the sheet"), run.line_table
        assert "does not match" not in log
    else:
        assert run.line_table.startswith("does not match the sheet"), run.line_table
        assert "line_lut.csv does not match the sheet" in log, log[-2000:]
    assert summary["line_table"] == run.line_table
