"""``driven_creep_time``: the driven roller's error a law reads (fuzzy4's ed) taken against the
creep the roller is learned to run behind the sheet by, instead of the target alone.

The driven roller is turned by the sheet and lags it by its drag's creep (3.9 % at 0.7 N, about
8 % at 0.3 N on the test-bed). Read as target - v_driven, that lag looks like a slow sheet: at
0.3 N, 120 mm/s it is 9-10 mm/s, past fuzzy4's ed[Z] (5 mm/s), and ed[PB] holds the sheet
fast by about 1.3 % (docs/fuzzy.md, "fuzzy4 on the fused estimate")."""

from __future__ import annotations

import pytest
from mts_core.control import Controller, ControllerConfig, RollerSample, SheetSample

from tests.core.points import fuzzy4_fused


def _driven_error(
    creep_time: float,
    steps: int,
    creep: float = 0.08,
    v: float = 0.12,
    then: float | None = None,
    after: int = 0,
) -> float:
    """The ed fuzzy4 reads after ``steps`` samples of a driven roller creeping ``creep`` behind a
    sheet on target, and (``then``) ``after`` more at that creep."""
    ctl = Controller(ControllerConfig(controller="fuzzy4", target_speed=v, driven_creep_time=creep_time))
    ed = 0.0
    for i in range(steps + after):
        t = 0.002 * i
        c = creep if i < steps or then is None else then
        _, st = ctl.step(t, SheetSample(t, v), RollerSample(t, v, v * (1.0 - c)))
        ed = st.inputs[st.input_names.index("ed")]
    return ed


def test_off_by_default_the_law_reads_the_paper_s_target_minus_the_driven_speed() -> None:
    assert ControllerConfig().driven_creep_time == 0.0
    assert _driven_error(0.0, 2000) == pytest.approx(0.08 * 0.12, rel=1e-9)


def test_on_the_steady_creep_is_learned_and_not_read_as_a_slow_sheet() -> None:
    """A sheet on target whose driven roller creeps 8 %: after 5 time constants the law reads
    the driven roller on target (the paper's input reads 9.6 mm/s)."""
    assert abs(_driven_error(0.2, 500)) < 0.01 * 0.08 * 0.12
    # until a time constant's worth is seen the creep is the running mean of what was: a
    # first sheet's creep is read from its first samples (started from 0, the law read a 10 %
    # creep at 0.2 N as a slow sheet for a second, and drove it 1-2 % fast)
    assert abs(_driven_error(1.0, 10)) < 0.01 * 0.08 * 0.12
    # a change after that is followed over the time constant: 8 % for 2 s, then 4 % for 0.69 s
    half = _driven_error(1.0, 1000, then=0.04, after=347)
    assert 0.3 * 0.04 * 0.12 < -half < 0.7 * 0.04 * 0.12


def test_a_stalled_driven_roller_is_not_learned_as_its_creep() -> None:
    """A creep beyond MAX_DRIVEN_CREEP is not learned from: a driven roller at rest is far below
    target, which the law must still see."""
    ctl = Controller(ControllerConfig(controller="fuzzy4", target_speed=0.06, driven_creep_time=0.1))
    for i in range(2000):
        t = 0.002 * i
        _, st = ctl.step(t, SheetSample(t, 0.06), RollerSample(t, 0.06, 0.0))
    assert ctl.driven_creep == 0.0  # no speed, nothing learned
    assert st.inputs[st.input_names.index("ed")] == pytest.approx(0.06)
    # a driven roller slipping at half the sheet's speed (a creep of 50 %), or a sheet far below
    # its target (stuck at a light nip): nothing learned, not even the bound
    for sheet, driven in ((0.06, 0.03), (0.02, 0.019)):
        ctl = Controller(ControllerConfig(controller="fuzzy4", target_speed=0.06, driven_creep_time=0.1))
        for i in range(500):
            t = 0.002 * i
            ctl.step(t, SheetSample(t, sheet), RollerSample(t, 0.06, driven))
        assert ctl.driven_creep == 0.0, (sheet, driven)
    assert ControllerConfig(driven_creep_time=-1.0).check() is not None


def _point(force: float, speed: float, creep_time: float) -> tuple[float, float]:
    # scheduled, as the fused estimate's defaults are (unscheduled, as when the figures were
    # first measured, 0.5 N / 150 mm/s reads 0.33 / 0.43 % since the run-out feed-forward
    # learns at 0.12 per rad there: docs/estimator.md)
    return fuzzy4_fused(
        force, speed, driven_creep_time=creep_time, runout_feedforward=True, slip_feedforward=True,
        gain_schedule="slip_map_speed",
    )  # fmt: skip


@pytest.mark.parametrize(("force", "speed"), [(0.3, 0.12), (0.5, 0.15)])
def test_fuzzy4_on_the_fused_estimate_meets_the_bars_where_the_absolute_error_held_it_off(
    force: float, speed: float
) -> None:
    """fuzzy4, fused, run-out and slip-map feed-forward, the gain scheduled, seed 0: without it
    the driven roller's creep holds the sheet off target (0.3 N, 120 mm/s: 1.74 / 1.74 %; 0.5 N,
    150 mm/s: 1.59 / 1.52 %); with it (1 s) both meet steady <= 0.3 % and whole sheet <= 0.5 %
    (0.11 / 0.20 %, 0.21 / 0.41 %; figures of this version of the test)."""
    off = _point(force, speed, 0.0)
    on = _point(force, speed, 1.0)
    assert off[0] > 0.3 or off[1] > 0.5, off
    assert on[0] <= 0.3 and on[1] <= 0.5, on
