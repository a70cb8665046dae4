"""Stepper logic (mts_core.devices.stepper): conversion, ramp, limits, watchdog, e-stop."""

from __future__ import annotations

import math

import pytest
from mts_core.devices.stepper import StepperGeometry, StepperLogic, ramp

RIG = StepperGeometry(roller_radius=0.010, full_steps_per_rev=200, microsteps=16)


def run_until(logic: StepperLogic, t0: float, t1: float, dt: float = 0.002) -> list[tuple[float, object]]:
    out = []
    n = int(round((t1 - t0) / dt))
    for i in range(1, n + 1):
        t = t0 + i * dt
        out.append((t, logic.update(t)))
    return out


def test_step_rate_of_60_mm_per_s_is_v_over_2_pi_r_times_3200():
    # 0.06 / (2 pi 0.01) rev/s x 3200 microsteps/rev = 3055.77 microsteps/s
    assert RIG.step_rate(0.06) == pytest.approx(0.06 / (2 * math.pi * 0.01) * 3200, rel=1e-12)
    assert RIG.step_rate(0.06) == pytest.approx(3055.775, abs=1e-3)
    assert RIG.speed(RIG.step_rate(-0.03)) == pytest.approx(-0.03, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"roller_radius": 0.0},
        {"roller_radius": -0.01},
        {"full_steps_per_rev": 0},
        {"microsteps": -16},
        {"microsteps": 12},
    ],
)
def test_bad_geometry_is_refused_naming_the_parameter(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        StepperGeometry(**kwargs)


def test_ramp_moves_by_at_most_accel_times_dt():
    assert ramp(0.0, 0.06, 2.0, 0.002) == pytest.approx(0.004)
    assert ramp(0.05, 0.06, 2.0, 0.01) == pytest.approx(0.06)
    assert ramp(0.06, -0.06, 2.0, 0.002) == pytest.approx(0.056)


def test_command_is_reached_after_v_over_a_seconds():
    logic = StepperLogic(RIG, accel_limit=2.0, max_speed=0.3)
    logic.reset(0.0)
    logic.command(0.06, 0.0)
    states = []
    for i in range(1, 20):
        logic.command(0.06, i * 0.002)
        states.append(logic.update(i * 0.002))
    # 0.06 m/s at 2 m/s^2 takes 30 ms = 15 steps of 2 ms
    assert states[13].speed == pytest.approx(0.056)
    assert states[14].speed == pytest.approx(0.06)
    assert states[-1].step_rate == pytest.approx(RIG.step_rate(0.06), rel=1e-12)
    assert all(s.enabled for s in states)


def test_command_is_clipped_to_max_speed_in_both_directions_where_reverse_is_allowed():
    logic = StepperLogic(RIG, accel_limit=1000.0, max_speed=0.3, allow_reverse=True)
    logic.reset(0.0)
    logic.command(1.0, 0.0)
    assert logic.last_clip == "max_speed"
    assert logic.update(0.01).speed == pytest.approx(0.3)
    logic.command(-1.0, 0.01)
    assert logic.last_clip == "max_speed"
    s = logic.update(0.02)
    assert s.speed == pytest.approx(-0.3)
    assert s.step_rate < 0
    logic.command(-0.1, 0.02)
    assert logic.last_clip == ""


def test_reverse_is_clipped_to_zero_unless_allowed():
    logic = StepperLogic(RIG, accel_limit=1000.0, max_speed=0.3)
    logic.reset(0.0)
    logic.command(-0.06, 0.0)
    assert logic.last_clip == "reverse"
    s = logic.update(0.01)
    assert (s.speed, s.step_rate, s.enabled) == (0.0, 0.0, True)
    logic.command(0.06, 0.01)
    assert logic.last_clip == ""


def test_enable_after_a_watchdog_stop_starts_from_zero_and_the_watchdog_stops_it_again():
    logic = StepperLogic(RIG, accel_limit=2.0, command_timeout=0.1)
    logic.reset(0.0)
    t = 0.0
    for _ in range(50):
        logic.command(0.06, t)
        logic.update(t)
        t += 0.002
    out = run_until(logic, t, t + 0.3)
    assert not out[-1][1].enabled and logic.watchdog_tripped
    t_en = out[-1][0]
    logic.set_enabled(True, t_en)  # nobody commands after this
    out = run_until(logic, t_en, t_en + 1.0)
    assert all(s.speed == 0.0 and s.step_rate == 0.0 for _, s in out), "moved without a command"
    off = next(tt for tt, s in out if not s.enabled)
    assert off - t_en == pytest.approx(0.1, abs=0.0041)  # armed at the enable
    assert out[-1][1].reason == "watchdog" and logic.watchdog_trips == 2


def test_activation_keeps_a_latched_estop():
    logic = StepperLogic(RIG)
    logic.reset(0.0)
    logic.estop()
    logic.reset(1.0)  # deactivate + activate
    logic.command(0.06, 1.0)
    assert logic.update(1.01).reason == "estop"
    logic.set_enabled(True, 1.02)
    logic.command(0.06, 1.03)
    assert logic.update(1.04).enabled


def test_the_backstop_trip_disables_at_once_and_a_command_clears_it():
    logic = StepperLogic(RIG, accel_limit=2.0)
    logic.reset(0.0)
    for k in range(30):
        logic.command(0.06, 0.002 * k)
        logic.update(0.002 * k)
    logic.trip()
    s = logic.update(0.06)
    assert (s.enabled, s.step_rate, s.reason) == (False, 0.0, "watchdog")
    assert logic.watchdog_trips == 1
    logic.command(0.06, 0.062)
    assert logic.update(0.064).enabled


def test_non_finite_command_is_refused_and_target_kept():
    logic = StepperLogic(RIG)
    logic.reset(0.0)
    assert logic.command(0.05, 0.0)
    assert not logic.command(math.nan, 0.001)
    assert not logic.command(math.inf, 0.001)
    assert logic.target == 0.05


def test_before_the_first_command_the_output_holds_enabled_at_zero():
    logic = StepperLogic(RIG, command_timeout=0.1)
    logic.reset(0.0)
    s = logic.update(1.0)
    assert (s.enabled, s.step_rate, s.reason) == (True, 0.0, "holding")


def test_watchdog_ramps_to_zero_then_disables_and_a_new_command_resumes():
    logic = StepperLogic(RIG, accel_limit=2.0, command_timeout=0.1)
    logic.reset(0.0)
    t = 0.0
    for _ in range(50):  # 100 ms at 500 Hz: up to speed
        logic.command(0.06, t)
        logic.update(t)
        t += 0.002
    last_cmd = t - 0.002
    out = run_until(logic, t - 0.002, t + 0.3)
    # still running until the 100 ms timeout expires
    assert all(s.speed == pytest.approx(0.06) for tt, s in out if tt - last_cmd <= 0.1)
    off = next(tt for tt, s in out if not s.enabled)
    zero = next(tt for tt, s in out if s.step_rate == 0.0)
    # timeout 100 ms + ramp 0.06 / 2 = 30 ms, on a 2 ms tick
    assert off - last_cmd == pytest.approx(0.13, abs=0.0041)
    assert zero <= off
    assert logic.watchdog_tripped and logic.watchdog_trips == 1
    end = out[-1][0]
    logic.command(0.06, end + 0.002)
    s = logic.update(end + 0.004)
    assert s.enabled and s.speed == pytest.approx(0.008)  # from rest, 4 ms at 2 m/s^2
    assert not logic.watchdog_tripped


def test_estop_disables_at_once_and_latches_until_enable():
    logic = StepperLogic(RIG, accel_limit=2.0)
    logic.reset(0.0)
    logic.command(0.06, 0.0)
    logic.update(0.05)
    logic.estop()
    s = logic.update(0.052)
    assert (s.enabled, s.step_rate, s.reason) == (False, 0.0, "estop")
    logic.command(0.06, 0.054)
    assert not logic.update(0.056).enabled  # latched: commands do not clear it
    logic.set_enabled(True, 0.057)
    logic.command(0.06, 0.058)
    s = logic.update(0.060)
    assert s.enabled and s.speed == pytest.approx(0.008)  # ramps up again from rest (4 ms at 2 m/s^2)


def test_disable_ramps_to_stop_then_turns_the_output_off():
    logic = StepperLogic(RIG, accel_limit=2.0)
    logic.reset(0.0)
    logic.command(0.06, 0.0)
    for k in range(1, 26):  # 50 ms: at speed
        logic.update(0.002 * k)
    logic.set_enabled(False, 0.05)
    s = logic.update(0.06)  # 10 ms later: 20 mm/s less
    assert s.enabled and s.speed == pytest.approx(0.04)
    s = logic.update(0.07)
    assert s.enabled and s.speed == pytest.approx(0.02)
    s = logic.update(0.08)
    assert (s.enabled, s.step_rate, s.reason) == (False, 0.0, "disabled")
    logic.command(0.06, 0.09)
    assert not logic.update(0.1).enabled


def test_a_long_gap_ramps_at_most_max_dt():
    logic = StepperLogic(RIG, accel_limit=2.0, max_dt=0.01)
    logic.reset(0.0)
    logic.command(0.06, 5.0)
    assert logic.update(5.0).speed == pytest.approx(0.02)


def test_time_going_backwards_never_ramps():
    logic = StepperLogic(RIG, accel_limit=2.0)
    logic.reset(1.0)
    logic.command(0.06, 1.0)
    assert logic.update(0.5).speed == 0.0
    assert logic.update(1.002).speed == pytest.approx(0.004)


def test_the_ramp_is_the_same_on_float_sample_times_and_on_the_graph_s_nanoseconds() -> None:
    """The core loop's sample times are float sums of the period, the graph's integer ns over
    1e9: their last bits differ, and the ramp summed the difference into step rates 4.5e-13
    apart from 20 ms on (which a sheet entering a light nip made runs 8e-3 % of steady RMS
    apart, 0.2 N / 150 mm/s). The ramp's interval is taken to the nanosecond: the same rates."""
    core, graph = StepperLogic(StepperGeometry()), StepperLogic(StepperGeometry())
    t = 0.0
    for k in range(1, 400):
        t += 0.002  # the core loop's time
        tg = (k * 2_000_000) * 1e-9  # the graph's: the stamp's ns as the node reads them
        core.command(0.15, t)
        graph.command(0.15, tg)
        assert core.update(t).step_rate == graph.update(tg).step_rate, k
