"""Controller laws (ROS-free): feedforward + trim, limits, stale input, zero steady-state error."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mts_core.control import Controller, ControllerConfig, RollerSample, SheetSample

from tests.graph import CORE_DATA

T = 0.002


def _run(kind: str, slip: float = 0.03, seconds: float = 3.0, **kw: float) -> tuple[Controller, list[float]]:
    """Toy plant: sheet speed = (1 - slip) * roller speed, roller = last command (one-step lag)."""
    c = Controller(ControllerConfig(controller=kind, **kw))
    cmd = 0.06
    v_prev = 0.0
    speeds = []
    for k in range(int(seconds / T)):
        t = k * T
        v = (1.0 - slip) * cmd
        a = (v - v_prev) / T if k else 0.0
        v_prev = v
        cmd, _ = c.step(t, SheetSample(t, v, a, True), RollerSample(t, cmd, v))
        speeds.append(v)
    return c, speeds


def test_open_loop_commands_the_target_and_leaves_the_slip() -> None:
    _, v = _run("open_loop")
    assert v[-1] == pytest.approx(0.06 * 0.97, rel=1e-9)


@pytest.mark.parametrize("kind", ["fuzzy2", "fuzzy4", "pi"])
def test_closed_loop_laws_remove_a_constant_slip(kind: str) -> None:
    _, v = _run(kind)
    mean_last = sum(v[-250:]) / 250
    assert abs(mean_last - 0.06) / 0.06 < 0.001  # well inside 0.5 %


def test_saturation_clips_and_flags() -> None:
    c = Controller(ControllerConfig(controller="pi", target_speed=0.06, max_speed=0.061, kp=5.0))
    cmd, st = c.step(0.0, SheetSample(0.0, 0.03), None)
    assert cmd == pytest.approx(0.061) and st.saturated


@pytest.mark.parametrize("kind", ["fuzzy2", "fuzzy4", "pi"])
@pytest.mark.parametrize("tolerance", [0.010, 1.0], ids=["anti_windup", "ablation"])
def test_a_drive_that_does_not_follow_its_command_winds_nothing_up(kind: str, tolerance: float) -> None:
    """Issue 26 item 12: a paused or stopped drive. The toy plant runs 1 s at its slip, then
    the drive stops following (the roller coasts to 0 in 0.1 s while the commands go on) for
    1 s: the sheet slows, the error grows. The trim may not learn it (the roller is further
    than tracking_tolerance from the command); with the tolerance at 1 m/s (the ablation)
    it winds up to its limit. What is learned: the fuzzy laws' trim (they integrate a trim
    rate), PI's integrator (its proportional part follows the error and learns nothing)."""

    def learned(c: Controller) -> float:
        return c.state.integral if kind == "pi" else c.state.trim

    c = Controller(ControllerConfig(controller=kind, tracking_tolerance=tolerance))
    cmd, roller, v_prev = 0.06, 0.06, 0.0
    for k in range(int(2.0 / T)):
        t = k * T
        following = t < 1.0
        roller = cmd if following else max(0.0, roller - 0.6 * T)  # coasting at 0.6 m/s^2
        v = 0.97 * roller
        a = (v - v_prev) / T if k else 0.0
        v_prev = v
        if k == int(1.0 / T):
            before = learned(c)
        cmd, _ = c.step(t, SheetSample(t, v, a, True), RollerSample(t, roller, v))
    grown = learned(c) - before
    if tolerance < 1.0:
        # only while the roller was still within 10 mm/s of the command (17 ms of coasting)
        assert grown < 0.002, (
            f"what the law learned grew {grown * 1e3:.2f} mm/s toward a drive that was not following"
        )
        assert c.tracking_holds > 400
    else:
        assert grown > 0.01 and c.tracking_holds == 0


def test_rate_limit_bounds_the_command_change_per_step() -> None:
    c = Controller(ControllerConfig(controller="open_loop", max_rate=1.0))
    c.step(0.0, SheetSample(0.0, 0.06), None)
    c.set_target(0.1)
    cmd, st = c.step(T, SheetSample(T, 0.06), None)
    assert cmd == pytest.approx(0.06 + 1.0 * T) and st.rate_limited


@pytest.mark.parametrize(
    ("sheet", "reason"),
    [
        (None, "no sheet state"),
        (SheetSample(0.0, 0.05, 0.0, False), "sheet absent"),
        (SheetSample(-1.0, 0.05), "old"),
        (SheetSample(0.0, math.nan), "non-finite"),
    ],
)
def test_stale_or_absent_input_holds_the_feedforward(sheet: SheetSample | None, reason: str) -> None:
    c = Controller(ControllerConfig(controller="fuzzy2", stale_timeout=0.05))
    cmd, st = c.step(0.0, sheet, None)
    assert cmd == pytest.approx(0.06) and st.stale_input and reason in st.stale_reason


def test_fuzzy4_is_stale_without_roller_speeds() -> None:
    c = Controller(ControllerConfig(controller="fuzzy4"))
    cmd, st = c.step(0.0, SheetSample(0.0, 0.05), None)
    assert cmd == pytest.approx(0.06) and st.stale_input


def test_time_going_backwards_is_counted_and_the_last_command_kept() -> None:
    c = Controller(ControllerConfig(controller="pi"))
    cmd1, _ = c.step(1.0, SheetSample(1.0, 0.05), None)
    cmd2, st = c.step(0.5, SheetSample(0.5, 0.05), None)
    assert cmd2 == cmd1 and c.backwards == 1 and st.stale_input


def test_bad_configuration_is_refused_with_a_reason() -> None:
    with pytest.raises(ValueError, match="target_speed 0.5 m/s is outside"):
        Controller(ControllerConfig(target_speed=0.5, max_speed=0.2))
    with pytest.raises(ValueError, match="controller 'fuzzy9'"):
        Controller(ControllerConfig(controller="fuzzy9"))


def test_fuzzy_state_names_its_inputs() -> None:
    c = Controller(ControllerConfig(controller="fuzzy4"))
    _, st = c.step(0.0, SheetSample(0.0, 0.059, 0.1), RollerSample(0.0, 0.06, 0.0595))
    assert st.input_names == ["e", "a", "ed", "ad"]
    assert st.inputs[:3] == pytest.approx([0.001, 0.1, 0.0005])


def test_slip_map_inverts_the_measured_runs_by_interpolation(tmp_path) -> None:
    """Rows (N, roller, sheet): at a measured force the roller speed for a sheet speed is the
    linear interpolation of the roller speeds; between forces, linear in N."""
    from mts_core.control import SlipMap

    rows = [(0.5, 0.05, 0.045), (0.5, 0.10, 0.090), (1.0, 0.05, 0.048), (1.0, 0.10, 0.096)]
    m = SlipMap(rows)
    assert m.roller_speed(0.5, 0.0675) == pytest.approx(0.075, rel=1e-12)
    assert m.roller_speed(0.75, 0.0675) == pytest.approx(0.5 * 0.075 + 0.5 * 0.0675 / 0.96, rel=1e-12)
    assert m.roller_speed(2.0, 0.048) == pytest.approx(0.05, rel=1e-12)  # beyond: the nearest force
    path = tmp_path / "map.csv"
    path.write_text(
        "# comment\nnormal_force_n,roller_speed_mps,sheet_speed_mps,slip_pct\n0.5,0.05,0.045,10\n0.5,0.1,0.09,10\n"
    )
    assert SlipMap.load(path).roller_speed(0.5, 0.09) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="does not rise"):
        SlipMap([(0.5, 0.05, 0.05), (0.5, 0.10, 0.04)])


def test_slipmap_law_starts_from_the_maps_roller_speed_and_integrates_the_rest(tmp_path) -> None:
    path = tmp_path / "map.csv"
    path.write_text("normal_force_n,roller_speed_mps,sheet_speed_mps\n0.7,0.05,0.0485\n0.7,0.10,0.097\n")
    c, v = _run("slipmap", slip=0.04, slip_map_file=str(path), slip_map_force=0.7)
    assert c.step(10.0, SheetSample(10.0, 0.06), None)[1].feedforward == pytest.approx(0.06 / 0.97, rel=1e-9)
    assert v[-1] == pytest.approx(
        0.06, rel=2e-3
    )  # the map said 3 %, the plant slips 4 %: the integral closes it


def test_lost_measurement_holds_the_command_bumplessly_then_forgets_after_hold_time() -> None:
    c, _ = _run("fuzzy2", slip=0.03, seconds=3.0)
    learned = c.trim
    assert learned > 0.0015
    t0 = 3.0
    cmd, st = c.step(t0, SheetSample(t0, 0.0, 0.0, False), None)
    assert st.stale_input and cmd == pytest.approx(0.06 + learned, abs=1e-9)
    cmd, _ = c.step(t0 + 0.9, SheetSample(t0 + 0.9, 0.0, 0.0, False), None)
    assert cmd == pytest.approx(0.06 + learned, abs=1e-9)  # still held
    assert c.trim == learned
    c.step(t0 + 1.01, SheetSample(t0 + 1.01, 0.0, 0.0, False), None)
    assert c.trim == 0.0


def test_a_low_quality_estimate_is_not_driven_on() -> None:
    c = Controller(ControllerConfig(controller="pi"))
    c.step(0.0, SheetSample(0.0, 0.06), None)
    cmd, st = c.step(T, SheetSample(T, 0.03, 0.0, True, quality=0.5), None)
    assert st.stale_input and "quality" in st.stale_reason
    assert cmd == pytest.approx(0.06, abs=2.0 * T)


def test_fuzzy4_steady_state_is_set_by_the_sheet_error_alone() -> None:
    """The driven roller lags the sheet by its drag's creep (a few %): at zero sheet error and
    acceleration, a driven-roller error up to 5 mm/s (8 % of 60 mm/s) asks for no trim."""
    from mts_core.fuzzy import evaluator, load_rule_base

    ev = evaluator(load_rule_base(CORE_DATA / "fuzzy4.yaml"), "skfuzzy")
    for ed in (0.0015, 0.003, 0.0045):
        assert abs(ev.evaluate([0.0, 0.0, ed, 0.0])[0][0]) < 1e-12
    # and its small-signal gain on e is a third of fuzzy2's (the line sensors' lag)
    f2 = evaluator(load_rule_base(CORE_DATA / "fuzzy2.yaml"), "skfuzzy")
    d = 5e-4
    g4 = (ev.evaluate([d, 0, 0, 0])[0][0] - ev.evaluate([-d, 0, 0, 0])[0][0]) / (2 * d)
    g2 = (f2.evaluate([d, 0])[0][0] - f2.evaluate([-d, 0])[0][0]) / (2 * d)
    assert 4.0 < g4 < 9.0 and 15.0 < g2 < 25.0


def test_a_low_quality_sheet_state_is_stale_input_and_the_trim_is_held() -> None:
    """A blinded or lost line sensor reports a near-zero speed at low quality: the law holds
    the feedforward and its trim instead of raising the command on it."""
    c = Controller(ControllerConfig(controller="fuzzy2", min_quality=0.1))
    for k in range(200):  # a slipping sheet at full quality: the trim grows
        c.step(k * T, SheetSample(k * T, 0.058, 0.0, True, 1.0), None)
    trim = c.trim
    assert trim > 0.0
    for k in range(200, 400):  # the estimate collapses at quality ~0
        cmd, st = c.step(k * T, SheetSample(k * T, 0.001, 0.0, True, 0.01), None)
        assert st.stale_input and "quality" in st.stale_reason
    assert cmd == pytest.approx(0.06 + trim) and c.trim == trim  # held bumplessly
    cmd, st = c.step(400 * T, SheetSample(400 * T, 0.06, 0.0, True, 0.9), None)
    assert not st.stale_input


def test_control_step_mirrors_the_controller_state_message() -> None:
    """Every field of mts_interfaces/ControllerState but its header is a field of ControlStep,
    so the node copies a step into the message by name."""
    import dataclasses

    from mts_core.control import ControlStep

    msg = Path(__file__).resolve().parents[2] / "mts_interfaces" / "msg" / "ControllerState.msg"
    names = [ln.split()[1] for ln in msg.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert set(names) - {"header"} <= {f.name for f in dataclasses.fields(ControlStep)}


def test_reconfigure_is_bumpless_and_a_refused_configuration_changes_nothing() -> None:
    """A new law or gain keeps the learned trim and the command history (no jump); open loop
    drops the trim; a bad value or a rule base that does not load is refused, naming the
    problem, and the running law goes on as before."""
    import dataclasses

    c = Controller(ControllerConfig(controller="fuzzy2"))
    t = 0.0
    for _ in range(200):
        t += T
        cmd, _ = c.step(t, SheetSample(t, 0.058), None)
    learned = c.trim
    assert learned > 0
    c.reconfigure(dataclasses.replace(c.config, controller="fuzzy4", max_rate=3.0))
    assert c.law.name == "fuzzy4" and c.trim == learned and c.last_command == cmd
    with pytest.raises(ValueError, match="max_rate"):
        c.reconfigure(dataclasses.replace(c.config, max_rate=-1.0))
    with pytest.raises(ValueError, match="nope.yaml"):
        c.reconfigure(dataclasses.replace(c.config, controller="fuzzy2", fuzzy2_file="nope.yaml"))
    assert c.law.name == "fuzzy4" and c.config.max_rate == 3.0 and c.trim == learned
    c.reconfigure(dataclasses.replace(c.config, controller="open_loop"))
    assert c.trim == 0.0


@pytest.mark.parametrize("quality", [math.nan, math.inf, -math.inf])
def test_a_non_finite_quality_is_no_measurement_and_is_counted(quality: float) -> None:
    """NaN < min_quality is False, so a NaN quality once passed as a good measurement (a false
    speed of 0 raised the command 0.060 -> 0.065 m/s in 0.5 s); inf passed the threshold too.
    It is stale input now, counted in invalid_inputs, and the trim is held."""
    c = Controller(ControllerConfig(controller="fuzzy4"))
    for k in range(100):
        c.step(k * T, SheetSample(k * T, 0.06, 0.0, True, 1.0), RollerSample(k * T, 0.06, 0.06))
    cmd0, trim0 = c.last_command, c.trim
    for k in range(100, 350):  # 0.5 s of a false speed of 0 at that quality
        cmd, st = c.step(k * T, SheetSample(k * T, 0.0, 0.0, True, quality), RollerSample(k * T, 0.06, 0.06))
        assert st.stale_input and st.stale_reason == "non-finite measurement quality"
    assert c.invalid_inputs == 250
    assert c.trim == trim0 and cmd == pytest.approx(cmd0, abs=1e-12)
