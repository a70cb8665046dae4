"""Line look-up table: line index -> measured position of the line along the sheet.

The seed paper (section 2.2) measures the printed lines on a profile machine (Werth
Video-Check) and feeds the measured positions to a Simulink Look-Up Table block to correct
the sheet velocity for the printer's uneven line spacing. This module holds that table and
reads/writes its two file formats.

Project format (``line_lut.csv``): comment lines starting with ``#`` anywhere, one header line
``line_index,position_m`` or ``line_index,position_m,trailing_m``, then one row per line::

    # mts line look-up table, seed 0
    line_index,position_m,trailing_m
    0,0.009000000,0.009300000
    1,0.009612345,0.009912345

``position_m`` is the line's *leading* edge (the first edge a sensor meets while the sheet
feeds), in metres from the sheet's leading edge; ``trailing_m`` its trailing edge. Without the
trailing column, trailing = leading + ``thickness`` (the nominal 0.3 mm print thickness).
Indices must run 0, 1, 2, ... and positions must increase; lines must not overlap.

Profile-machine format (``load_profile_csv``): the export of a video measuring machine
(Werth WinWerth-style "feature list"), semicolon separated, lengths in millimetres::

    Program;MTS line sheet 460
    Part;sheet 07
    Date;2024-05-14 10:31
    Unit;mm
    Feature;Element;X;Y;Z
    LeadingEdge;Line;0.0213;105.000;0.000
    L001.E1;Point;9.0241;35.000;0.000
    L001.E2;Point;9.3238;35.000;0.000
    ...

A block of ``key;value`` metadata lines (``Unit`` must be ``mm`` or ``um``), then the column
header starting ``Feature;``, then one row per measured feature: ``LeadingEdge`` is the datum
(the sheet's leading edge, probed as a line), ``Lnnn.E1``/``Lnnn.E2`` the two edges of line
``nnn`` (1-based, as the machine numbers them). X is the coordinate along the feed
direction; Y and Z are read but not used. The converter measures every edge from the datum
(|X - X_datum|), pairs E1/E2 of each line (the edge nearer the datum is the leading edge) and
renumbers lines 0-based.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mts_core.lines import LINE_THICKNESS, LinePattern

HEADER = "line_index,position_m"
HEADER_TRAILING = "line_index,position_m,trailing_m"


class LutError(ValueError):
    """A look-up-table or profile file is malformed; the message names the file and line."""


@dataclass(frozen=True)
class LineTable:
    """Measured line positions, the estimator's position reference.

    Attributes:
        leading: m, leading edge of line i from the sheet's leading edge, strictly increasing.
        trailing: m, trailing edge of line i; leading[i] < trailing[i] < leading[i + 1].
    """

    leading: NDArray[np.float64]
    trailing: NDArray[np.float64]

    def __post_init__(self) -> None:
        lead = np.asarray(self.leading, dtype=np.float64)
        trail = np.asarray(self.trailing, dtype=np.float64)
        object.__setattr__(self, "leading", lead)
        object.__setattr__(self, "trailing", trail)
        if lead.ndim != 1 or lead.shape != trail.shape:
            raise ValueError("leading and trailing must be 1-D arrays of the same length")
        if lead.size < 2:
            raise ValueError(f"a line table needs at least 2 lines, got {lead.size}")
        if not (np.all(np.isfinite(lead)) and np.all(np.isfinite(trail))):
            raise ValueError("line positions must be finite")
        if np.any(np.diff(lead) <= 0.0):
            i = int(np.argmax(np.diff(lead) <= 0.0))
            raise ValueError(f"line positions must increase: line {i + 1} is not beyond line {i}")
        if np.any(trail <= lead) or np.any(trail[:-1] >= lead[1:]):
            raise ValueError("each line's trailing edge must lie between its leading edge and the next line")

    @property
    def n_lines(self) -> int:
        return int(self.leading.size)

    @property
    def pitch(self) -> float:
        """m, mean leading-edge spacing."""
        return float((self.leading[-1] - self.leading[0]) / (self.n_lines - 1))

    @classmethod
    def from_pattern(cls, pattern: LinePattern) -> LineTable:
        """The true table of a (simulated) pattern."""
        return cls(leading=pattern.leading.copy(), trailing=pattern.trailing.copy())

    @classmethod
    def uniform(
        cls, n_lines: int, pitch: float, first: float, thickness: float = LINE_THICKNESS
    ) -> LineTable:
        """The uncorrected table: lines at the nominal pitch (what a sensor without a LUT assumes)."""
        lead = first + pitch * np.arange(n_lines, dtype=np.float64)
        return cls(leading=lead, trailing=lead + thickness)


def save_lut(table: LineTable, path: str | Path, comment: str = "", exact: bool = False) -> None:
    """Write the project format (with the trailing column), positions in metres to 1 nm, or
    with ``exact`` to the last bit (a table a run must read back as the one it was given: the
    graph twin of a core run; at 1 nm the two runs read different tables, and a closed loop
    makes 1e-3 % of steady RMS of that)."""
    lines = [f"# {c}" for c in comment.splitlines() if c.strip()]
    lines.append(HEADER_TRAILING)
    for i, (lead, trail) in enumerate(zip(table.leading, table.trailing, strict=True)):
        lines.append(f"{i},{float(lead)!r},{float(trail)!r}" if exact else f"{i},{lead:.9f},{trail:.9f}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def load_lut(path: str | Path, thickness: float = LINE_THICKNESS) -> LineTable:
    """Read the project format. ``thickness`` (m) gives the trailing edges when the file has
    no ``trailing_m`` column. Raises LutError naming the file and line on any defect."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise LutError(f"{p}: cannot read look-up table: {e.strerror or e}") from e
    header: list[str] | None = None
    lead: list[float] = []
    trail: list[float] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            if ",".join(cells) not in (HEADER, HEADER_TRAILING):
                raise LutError(
                    f"{p}:{lineno}: expected header {HEADER!r} or {HEADER_TRAILING!r}, got {line!r}"
                )
            header = cells
            continue
        if len(cells) != len(header):
            raise LutError(
                f"{p}:{lineno}: expected {len(header)} columns ({','.join(header)}), got {len(cells)}"
            )
        try:
            index = int(cells[0])
        except ValueError:
            raise LutError(f"{p}:{lineno}: line_index {cells[0]!r} is not an integer") from None
        if index != len(lead):
            raise LutError(f"{p}:{lineno}: line_index {index} out of sequence (expected {len(lead)})")
        values = []
        for name, cell in zip(header[1:], cells[1:], strict=True):
            try:
                v = float(cell)
            except ValueError:
                raise LutError(f"{p}:{lineno}: {name} {cell!r} is not a number") from None
            if not math.isfinite(v):
                raise LutError(f"{p}:{lineno}: {name} must be finite, got {cell}")
            values.append(v)
        if lead and values[0] <= lead[-1]:
            raise LutError(
                f"{p}:{lineno}: position_m {values[0]} does not increase (line {index - 1} is at {lead[-1]})"
            )
        tr = values[1] if len(values) > 1 else values[0] + thickness
        if tr <= values[0]:
            raise LutError(f"{p}:{lineno}: trailing_m {tr} is not beyond position_m {values[0]}")
        if trail and values[0] <= trail[-1]:
            raise LutError(
                f"{p}:{lineno}: line {index} starts at {values[0]} inside line {index - 1} (ends {trail[-1]})"
            )
        lead.append(values[0])
        trail.append(tr)
    if header is None:
        raise LutError(f"{p}: no header line {HEADER!r} found")
    if len(lead) < 2:
        raise LutError(f"{p}: a look-up table needs at least 2 lines, found {len(lead)}")
    return LineTable(leading=np.array(lead), trailing=np.array(trail))


_FEATURE = re.compile(r"^L(\d+)\.E([12])$")
_UNITS = {"mm": 1e-3, "um": 1e-6}


def load_profile_csv(path: str | Path) -> LineTable:
    """Convert a profile-machine export (see the module docstring) to a LineTable in metres."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise LutError(f"{p}: cannot read profile export: {e.strerror or e}") from e
    unit: float | None = None
    in_table = False
    datum: float | None = None
    edges: dict[int, dict[int, tuple[float, int]]] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(";")]
        if not in_table:
            key = cells[0].lower()
            if key == "feature":
                if unit is None:
                    raise LutError(f"{p}:{lineno}: column header before the 'Unit;mm' metadata line")
                if len(cells) < 3 or cells[2].upper() != "X":
                    raise LutError(f"{p}:{lineno}: column header must be Feature;Element;X;..., got {line!r}")
                in_table = True
            elif key == "unit":
                if len(cells) < 2 or cells[1].lower() not in _UNITS:
                    raise LutError(f"{p}:{lineno}: Unit must be one of {', '.join(_UNITS)}, got {line!r}")
                unit = _UNITS[cells[1].lower()]
            elif len(cells) < 2:
                raise LutError(f"{p}:{lineno}: metadata line must be key;value, got {line!r}")
            continue
        if len(cells) < 3:
            raise LutError(f"{p}:{lineno}: expected Feature;Element;X;..., got {line!r}")
        try:
            x = float(cells[2]) * (unit or 1.0)
        except ValueError:
            raise LutError(f"{p}:{lineno}: X {cells[2]!r} is not a number (decimal point expected)") from None
        if not math.isfinite(x):
            raise LutError(f"{p}:{lineno}: X must be finite, got {cells[2]}")
        name = cells[0]
        if name == "LeadingEdge":
            if datum is not None:
                raise LutError(f"{p}:{lineno}: second LeadingEdge datum")
            datum = x
            continue
        m = _FEATURE.match(name)
        if m is None:
            raise LutError(f"{p}:{lineno}: feature name {name!r} is neither LeadingEdge nor Lnnn.E1/E2")
        line_no, edge_no = int(m.group(1)), int(m.group(2))
        if edge_no in edges.setdefault(line_no, {}):
            raise LutError(f"{p}:{lineno}: {name} measured twice")
        edges[line_no][edge_no] = (x, lineno)
    if not in_table:
        raise LutError(f"{p}: no 'Feature;Element;X;...' column header found")
    if datum is None:
        raise LutError(f"{p}: no LeadingEdge datum row (the sheet's leading edge must be probed)")
    numbers = sorted(edges)
    if len(numbers) < 2:
        raise LutError(f"{p}: a look-up table needs at least 2 measured lines, found {len(numbers)}")
    missing = sorted(set(range(numbers[0], numbers[-1] + 1)) - set(numbers))
    if missing:
        raise LutError(
            f"{p}: line numbers are not consecutive (missing L{missing[0]:03d} and {len(missing) - 1} more)"
        )
    lead, trail = [], []
    for n in numbers:
        pair = edges[n]
        if set(pair) != {1, 2}:
            raise LutError(
                f"{p}:{next(iter(pair.values()))[1]}: line L{n:03d} has only edge E{next(iter(pair))}"
            )
        a, b = abs(pair[1][0] - datum), abs(pair[2][0] - datum)
        lead.append(min(a, b))
        trail.append(max(a, b))
    try:
        return LineTable(leading=np.array(lead), trailing=np.array(trail))
    except ValueError as e:
        raise LutError(f"{p}: {e}") from e


def write_profile_csv(
    table: LineTable, path: str | Path, datum_x_mm: float = 0.0, part: str = "sheet"
) -> None:
    """Write a table as a profile-machine export (for tests and examples of the format)."""
    rows = [
        "Program;MTS line sheet",
        f"Part;{part}",
        "Unit;mm",
        "Feature;Element;X;Y;Z",
        f"LeadingEdge;Line;{datum_x_mm:.4f};105.000;0.000",
    ]
    for i, (lead, trail) in enumerate(zip(table.leading, table.trailing, strict=True)):
        rows.append(f"L{i + 1:03d}.E1;Point;{datum_x_mm + lead * 1e3:.4f};35.000;0.000")
        rows.append(f"L{i + 1:03d}.E2;Point;{datum_x_mm + trail * 1e3:.4f};35.000;0.000")
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")
