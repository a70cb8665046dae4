"""The run-out feed-forward (mts_core.control.runout): adaptive cancellation of the ripple
that turns with the shafts, on a toy plant whose answer is known, and closed loop on the
test-bed (core engine), where it is needed and where it must stay off."""

from __future__ import annotations

import math

import pytest
from mts_core.control.config import paper_settings
from mts_core.control.runout import RunoutFeedforward


def _toy(
    turns: float, amp1: float = 0.004, amp2: float = 0.002, creep: float = 0.05, gain: float = 0.2
) -> tuple[float, float]:
    """A sheet whose speed is the command times 1 + amp1 cos(theta1 + 0.7) + amp2 cos(theta2 - 1.1)
    (theta2 falls behind theta1 by the creep); returns the ripple's RMS (relative) over the
    first and the last turn."""
    ff = RunoutFeedforward(limit=0.02, gain=gain)
    d = 0.01  # rad per sample
    errs: list[float] = []
    n = int(turns * 2 * math.pi / d)
    for i in range(n):
        a1 = i * d
        a2 = a1 * (1.0 - creep)
        k = ff.factor(a1, a2)
        e = k * (1.0 + amp1 * math.cos(a1 + 0.7) + amp2 * math.cos(a2 - 1.1)) - 1.0
        ff.observe(a1, a2, e, 6.0)  # (60 mm/s: the gain per radian, under max_rate)
        errs.append(e)
    per_turn = int(2 * math.pi / d)
    first, last = errs[:per_turn], errs[-per_turn:]
    rms = lambda xs: math.sqrt(sum(x * x for x in xs) / len(xs))  # noqa: E731
    return rms(first), rms(last)


def test_the_ripple_of_both_shafts_is_cancelled_within_a_few_dozen_turns() -> None:
    ripple, _ = _toy(1, gain=0.0)  # the ripple of both shafts, 0.45 % peak, not learned
    assert ripple > 0.0025
    first, last = _toy(40)
    assert first < ripple  # the default step learns within the first turn
    assert last < 0.1 * ripple


def test_the_weights_stay_within_the_limit_and_bad_samples_are_ignored() -> None:
    ff = RunoutFeedforward(limit=0.01)
    for i in range(10000):
        ff.observe(i * 0.01, i * 0.01, 0.5, 6.0)  # a huge error: the weights saturate, no further
    assert all(abs(w) <= 0.01 for w in ff.w)
    assert 0.99 - 1e-12 <= ff.factor(0.3, 0.2) <= 1.01 + 1e-12
    w = list(ff.w)
    for bad in ((math.nan, 1.0, 0.1), (1.0, math.inf, 0.1), (101.0, 101.0, math.nan)):
        ff.observe(*bad, 6.0)
    ff.observe(50.0, 50.0, 0.1, 6.0)  # the angle went back (a new run): no step
    ff.observe(50.6, 50.6, 0.1, 6.0)  # ... and forward by more than 0.5 rad (a gap): no step either
    assert ff.w == w
    ff.observe(50.7, 50.7, 0.1, 6.0)  # the next 0.1 rad is a step again
    assert ff.w != w
    assert ff.factor(math.nan, 0.0) == 1.0


def _rms(ff: bool, force: float, speed: float, estimator: str = "fused") -> float:
    from mts_core.experiment import Experiment, run_experiment

    m = run_experiment(
        Experiment(
            controller="fuzzy2" if estimator == "fused" else "fuzzy4",
            profile="testbed",
            estimator=estimator,
            normal_force=force,
            target=speed,
            # the paper's controller with the feed-forward alone (not the fused estimate's
            # other defaults: mts_core.control.config.ESTIMATOR_DEFAULTS)
            controller_params=tuple(sorted({**paper_settings(), "runout_feedforward": ff}.items())),
        )  # fmt: skip
    )
    return float(m["true_steady_rms_pct"])


def test_the_step_per_radian_falls_as_one_over_the_speed_above_max_rate() -> None:
    """g = min(gain, max_rate / omega1): the same error over the same angle moves the weights
    alike at 30 and 60 mm/s (3 and 6 rad/s, under 1.8 / 0.2 = 9 rad/s) and half as far at
    18 rad/s as at 9."""

    def step(rate: float) -> float:
        ff = RunoutFeedforward(limit=0.02, gain=0.2, max_rate=1.8)
        ff.observe(0.0, 0.0, 0.01, rate)
        ff.observe(0.1, 0.1, 0.01, rate)
        return abs(ff.w[0])

    assert step(3.0) == pytest.approx(step(6.0)) == pytest.approx(step(9.0))
    assert step(18.0) == pytest.approx(0.5 * step(9.0))
    assert step(0.0) == pytest.approx(step(3.0))  # no rate: the per-radian gain


def test_on_the_fused_estimate_it_wins_fuzzy4_a_point_at_speed() -> None:
    """0.2 N / 90 mm/s with the driven rollers' high point half a turn from the plant file's
    (2.0 - pi rad): fuzzy4 on the fused estimate with its defaults meets steady <= 0.3 % with the
    feed-forward and misses it without (0.22 / 0.17 % and 0.38 / 0.28 %; 0.27 / 0.20 % and 0.44 /
    0.33 % before the force was fitted by angle, force_by_angle). The nip force's swing is the
    load cells' feed-forward's (force_feedforward): at the plant's own phase that alone meets
    (0.16 / 0.34 %, before the fit), and what is left to this one is the driving roller's
    run-out and what the force's feed-forward misses of the swing. It was written at 0.2 N / 90 mm/s at the plant's phase (0.18 / 0.36 % and 0.25
    / 0.97 %, before the force's feed-forward) and at 0.3 N / 150 mm/s (before the fused fit
    learned the driven roller's inertia); its first claim was fuzzy2's on the paper's settings
    (docs/estimator.md)."""
    from mts_core.experiment import Experiment, run_experiment

    def point(ff: bool) -> tuple[float, float]:
        m = run_experiment(
            Experiment(controller="fuzzy4", profile="testbed", estimator="fused", normal_force=0.2, target=0.09,
                       plant=(("testbed.runout_phase_driven", 2.0 - math.pi),),
                       controller_params=(("runout_feedforward", ff),))
        )  # fmt: skip
        return float(m["true_steady_rms_pct"]), float(m["true_whole_rms_pct"])

    on, off = point(True), point(False)
    assert on[0] <= 0.3 and on[1] <= 0.5, on
    assert off[0] > 0.3, off


def test_on_the_counted_lines_it_is_worse_which_is_why_it_is_off_by_default() -> None:
    """Its phase assumes the fused estimate's lag (0.06 rad of shaft angle); the counted lines
    lag 0.3 s, and fuzzy4 on them gets worse with it (0.37 -> 0.52 % at 0.7 N, 60 mm/s)."""
    assert _rms(True, 0.7, 0.06, "counting") > _rms(False, 0.7, 0.06, "counting")


def test_slip_feedforward_starts_every_law_from_the_slip_maps_roller_speed() -> None:
    """slip_feedforward: the feed-forward is the map's roller speed for the target at the
    adjuster's force (the slipmap law's), for fuzzy2 too; the core loop gives the controller
    the run's force (as the graph's normal_force launch argument does, as slip_map_force): at 0.3 N the map asks
    about 9 % more than the target."""
    from mts_core.control import Controller, ControllerConfig, SheetSample
    from mts_core.control.slipmap import SlipMap
    from mts_core.data import data_file
    from mts_core.simulation.closed_loop import run_closed_loop

    slip_map = SlipMap.load(data_file("slip_map.csv"))
    ctl = Controller(ControllerConfig(controller="fuzzy2", slip_feedforward=True, slip_map_force=0.3))
    _, st = ctl.step(0.0, SheetSample(0.0, 0.06), None)
    assert st.feedforward == pytest.approx(slip_map.roller_speed(0.3, 0.06), abs=1e-12)
    assert st.feedforward > 1.05 * 0.06
    plain = Controller(ControllerConfig(controller="fuzzy2"))
    assert plain.step(0.0, SheetSample(0.0, 0.06), None)[1].feedforward == 0.06
    run = run_closed_loop("slipmap", normal_force=0.3, target=0.06, seconds=0.1, profile="testbed")
    assert run.command[-1] == pytest.approx(
        slip_map.roller_speed(0.3, 0.06), rel=0.01
    )  # not 0.7 N's, 3 % less


def test_a_negative_or_huge_step_is_refused_by_the_controller_naming_the_limit() -> None:
    """A negative step climbs the error instead of descending it: refused wherever a
    configuration is checked (the core's Controller as the node's), naming the setting."""
    from mts_core.control import Controller, ControllerConfig

    for name, bad in (("runout_gain", -0.2), ("runout_gain", 11.0), ("runout_max_rate", -1.0)):
        with pytest.raises(ValueError, match=rf"{name} must be in"):
            Controller(ControllerConfig(**{name: bad}))
