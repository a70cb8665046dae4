"""Load-cell logic and the calibration file (mts_core.devices.load_cell)."""

from __future__ import annotations

import os

import pytest
from mts_core.devices.load_cell import (
    Averager,
    CalibrationFileError,
    CellCalibration,
    load_calibration,
    save_calibration,
    span,
    tare,
)

from tests.graph import CORE_DATA, NODES_DATA

GOOD = """\
# comment
cells:
  left:
    offset: 1200
    scale: 1.0e-6
  right:
    offset: -3.5e2
    scale: 2e-6
    adc_scale: null
"""


def test_force_is_counts_minus_offset_times_scale():
    cal = CellCalibration(offset=1200.0, scale=1e-6)
    assert cal.force(351_200) == pytest.approx(0.35, rel=1e-12)
    assert cal.force(1200) == 0.0


def test_load_reads_offsets_and_scales(tmp_path):
    p = tmp_path / "lc.yaml"
    p.write_text(GOOD)
    cal = load_calibration(p)
    assert cal["left"] == CellCalibration(1200.0, 1e-6, None)
    assert cal["right"] == CellCalibration(-350.0, 2e-6, None)


@pytest.mark.parametrize(
    "text,line,what",
    [
        (
            "cells:\n  left:\n    offset: 1\n    scale: 1e-6\n  right:\n    offset: abc\n    scale: 1\n",
            6,
            "right.offset",
        ),
        (
            "cells:\n  left:\n    offset: 1\n    scale: 0\n  right:\n    offset: 1\n    scale: 1\n",
            4,
            "non-zero",
        ),
        ("cells:\n  left:\n    offset: 1\n    scael: 1\n", 4, "unknown key 'scael'"),
        ("cells:\n  left:\n    offset: 1\n    scale: 1\n", 2, "no calibration for cell.*right"),
        ("cells:\n  left: [1, 2\n", 3, "not valid YAML"),
        ("cells:\n  left:\n    offset: 1\n  right:\n    offset: 2\n    scale: 1\n", 2, "left' has no scale"),
        ("cells:\n  left:\n    offset: '1'\n    scale: 1\n", 3, "must be a number"),
    ],
)
def test_malformed_file_names_file_and_line(tmp_path, text, line, what):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(CalibrationFileError, match=rf"bad\.yaml:{line}: .*{what}"):
        load_calibration(p)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(CalibrationFileError, match="nope.yaml: cannot read"):
        load_calibration(tmp_path / "nope.yaml")


def test_save_round_trips_and_is_atomic(tmp_path):
    p = tmp_path / "lc.yaml"
    p.write_text(GOOD)
    inode = p.stat().st_ino
    cal = {"left": CellCalibration(12.25, 3.0e-6, 0.00015), "right": CellCalibration(-7.0, 1.5e-6)}
    save_calibration(p, cal)
    assert load_calibration(p) == cal
    assert p.stat().st_ino != inode  # replaced by rename, never rewritten in place
    assert [f for f in os.listdir(tmp_path) if f != "lc.yaml"] == []  # no temp file left


def test_save_through_a_symlink_replaces_the_target(tmp_path):
    real = tmp_path / "src" / "lc.yaml"
    real.parent.mkdir()
    real.write_text(GOOD)
    link = tmp_path / "install_lc.yaml"
    link.symlink_to(real)
    save_calibration(link, {"left": CellCalibration(1.0, 1e-6), "right": CellCalibration(2.0, 1e-6)})
    assert link.is_symlink()
    assert load_calibration(real)["right"].offset == 2.0


def test_tare_sets_the_offset_to_the_mean_and_keeps_the_scale():
    cal = tare(CellCalibration(0.0, 2e-6), 5123.5)
    assert (cal.offset, cal.scale) == (5123.5, 2e-6)
    assert cal.force(5123.5) == 0.0


def test_span_makes_the_known_force_read_exactly():
    cal = CellCalibration(1000.0, 1e-6)
    new = span(cal, mean_counts=251_000.0, known_force=0.5)
    assert new.scale == pytest.approx(0.5 / 250_000, rel=1e-12)
    assert new.force(251_000.0) == pytest.approx(0.5, rel=1e-12)
    with pytest.raises(ValueError, match="known_force must be > 0"):
        span(cal, 251_000.0, 0.0)
    with pytest.raises(ValueError, match="at least 100 counts"):
        span(cal, 1050.0, 0.5)


def test_averager_takes_the_next_n_of_each_cell():
    a = Averager(3, ["left", "right"])
    for v in (1.0, 2.0, 3.0, 100.0):
        a.add("left", v)
    assert not a.done
    for v in (10.0, 20.0, 30.0):
        a.add("right", v)
    assert a.done and a.mean("left") == 2.0 and a.mean("right") == 20.0


def test_shipped_calibration_file_loads():
    p = NODES_DATA / "load_cells.yaml"
    cal = load_calibration(p)
    assert set(cal) == {"left", "right"}


def test_shipped_calibration_matches_the_sim_plant_adc_model():
    from mts_core.plant.config import load_plant_config

    plant_yaml = CORE_DATA / "plant.yaml"
    lc = load_plant_config(plant_yaml if plant_yaml.exists() else None).load_cells
    cal = load_calibration(NODES_DATA / "load_cells.yaml")
    assert cal["left"].offset == lc.offset_left
    assert cal["right"].offset == lc.offset_right
    for c in cal.values():
        assert c.scale == pytest.approx(1.0 / lc.scale, rel=1e-12)


def test_a_loaded_tare_and_a_span_beyond_2x_the_datasheet_are_refused() -> None:
    from mts_core.devices.load_cell import CellCalibration, span, span_refusal, tare_refusal

    cal = CellCalibration(offset=12000.0, scale=1 / 7400.0)
    assert tare_refusal("left", cal, 12000.0 + 0.049 * 7400.0) == ""  # drift: within 0.05 N
    why = tare_refusal("left", cal, 12000.0 + 0.35 * 7400.0)
    assert why == ("the left cell reads +0.350 N with the present calibration, more than 0.05 N from its "
                   "zero: is the nip loaded?")  # fmt: skip
    assert tare_refusal("left", cal, float("nan")) != ""
    reading = 12000.0 + 0.35 * 7400.0  # 0.35 N on the cell
    assert span_refusal("left", span(cal, reading, 0.5), cal) == ""  # 1.43 x
    why = span_refusal("left", span(cal, reading, 490.0), cal)  # the operator typed 490 N
    assert why.startswith("the left scale 1.8919e-01 N/count is 1.4e+03 x the datasheet's 1.3514e-04")
    assert "(allowed 0.5 x to 2 x)" in why
    assert span_refusal("left", span(cal, reading, 0.1), cal) != ""  # 0.29 x
