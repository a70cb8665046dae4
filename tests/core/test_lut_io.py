"""Look-up table files: the project format and the profile-machine export."""

from __future__ import annotations

import numpy as np
import pytest
from mts_core.estimation.lut import (
    LineTable,
    LutError,
    load_lut,
    load_profile_csv,
    save_lut,
    write_profile_csv,
)
from mts_core.lines import generate

TRUE = LineTable.from_pattern(generate(3))


def test_project_format_round_trip_to_1_nm(tmp_path) -> None:
    p = tmp_path / "lut.csv"
    save_lut(TRUE, p, comment="seed 3")
    back = load_lut(p)
    assert back.n_lines == 460
    assert np.max(np.abs(back.leading - TRUE.leading)) < 1e-9
    assert np.max(np.abs(back.trailing - TRUE.trailing)) < 1e-9


def test_two_column_table_takes_the_line_thickness(tmp_path) -> None:
    p = tmp_path / "lut.csv"
    p.write_text("# measured\nline_index,position_m\n0,0.009\n1,0.0096\n2,0.0102\n")
    t = load_lut(p, thickness=0.25e-3)
    assert t.trailing == pytest.approx([0.00925, 0.00985, 0.01045])


@pytest.mark.parametrize(
    ("body", "line", "what"),
    [
        ("index,pos\n0,0.009\n", 1, "expected header"),
        ("line_index,position_m\n0,0.009\n1,abc\n", 3, "not a number"),
        ("line_index,position_m\n0,0.009\n2,0.0096\n", 3, "out of sequence"),
        ("line_index,position_m\n0,0.009\n1,0.008\n", 3, "does not increase"),
        ("line_index,position_m\n0,0.009\n1,nan\n", 3, "finite"),
        ("line_index,position_m\n0,0.009\n1,0.0096,7\n", 3, "expected 2 columns"),
        ("line_index,position_m,trailing_m\n0,0.009,0.0097\n1,0.0096,0.0099\n", 3, "inside line 0"),
    ],
)
def test_malformed_table_names_file_and_line(tmp_path, body: str, line: int, what: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(LutError, match=rf"bad\.csv:{line}: .*{what}"):
        load_lut(p)


def test_missing_file_is_named(tmp_path) -> None:
    with pytest.raises(LutError, match="nope.csv"):
        load_lut(tmp_path / "nope.csv")


def test_profile_export_converts_to_the_true_positions_to_0p1_um(tmp_path) -> None:
    p = tmp_path / "werth.csv"
    write_profile_csv(TRUE, p, datum_x_mm=12.3456)  # machine origin 12.3456 mm before the sheet edge
    t = load_profile_csv(p)
    assert np.max(np.abs(t.leading - TRUE.leading)) < 1e-7  # the export has 0.1 um resolution
    assert np.max(np.abs(t.trailing - TRUE.trailing)) < 1e-7


@pytest.mark.parametrize(
    ("drop", "what"),
    [
        ("LeadingEdge;", "no LeadingEdge datum"),
        ("Unit;", "before the 'Unit;mm'"),
        ("L002.E2;", "only edge E1"),
    ],
)
def test_malformed_profile_export_is_refused(tmp_path, drop: str, what: str) -> None:
    p = tmp_path / "werth.csv"
    write_profile_csv(TRUE, p)
    p.write_text("".join(row for row in p.read_text().splitlines(keepends=True) if not row.startswith(drop)))
    with pytest.raises(LutError, match=what):
        load_profile_csv(p)


def test_profile_export_bad_number_names_the_line(tmp_path) -> None:
    p = tmp_path / "werth.csv"
    write_profile_csv(TRUE, p)
    lines = p.read_text().splitlines()
    cells = lines[7].split(";")
    cells[2] = cells[2].replace(".", ",")  # a decimal comma in X
    lines[7] = ";".join(cells)
    p.write_text("\n".join(lines))
    with pytest.raises(LutError, match=r"werth\.csv:8: X"):
        load_profile_csv(p)
