"""Building the line look-up table from a recorded constant-speed run (``mts calibrate lut``).

At a constant sheet speed v, the time between the rising edges of lines i and i+1 is
T_i = dx_i / v, so the spacings follow from the periods alone once one length is known:

    dx_i = L * T_i / sum_j T_j

with L the distance from the first line's leading edge to the last line's (m, measured once,
e.g. on the profile machine or with a steel rule). A line's trailing edge is its leading edge
plus v * (t_fall - t_rise), v = L / sum T. The first line's position from the sheet's leading
edge (``first``, m) is not visible to a line sensor and is given, like L.

Edges come from sim/line_edges in a rosbag2 bag, from a CSV (``t_s,sensor,rising``), or from
running the plant core open loop at a constant roller speed.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mts_core.estimation.lut import LineTable
from mts_core.lines import FIRST_LINE, N_LINES, NOMINAL_PITCH

EDGE_CSV_HEADER = "t_s,sensor,rising"


class CalibrationError(ValueError):
    """The run cannot give a table (wrong edge count, bad input); the message says why."""


Edge = tuple[float, int, bool]


@dataclass(frozen=True)
class Validation:
    """Table minus truth. Positions in m, spacing error in fractions of the pitch."""

    rms_position: float
    max_position: float
    rms_trailing: float
    rms_spacing: float
    max_spacing: float

    def report(self) -> str:
        return (
            f"leading-edge position error: RMS {self.rms_position * 1e6:.2f} um, max {self.max_position * 1e6:.2f} um; "
            f"trailing RMS {self.rms_trailing * 1e6:.2f} um; spacing error RMS {100 * self.rms_spacing:.3f} % "
            f"of the pitch, max {100 * self.max_spacing:.3f} %"
        )


def validate(table: LineTable, truth: LineTable) -> Validation:
    """Compare a table with the true line positions (same number of lines)."""
    if table.n_lines != truth.n_lines:
        raise CalibrationError(f"the table has {table.n_lines} lines, the true pattern {truth.n_lines}")
    e = table.leading - truth.leading
    et = table.trailing - truth.trailing
    es = (np.diff(table.leading) - np.diff(truth.leading)) / truth.pitch
    return Validation(
        rms_position=float(np.sqrt(np.mean(e**2))),
        max_position=float(np.max(np.abs(e))),
        rms_trailing=float(np.sqrt(np.mean(et**2))),
        rms_spacing=float(np.sqrt(np.mean(es**2))),
        max_spacing=float(np.max(np.abs(es))),
    )


def debounce(
    t: NDArray[np.float64], rising: NDArray[np.bool_], min_pulse: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Drop edges sooner than ``min_pulse`` (s) after the last kept edge, and edges repeating
    the last kept polarity within it (comparator chatter at a line edge)."""
    keep_t: list[float] = []
    keep_r: list[bool] = []
    for ti, ri in zip(t.tolist(), rising.tolist(), strict=True):
        if keep_t and ti - keep_t[-1] < min_pulse:
            continue
        keep_t.append(ti)
        keep_r.append(bool(ri))
    return np.array(keep_t), np.array(keep_r, dtype=np.bool_)


def table_from_edges(
    edges: Iterable[Edge],
    length: float,
    first: float = FIRST_LINE,
    sensor: int = 0,
    n_lines: int | None = N_LINES,
    spot_size: float = 0.2e-3,
    pulse_fraction: float = 0.5,
) -> LineTable:
    """The table from one sensor's edges of a constant-speed forward run.

    Args:
        edges: (t s, sensor, rising), any order; non-finite times are dropped.
        length: m, first-to-last leading-edge distance L.
        first: m, the first line's leading edge from the sheet's leading edge.
        n_lines: expected number of lines (None: as many as the run shows).
        spot_size, pulse_fraction: bounce rejection, as in the estimator.
    """
    if not (math.isfinite(length) and length > 0.0):
        raise CalibrationError(f"length L must be a positive number of metres, got {length}")
    if not math.isfinite(first):
        raise CalibrationError(f"first must be finite, got {first}")
    rows = [(float(t), bool(r)) for t, s, r in edges if int(s) == sensor and math.isfinite(float(t))]
    if len(rows) < 4:
        raise CalibrationError(f"sensor {sensor}: only {len(rows)} edges in the run; need a whole sheet")
    rows.sort()
    t = np.array([r[0] for r in rows])
    rising = np.array([r[1] for r in rows], dtype=np.bool_)
    # rough speed from the run itself, then the minimum pulse width (spot / v)
    n_r = int(np.count_nonzero(rising))
    span = float(t[rising][-1] - t[rising][0]) if n_r >= 2 else 0.0
    if span <= 0.0:
        raise CalibrationError(f"sensor {sensor}: fewer than two rising edges")
    v_rough = length / span
    t, rising = debounce(t, rising, pulse_fraction * spot_size / v_rough)
    if not rising[0]:
        raise CalibrationError(
            f"sensor {sensor}: the run starts with a falling edge (sheet already under the sensor?)"
        )
    alternating = np.all(rising[0::2]) and not np.any(rising[1::2])
    if not alternating:
        bad = int(np.flatnonzero(rising[:-1] == rising[1:])[0])
        raise CalibrationError(
            f"sensor {sensor}: edges do not alternate rising/falling at t = {t[bad]:.6f} s: an edge was missed, "
            "or the sheet stopped or reversed; record another run"
        )
    t_rise = t[0::2]
    t_fall = t[1::2]
    if t_fall.size < t_rise.size:
        raise CalibrationError(f"sensor {sensor}: the last line's falling edge is missing (run cut short)")
    if n_lines is not None and t_rise.size != n_lines:
        raise CalibrationError(f"sensor {sensor}: expected {n_lines} lines, the run shows {t_rise.size}")
    T = np.diff(t_rise)
    if np.any(T <= 0.0):
        raise CalibrationError(f"sensor {sensor}: non-increasing edge times")
    dx = length * T / T.sum()
    leading = first + np.concatenate(([0.0], np.cumsum(dx)))
    v = length / T.sum()
    trailing = leading + v * (t_fall - t_rise)
    try:
        return LineTable(leading=leading, trailing=trailing)
    except ValueError as e:
        raise CalibrationError(f"sensor {sensor}: the run gives an inconsistent table: {e}") from e


def read_edges_csv(path: str | Path) -> list[Edge]:
    """Edges from a CSV with header ``t_s,sensor,rising`` (rising: 1/0 or true/false)."""
    p = Path(path)
    out: list[Edge] = []
    try:
        f = p.open(encoding="utf-8", newline="")
    except OSError as e:
        raise CalibrationError(f"{p}: cannot read edges: {e.strerror or e}") from e
    with f:
        header_seen = False
        for lineno, row in enumerate(csv.reader(f), start=1):
            if not row or row[0].lstrip().startswith("#"):
                continue
            cells = [c.strip() for c in row]
            if not header_seen:
                if ",".join(cells) != EDGE_CSV_HEADER:
                    raise CalibrationError(
                        f"{p}:{lineno}: expected header {EDGE_CSV_HEADER!r}, got {','.join(cells)!r}"
                    )
                header_seen = True
                continue
            if len(cells) != 3:
                raise CalibrationError(
                    f"{p}:{lineno}: expected 3 columns (t_s,sensor,rising), got {len(cells)}"
                )
            try:
                t = float(cells[0])
                s = int(cells[1])
            except ValueError:
                raise CalibrationError(
                    f"{p}:{lineno}: t_s must be a number and sensor an integer, got {row!r}"
                ) from None
            r = cells[2].lower()
            if r not in ("0", "1", "true", "false"):
                raise CalibrationError(f"{p}:{lineno}: rising must be 0/1/true/false, got {cells[2]!r}")
            if s not in (0, 1):
                raise CalibrationError(f"{p}:{lineno}: sensor must be 0 or 1, got {s}")
            out.append((t, s, r in ("1", "true")))
    if not header_seen:
        raise CalibrationError(f"{p}: no header {EDGE_CSV_HEADER!r}")
    return out


def write_edges_csv(edges: Iterable[Edge], path: str | Path) -> None:
    lines = [EDGE_CSV_HEADER] + [f"{t:.9f},{s},{1 if r else 0}" for t, s, r in edges]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_edges_bag(path: str | Path, topic_suffix: str = "sim/line_edges") -> list[Edge]:
    """Edges of every mts_interfaces/msg/LineEdgeArray on a topic ending in ``topic_suffix``."""
    from mts_core.bag import BagError, open_bag

    try:
        bag = open_bag(path)
        topics = [
            n
            for n, ty in bag.topic_types().items()
            if n.endswith(topic_suffix) and ty.endswith("LineEdgeArray")
        ]
        if not topics:
            raise CalibrationError(f"{path}: no LineEdgeArray topic ending in {topic_suffix!r} in the bag")
        out: list[Edge] = []
        for _topic, _ty, _log, _pub, msg in bag.decoded(topics):
            for e in msg.edges:
                out.append(
                    (float(e.stamp.sec) + 1e-9 * float(e.stamp.nanosec), int(e.sensor), bool(e.rising))
                )
        return out
    except BagError as e:
        raise CalibrationError(f"{path}: {e}") from e


NOMINAL_LENGTH = (N_LINES - 1) * NOMINAL_PITCH  # m, the design first-to-last distance
