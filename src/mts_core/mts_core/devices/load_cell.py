"""Load cells: ADC counts to force, the calibration file, tare and span, overload.

Each cell (``left``, ``right``, at the two ends of the driven shaft) is read by an
HX711-class 24-bit ADC. Its force is linear in the counts:

    F = (c - c0) * k        (N)

with c0 the tare offset (counts at zero force) and k the scale (N/count). On the IIO backend
the channel also reports its voltage scale s (mV/count), which changes with the HX711 gain;
a calibration made at scale s_cal is kept valid at another gain by reading the counts as
``c * s / s_cal`` (``adc_scale`` in the file; absent for the sim backend).

The calibration file (YAML)::

    cells:
      left:
        offset: 0.0        # counts at zero force, c0
        scale: 1.0e-6      # N/count, k
        adc_scale: null    # optional: mV/count of the IIO channel when calibrated
      right: {...}

A malformed file raises :class:`CalibrationFileError` naming the file and the line.
Writes are atomic: a temporary file in the same directory, fsync, then rename over the old.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

CELL_NAMES = ("left", "right")
ADC_MIN = -(2**23)  # HX711: 24-bit two's complement
ADC_MAX = 2**23 - 1
MIN_SPAN_COUNTS = 100.0  # a span load must move the reading by at least this many counts
# N per cell: on the rig, a tare whose reading is further than this from the calibration's zero
# is refused unless forced (the nip is loaded: 0.05 N is 7 % of the 0.7 N the rig runs at,
# several times a cell's drift between calibrations)
TARE_LIMIT = 0.05
# a span may set a cell's scale within this factor of the datasheet's, either way: a wrong
# known force (490 N under 0.35 N: 1400x) is refused instead of saved
SPAN_RATIO = 2.0


class CalibrationFileError(ValueError):
    """The calibration file is missing or malformed; the message names file and line."""


@dataclass(frozen=True)
class CellCalibration:
    """Calibration of one cell.

    Attributes:
        offset: counts, reading at zero force (c0).
        scale: N/count (k); non-zero.
        adc_scale: mV/count of the IIO channel when calibrated, or None (sim / unknown).
    """

    offset: float = 0.0
    scale: float = 1.0e-6
    adc_scale: float | None = None

    def force(self, counts: float, adc_scale: float | None = None) -> float:
        """N from ADC counts; ``adc_scale`` (mV/count) is the channel's present scale."""
        if adc_scale is not None and self.adc_scale is not None:
            counts = counts * adc_scale / self.adc_scale
        return (counts - self.offset) * self.scale

    def normalised(self, counts: float, adc_scale: float | None = None) -> float:
        """Counts referred to the calibration's ADC scale (what force() subtracts c0 from)."""
        if adc_scale is not None and self.adc_scale is not None:
            return counts * adc_scale / self.adc_scale
        return counts


def _fail(path: Path, node: yaml.Node | None, message: str) -> CalibrationFileError:
    line = "" if node is None else f":{node.start_mark.line + 1}"
    return CalibrationFileError(f"{path}{line}: {message}")


def _number(path: Path, node: yaml.Node, what: str, allow_null: bool = False) -> float | None:
    if not isinstance(node, yaml.ScalarNode):
        raise _fail(path, node, f"{what} must be a number")
    if allow_null and node.tag == "tag:yaml.org,2002:null":
        return None
    try:
        if node.style is not None:  # quoted: a string, even if it looks like a number
            raise ValueError
        value = float(node.value.replace("_", ""))
    except ValueError:
        raise _fail(path, node, f"{what} must be a number, got {node.value!r}") from None
    if not math.isfinite(value):
        raise _fail(path, node, f"{what} must be finite, got {node.value!r}")
    return value


def load_calibration(path: str | Path, cells: Iterable[str] = CELL_NAMES) -> dict[str, CellCalibration]:
    """Read the calibration file; every name in ``cells`` must be present."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise CalibrationFileError(f"{path}: cannot read calibration file: {e.strerror or e}") from e
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise CalibrationFileError(f"{path}{line}: not valid YAML: {e.problem or e}") from e
    if not isinstance(root, yaml.MappingNode):
        raise _fail(path, root, "expected a mapping with a 'cells' key")
    cells_node: yaml.Node | None = None
    for k, v in root.value:
        if k.value == "cells":
            cells_node = v
        else:
            raise _fail(path, k, f"unknown key {k.value!r} (expected 'cells')")
    if not isinstance(cells_node, yaml.MappingNode):
        raise _fail(path, cells_node or root, "'cells' must map cell names to {offset, scale}")
    result: dict[str, CellCalibration] = {}
    for name_node, cell_node in cells_node.value:
        name = str(name_node.value)
        if name in result:
            raise _fail(path, name_node, f"cell {name!r} appears twice")
        if not isinstance(cell_node, yaml.MappingNode):
            raise _fail(path, cell_node, f"cell {name!r} must be a mapping with offset and scale")
        fields: dict[str, Any] = {}
        for fk, fv in cell_node.value:
            key = str(fk.value)
            if key == "offset":
                fields["offset"] = _number(path, fv, f"{name}.offset (counts)")
            elif key == "scale":
                scale = _number(path, fv, f"{name}.scale (N/count)")
                if scale == 0.0:
                    raise _fail(path, fv, f"{name}.scale must be non-zero (N/count)")
                fields["scale"] = scale
            elif key == "adc_scale":
                adc = _number(path, fv, f"{name}.adc_scale (mV/count)", allow_null=True)
                if adc is not None and adc <= 0.0:
                    raise _fail(path, fv, f"{name}.adc_scale must be > 0 mV/count or null")
                fields["adc_scale"] = adc
            else:
                raise _fail(
                    path, fk, f"unknown key {key!r} in cell {name!r} (expected offset, scale, adc_scale)"
                )
        for required in ("offset", "scale"):
            if required not in fields:
                raise _fail(path, name_node, f"cell {name!r} has no {required}")
        result[name] = CellCalibration(**fields)
    missing = [c for c in cells if c not in result]
    if missing:
        raise _fail(path, cells_node, f"no calibration for cell(s) {', '.join(missing)}")
    return result


HEADER = """\
# Load-cell calibration (load_cell_reader): force F = (counts - offset) * scale.
#   offset: ADC counts at zero force (tare); scale: N/count (span); adc_scale: mV/count of
#   the IIO channel when calibrated (null on the sim backend).
# Written by load_cell_reader's tare and calibrate_span services; hand edits are kept only
# until the next calibration.
"""


def format_calibration(cal: Mapping[str, CellCalibration], header: str = HEADER) -> str:
    lines = [header.rstrip("\n"), "cells:"]
    for name, c in cal.items():
        adc = "null" if c.adc_scale is None else repr(float(c.adc_scale))
        lines += [
            f"  {name}:",
            f"    offset: {float(c.offset)!r}",
            f"    scale: {float(c.scale)!r}",
            f"    adc_scale: {adc}",
        ]
    return "\n".join(lines) + "\n"


def save_calibration(path: str | Path, cal: Mapping[str, CellCalibration], header: str = HEADER) -> Path:
    """Write atomically (temp file + fsync + rename). A symlink is followed, so the file it
    points to is replaced (an install tree linking the source config updates the source).
    Returns the path actually written."""
    target = Path(os.path.realpath(path))
    text = format_calibration(cal, header)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if target.exists():
            os.chmod(tmp, target.stat().st_mode & 0o777)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return target


def tare(cal: CellCalibration, mean_counts: float, adc_scale: float | None = None) -> CellCalibration:
    """New calibration with the offset at ``mean_counts``, the mean reading under zero force.

    ``adc_scale`` (mV/count) is the channel's present scale (IIO); the first calibration on
    a channel records it as the reference, later ones refer the reading to that reference.
    """
    if not math.isfinite(mean_counts):
        raise ValueError(f"tare reading must be finite, got {mean_counts}")
    if adc_scale is not None and cal.adc_scale is None:
        return replace(cal, offset=mean_counts, adc_scale=adc_scale)
    return replace(cal, offset=cal.normalised(mean_counts, adc_scale))


def span(
    cal: CellCalibration, mean_counts: float, known_force: float, adc_scale: float | None = None
) -> CellCalibration:
    """New calibration whose scale makes ``mean_counts`` read ``known_force`` (N > 0)."""
    if not (math.isfinite(known_force) and known_force > 0.0):
        raise ValueError(f"known_force must be > 0 N, got {known_force}")
    counts = cal.normalised(mean_counts, adc_scale)
    delta = counts - cal.offset
    if not math.isfinite(delta) or abs(delta) < MIN_SPAN_COUNTS:
        raise ValueError(
            f"the load moved the reading by {delta:.1f} counts from the tare offset; "
            f"a span needs at least {MIN_SPAN_COUNTS:.0f} counts (is the weight on, is the cell tared?)"
        )
    if adc_scale is not None and cal.adc_scale is None:
        return replace(cal, scale=known_force / delta, adc_scale=adc_scale)
    return replace(cal, scale=known_force / delta)


def tare_refusal(
    cell: str,
    cal: CellCalibration,
    mean_counts: float,
    adc_scale: float | None = None,
    limit: float = TARE_LIMIT,
) -> str:
    """Why a tare of ``cell`` at ``mean_counts`` would set a loaded nip as zero ('' if it would
    not): the present calibration reads it as more than ``limit`` N from zero."""
    implied = cal.force(mean_counts, adc_scale)
    if math.isfinite(implied) and abs(implied) <= limit:
        return ""
    return (
        f"the {cell} cell reads {implied:+.3f} N with the present calibration, more than {limit} N "
        "from its zero: is the nip loaded?"
    )


def span_refusal(
    cell: str, new: CellCalibration, datasheet: CellCalibration, ratio: float = SPAN_RATIO
) -> str:
    """Why a span's new scale for ``cell`` is not to be saved ('' if it may be): it is more than
    ``ratio`` times the datasheet's, or less than 1/``ratio`` of it (or of the other sign)."""
    r = new.scale / datasheet.scale
    if math.isfinite(r) and 1.0 / ratio <= r <= ratio:
        return ""
    return (
        f"the {cell} scale {new.scale:.4e} N/count is {r:.3g} x the datasheet's {datasheet.scale:.4e} "
        f"(allowed {1.0 / ratio:g} x to {ratio:g} x): is the known force right, is the weight on the {cell} cell?"
    )


def valid_adc(counts: int) -> bool:
    """True for a reading inside the 24-bit range (rails included: they mean saturated)."""
    return ADC_MIN <= counts <= ADC_MAX


def saturated(counts: int) -> bool:
    """True at either rail of the 24-bit ADC: the input is out of range."""
    return counts <= ADC_MIN or counts >= ADC_MAX


class Averager:
    """Collects the next ``n`` readings of named cells (for tare and span)."""

    def __init__(self, n: int, cells: Iterable[str]) -> None:
        if n < 1:
            raise ValueError(f"need at least one sample to average, got {n}")
        self.n = n
        self.sums = {c: 0.0 for c in cells}
        self.counts = {c: 0 for c in self.sums}
        self.adc_scale: dict[str, float | None] = {c: None for c in self.sums}

    def add(self, cell: str, counts: float, adc_scale: float | None = None) -> None:
        if cell in self.sums and self.counts[cell] < self.n:
            self.sums[cell] += counts
            self.counts[cell] += 1
            self.adc_scale[cell] = adc_scale

    @property
    def done(self) -> bool:
        return all(v >= self.n for v in self.counts.values())

    def mean(self, cell: str) -> float:
        return self.sums[cell] / self.counts[cell]
