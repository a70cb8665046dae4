"""Slip = driving-roller surface speed - sheet speed, also in % of the roller speed."""

from __future__ import annotations

import math

import pytest
from mts_core.estimation.slip import slip


def test_slip_and_percent() -> None:
    s = slip(0.060, 0.0582, True, 0.001, 0.0, 0.05)
    assert s.slip == pytest.approx(0.0018, abs=1e-12)
    assert s.slip_percent == pytest.approx(3.0, abs=1e-9)
    assert s.valid


def test_still_roller_gives_zero_percent() -> None:
    assert slip(0.0, 0.0, True, 0.0, 0.0, 0.05).slip_percent == 0.0


@pytest.mark.parametrize(
    ("present", "roller_age", "speed"),
    [(False, 0.0, 0.06), (True, 0.2, 0.06), (True, 0.0, math.nan)],
)
def test_invalid_when_sheet_absent_stale_or_not_finite(
    present: bool, roller_age: float, speed: float
) -> None:
    assert not slip(speed, 0.059, present, roller_age, 0.0, 0.05).valid
