"""The nip force by the shafts' angles (``force_by_angle``, mts_core.control.nipforce): the
fit of the load cells' readings to a first harmonic in each shaft's angle, how it takes a
step of the level (a sheet entering the nip), and the force a controller's step reads with it:
the force where the command acts, where the reading is one of an instant past."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.control import Controller, ControllerConfig, RollerSample, SheetSample
from mts_core.control.nipforce import NipForceFit

K, E1, E2, PH1, PH2 = 1000.0, 38e-6, 38e-6, 0.3, 2.0  # the test-bed's adjuster and run-out


def _force(th1: float, th2: float, level: float = 0.2) -> float:
    return level + K * (E1 * math.cos(th1 + PH1) + E2 * math.cos(th2 + PH2))


def _shafts(t: float, w1: float = 17.0, creep: float = 0.1) -> tuple[float, float]:
    """The shafts' angles at ``t``: the driven one turns slower by the creep (their relative
    angle drifts, so the two harmonics can be told apart)."""
    return w1 * t, w1 * (1.0 - creep) * t


def test_the_fit_learns_both_rollers_harmonics_from_noisy_readings() -> None:
    """80 Hz readings with the HX711's 1.5 mN of noise, 2 s at 150 mm/s: the force anywhere
    on the two angles within 2 mN of the truth (its swing is 76 mN)."""
    rng = np.random.default_rng(0)
    fit = NipForceFit()
    for i in range(160):
        th1, th2 = _shafts(i / 80.0)
        fit.update(_force(th1, th2) + rng.normal(0.0, 1.5e-3), th1, th2)
    a1, a2 = fit.amplitudes
    assert a1 == pytest.approx(K * E1, abs=2e-3) and a2 == pytest.approx(K * E2, abs=2e-3)
    grid = np.linspace(0.0, 2.0 * math.pi, 9)
    worst = max(abs(fit.force(p, q) - _force(p, q)) for p in grid for q in grid)
    assert worst < 2e-3, worst
    assert fit.steps == 0


def test_a_sheet_entering_the_nip_is_a_step_of_the_level_not_the_ripple() -> None:
    """The spring's force drops by k t while no sheet (t = 0.1 mm) is in the nip: 0.1 N, then
    the sheet enters. The step is taken at once, and the harmonics learned before it stay."""
    fit = NipForceFit()
    n = 0
    for i in range(120):
        th1, th2 = _shafts(i / 80.0)
        fit.update(_force(th1, th2, level=0.1), th1, th2)
        n += 1
    before = fit.amplitudes
    th1, th2 = _shafts(n / 80.0)
    fit.update(_force(th1, th2), th1, th2)
    assert fit.steps == 1
    th1, th2 = _shafts((n + 1) / 80.0)
    assert fit.force(th1, th2) == pytest.approx(_force(th1, th2), abs=1e-3)  # the next instant's
    assert fit.amplitudes == pytest.approx(before, abs=1e-3)


def test_a_step_while_the_two_harmonics_are_still_one_does_not_make_the_fit_sure_of_them() -> None:
    """A first sheet from rest: the shafts start together (their relative angle has not
    drifted, so the readings say only the harmonics' sum), and the sheet enters a few readings
    in. Forgetting the level's correlations at the step (what the first version did) kept
    what those readings said of level and harmonics together as certainty in the harmonics:
    the gate then took the real ripple for steps, over and over, and the fit never learned
    (185 steps in a 0.2 N / 150 mm/s run, fuzzy4 at 0.51 % steady RMS). Kept, the fit
    converges once the angles part."""
    rng = np.random.default_rng(1)
    fit = NipForceFit()
    th1 = th2 = 0.0
    for i in range(1, 200):
        # from rest to 17 rad/s over the first 8 readings; the driven roller behind by its creep
        # (30 % on the first turn, 10 % after); both rollers' high points near the start angle
        d1 = 0.21 * min(1.0, i / 8.0)
        th1, th2 = th1 + d1, th2 + d1 * (0.7 if th1 < 2.0 * math.pi else 0.9)
        level = 0.1 if i < 4 else 0.2
        f = level + K * (E1 * math.cos(th1) + E2 * math.cos(th2 - 0.1)) + rng.normal(0.0, 1.5e-3)
        fit.update(f, th1, th2)
    assert fit.steps == 1, fit.steps
    grid = np.linspace(0.0, 2.0 * math.pi, 9)
    true = lambda p, q: 0.2 + K * (E1 * math.cos(p) + E2 * math.cos(q - 0.1))  # noqa: E731
    worst = max(abs(fit.force(p, q) - true(p, q)) for p in grid for q in grid)
    assert worst < 3e-3, worst


def _ctl(by_angle: bool) -> Controller:
    return Controller(
        ControllerConfig(
            controller="fuzzy4",
            slip_feedforward=True,
            force_feedforward=True,
            force_by_angle=by_angle,
            slip_map_force=0.2,
            target_speed=0.15,
        )  # fmt: skip
    )


def _drive(ctl: Controller, seconds: float) -> list[tuple[float, float]]:
    """500 Hz steps with roller samples of the shafts' angles and an 80 Hz reading each 12.5 ms
    (the simulated rig's timing): (the force the step read, the true force half a period
    ahead, where its command acts)."""
    w1, w2 = 17.0, 15.3
    out = []
    next_conv = 0.0
    for k in range(1, int(seconds / 0.002) + 1):
        t = k * 0.002
        while next_conv <= t - 1e-12:  # the conversions of the period, sent with the sample
            ctl.observe_force(next_conv, _force(w1 * next_conv, w2 * next_conv))
            next_conv += 1.0 / 80.0
        rollers = RollerSample(t, w1 * 0.01, w2 * 0.01, w1 * t, w2 * t)
        ctl.step(t, SheetSample(t, 0.15), rollers)
        out.append((ctl.nip_force, _force(w1 * (t + 0.001), w2 * (t + 0.001))))
    return out


def test_a_step_reads_the_force_where_its_command_acts_not_the_newest_reading() -> None:
    """The readings a step may use are 2-15 ms old (stamped before the previous step, at
    80 Hz): at 2.7 Hz that is up to 0.25 rad of the ripple. With the fit, the force a step reads
    is the one half a period ahead, to a fraction of the swing; without, the reading's age."""
    late = _drive(_ctl(True), 3.0)[-500:]
    err_fit = max(abs(a - b) for a, b in late)
    plain = _drive(_ctl(False), 3.0)[-500:]
    err_plain = max(abs(a - b) for a, b in plain)
    assert err_fit < 1e-3, err_fit
    assert err_plain > 10e-3, err_plain  # a quarter of the 38 mN amplitude's slope, and more


def test_on_the_test_bed_it_wins_fuzzy4_a_light_point_at_speed() -> None:
    """0.2 N / 120 mm/s, the driven roller's high point two thirds of a turn from the plant
    file's (2.0 - 4 pi / 3 rad), seed 2: fuzzy4 on the fused estimate with its defaults meets
    both bars (0.18 / 0.28 % steady / whole when this test was written) and without the fit,
    the newest reading as it is, misses the steady one (0.33 / 0.38 %): at speed the reading's
    age is a fraction of a radian of the force's ripple. (Written at 0.2 N / 150 mm/s, phase
    2 - pi / 3, seed 0: 0.22 / 0.30 against 0.39 / 0.38 %. With the run-out feed-forward's
    slower learning of the fused defaults, runout_max_rate 0.9, that point meets either way,
    0.15 / 0.22 % without the fit; over 6 phases the fit is still 25 of 30 points against 22.)"""
    from mts_core.experiment import Experiment, run_experiment

    def point(by_angle: bool) -> tuple[float, float]:
        m = run_experiment(
            Experiment(controller="fuzzy4", profile="testbed", estimator="fused", normal_force=0.2, target=0.12,
                       seed=2, plant=(("testbed.runout_phase_driven", 2.0 - 4.0 * math.pi / 3.0),),
                       controller_params=(("force_by_angle", by_angle),))
        )  # fmt: skip
        return float(m["true_steady_rms_pct"]), float(m["true_whole_rms_pct"])

    on, off = point(True), point(False)
    assert on[0] <= 0.3 and on[1] <= 0.5, on
    assert off[0] > 0.3, off


def _drive_at(ctl: Controller, seconds: float, rate: float, first: bool = True) -> list[tuple[float, float]]:
    """As _drive, readings at ``rate`` Hz; ``first``: a reading is sent before the step of its
    sample (else after it: the graph's other order)."""
    w1, w2 = 17.0, 15.3
    out = []
    next_conv = 0.0
    for k in range(1, int(seconds / 0.002) + 1):
        t = k * 0.002
        late = []
        while next_conv <= t - 1e-12:
            late.append((next_conv, _force(w1 * next_conv, w2 * next_conv)))
            next_conv += 1.0 / rate
        if first:
            for r in late:
                ctl.observe_force(*r)
        ctl.step(t, SheetSample(t, 0.15), RollerSample(t, w1 * 0.01, w2 * 0.01, w1 * t, w2 * t))
        if not first:
            for r in late:
                ctl.observe_force(*r)
        out.append((ctl.nip_force, _force(w1 * (t + 0.001), w2 * (t + 0.001))))
    return out


def test_a_slow_converter_s_reading_is_read_through_the_fit_until_the_next() -> None:
    """An HX711 at 10 Hz: a reading stays the newest for 100 ms, far longer than the roller
    samples its angles were interpolated between are kept; every step till the next reads the
    fit's force where its command acts (the first version went back to the reading as it is
    once its angles were no longer kept: 360 of 500 steps, up to 75 mN off)."""
    late = _drive_at(_ctl(True), 5.0, 10.0)[-500:]
    assert max(abs(a - b) for a, b in late) < 2e-3


def test_the_fit_is_the_same_whatever_the_order_a_reading_and_its_sample_arrive_in() -> None:
    """In the graph a conversion of a sample's period may reach the controller before or after
    that sample's sheet state: the fit takes a reading only from a step after it, so the force
    every step reads is the same either way (the core loop is the lockstep graph's twin)."""
    a = _drive_at(_ctl(True), 1.0, 80.0, first=True)
    b = _drive_at(_ctl(True), 1.0, 80.0, first=False)
    np.testing.assert_array_equal([x for x, _ in a], [x for x, _ in b])  # (the first step's nan too)


def test_turned_on_mid_run_it_reads_the_reading_until_the_fit_has_taken_one() -> None:
    """force_by_angle turned on between a reading and the step that reads it: that reading
    never went to the fit, so the step reads it as it is (the first version read the empty
    fit's 0 N, clamped to half the setting and warned of as an untared cell)."""
    from dataclasses import replace

    ctl = _ctl(False)
    t = 0.002
    ctl.step(t, SheetSample(t, 0.15), RollerSample(t, 0.17, 0.153, 0.034, 0.0306))
    ctl.observe_force(0.004, 0.21)  # on the next sample's instant: read two steps on
    ctl.reconfigure(replace(ctl.config, force_by_angle=True))
    for t in (0.004, 0.006, 0.008):
        ctl.step(t, SheetSample(t, 0.15), RollerSample(t, 0.17, 0.153, 17.0 * t, 15.3 * t))
    assert ctl.nip_force == 0.21 and ctl.force_clamped == 0
