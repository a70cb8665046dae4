"""Slip between the driving roller and the sheet (seed paper, section 3.1: "the slippage is
calculated as the difference of the velocities of the media and the driving roller").

    slip = R1 omega1 - v_sheet   (m/s),   slip_percent = 100 slip / (R1 omega1)   (%)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

STILL_SPEED = 1e-4  # m/s: below this roller surface speed the percentage is reported as 0


@dataclass(frozen=True)
class SlipSample:
    roller_speed: float  # m/s, driving-roller surface speed R1 omega1
    sheet_speed: float  # m/s
    slip: float  # m/s
    slip_percent: float  # %
    valid: bool


def slip(
    roller_speed: float,
    sheet_speed: float,
    sheet_present: bool,
    roller_age: float,
    sheet_age: float,
    max_age: float,
) -> SlipSample:
    """Slip from the latest roller and sheet speeds.

    Args:
        roller_speed, sheet_speed: m/s, positive when feeding.
        sheet_present: the estimator sees the sheet.
        roller_age, sheet_age: s since each input was stamped (at the instant of the output).
        max_age: s, an input older than this is stale (valid = false).
    """
    finite = math.isfinite(roller_speed) and math.isfinite(sheet_speed)
    rs = roller_speed if finite else 0.0
    ss = sheet_speed if finite else 0.0
    s = rs - ss
    pct = 100.0 * s / rs if abs(rs) > STILL_SPEED else 0.0
    valid = finite and sheet_present and 0.0 <= roller_age <= max_age and 0.0 <= sheet_age <= max_age
    return SlipSample(rs, ss, s, pct, valid)
