"""``gain_schedule``: every law's action scaled from the point its gains were tuned at (0.7 N,
60 mm/s) to the local one, by the slip map's loop gain d(sheet speed)/d(roller speed) and/or
the target speed over 60 mm/s (the same action per radian the shafts turn; docs/fuzzy.md,
"Gain scheduling")."""

from __future__ import annotations

import pytest
from mts_core.control import Controller, ControllerConfig, RollerSample, SheetSample
from mts_core.control.config import GAIN_SCHEDULES, GAIN_TUNED_FORCE, GAIN_TUNED_SPEED
from mts_core.control.slipmap import SlipMap
from mts_core.data import data_file

from tests.core.points import fuzzy4_fused


def _map() -> SlipMap:
    return SlipMap.load(data_file("slip_map.csv"))


def test_the_shipped_map_s_loop_gain_falls_with_speed_and_with_a_lighter_nip() -> None:
    """The nip's static gain is 1 - slip - v d(slip)/dv: below 1 by the creep (3-13 % on the
    test-bed) and falling as the slip grows. Measured on the shipped map: 0.935 at 0.7 N,
    60 mm/s; 0.874 at 0.3 N, 150 mm/s; within 0.005 of a secant read off the rows by hand."""
    m = _map()
    ref = m.plant_gain(GAIN_TUNED_FORCE, GAIN_TUNED_SPEED)
    assert ref == pytest.approx(0.935, abs=0.005)
    assert (
        m.plant_gain(0.3, 0.15) < m.plant_gain(0.3, 0.06) < m.plant_gain(0.7, 0.06) < m.plant_gain(1.0, 0.06)
    )
    # from 0.3 N up the gain differs from the tuned point's by at most 7 %: the map alone
    # cannot make a law much hotter or colder there
    for f in (0.3, 0.5, 0.7, 1.0):
        for v in (0.03, 0.06, 0.09, 0.12, 0.15):
            assert 0.93 < ref / m.plant_gain(f, v) < 1.08, (f, v)


def test_none_by_default_and_one_at_the_tuned_point() -> None:
    assert ControllerConfig().gain_schedule == "none"
    assert Controller(ControllerConfig(target_speed=0.15, slip_map_force=0.3)).gain_scale(0.15) == 1.0
    for g in GAIN_SCHEDULES:
        ctl = Controller(ControllerConfig(gain_schedule=g, target_speed=0.06, slip_map_force=0.7))
        assert ctl.gain_scale(0.06) == pytest.approx(1.0, abs=1e-12), g


def test_each_factor_and_the_limit() -> None:
    m = _map()
    k_map = m.plant_gain(0.7, 0.06) / m.plant_gain(0.3, 0.15)

    def scale(g: str, limit: float = 4.0) -> float:
        cfg = ControllerConfig(
            gain_schedule=g, target_speed=0.15, slip_map_force=0.3, gain_schedule_limit=limit
        )
        return Controller(cfg).gain_scale(0.15)

    assert scale("slip_map") == pytest.approx(k_map, rel=1e-12)
    assert scale("speed") == pytest.approx(2.5, rel=1e-12)
    assert scale("slip_map_speed") == pytest.approx(2.5 * k_map, rel=1e-12)
    assert scale("slip_map_speed", limit=2.0) == 2.0


@pytest.mark.parametrize("law", ["pi", "fuzzy2", "fuzzy4", "slipmap"])
def test_every_law_s_action_is_scaled(law: str) -> None:
    """One step on the same 1 mm/s error at 120 mm/s: the trim each law proposes is twice
    (the speed factor, 0.12 / 0.06) what it is unscheduled."""

    def trim(g: str) -> float:
        ctl = Controller(ControllerConfig(controller=law, target_speed=0.12, gain_schedule=g))
        _, st = ctl.step(0.0, SheetSample(0.0, 0.119), RollerSample(0.0, 0.12, 0.119))
        return st.trim

    assert trim("none") != 0.0
    assert trim("speed") == pytest.approx(2.0 * trim("none"), rel=1e-9)


def test_bad_values_are_refused_naming_the_limit() -> None:
    assert "one of none, slip_map, speed, slip_map_speed" in (
        ControllerConfig(gain_schedule="on").check() or ""
    )
    for bad in (0.5, 11.0, float("nan")):
        reason = ControllerConfig(gain_schedule_limit=bad).check() or ""
        assert "gain_schedule_limit" in reason, bad
    assert "[1, 10]" in (ControllerConfig(gain_schedule_limit=0.5).check() or "")
    with pytest.raises(ValueError, match="gain_schedule"):
        Controller(ControllerConfig(gain_schedule="fast"))


def _point(force: float, speed: float, schedule: str) -> tuple[float, float]:
    return fuzzy4_fused(force, speed, driven_creep_time=1.0, gain_schedule=schedule, runout_feedforward=True,
                        slip_feedforward=True)  # fmt: skip


def test_fuzzy4_on_the_fused_estimate_meets_the_bars_at_0_3_n_150_mm_s_with_the_schedule() -> None:
    """fuzzy4, fused, run-out and slip-map feed-forward, driven_creep_time 1 s, seed 0, a point
    the best configuration misses unscheduled: 0.34 / 0.52 % (steady / whole sheet when this
    test was written), with slip_map_speed 0.19 / 0.31 %: the law was too cold for a
    disturbance and an estimate's lag that are fixed in shaft angle, not in time. (The test
    was written here first, 0.33 / 0.54 -> 0.18 / 0.40 %; it moved to 0.2 N / 90 mm/s when
    the fit's driving-shaft harmonic made this point meet unscheduled, 0.29 / 0.48 %, and came
    back when the fit learned the driven roller's inertia, with which this point misses
    unscheduled again and 0.2 N / 90 mm/s meets unscheduled: 0.24 / 0.43 %.)"""
    off = _point(0.3, 0.15, "none")
    on = _point(0.3, 0.15, "slip_map_speed")
    assert off[0] > 0.3 or off[1] > 0.5, off
    assert on[0] <= 0.3 and on[1] <= 0.5, on
