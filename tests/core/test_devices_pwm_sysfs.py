"""PWM sysfs stepper backend against a fake /sys/class/pwm and /sys/class/gpio tree."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from mts_core.devices.pwm_sysfs import MIN_STEP_RATE, PwmStepper, period_ns
from mts_core.devices.stepper import StepperGeometry
from mts_core.devices.sysfs import DeviceError

RIG = StepperGeometry(0.010, 200, 16)


def fake_tree(
    root: Path, chip: int = 0, channel: int = 0, line: int = 5, exported: bool = True
) -> tuple[Path, Path]:
    pwm_root, gpio_root = root / "pwm", root / "gpio"
    chip_dir = pwm_root / f"pwmchip{chip}"
    chip_dir.mkdir(parents=True)
    for f in ("export", "unexport"):
        (chip_dir / f).write_text("")
    (chip_dir / "npwm").write_text("2\n")
    gpio_root.mkdir()
    for f in ("export", "unexport"):
        (gpio_root / f).write_text("")
    if exported:
        make_channel(chip_dir / f"pwm{channel}")
        make_gpio(gpio_root / f"gpio{line}")
    return pwm_root, gpio_root


def make_channel(d: Path) -> None:
    d.mkdir()
    (d / "period").write_text("0\n")
    (d / "duty_cycle").write_text("0\n")
    (d / "enable").write_text("0\n")


def make_gpio(d: Path) -> None:
    d.mkdir()
    (d / "direction").write_text("in\n")
    (d / "value").write_text("0\n")


def read(p: Path) -> str:
    return p.read_text().strip()


@pytest.fixture
def stepper(tmp_path: Path) -> tuple[PwmStepper, Path, Path]:
    pwm_root, gpio_root = fake_tree(tmp_path)
    s = PwmStepper(pwm_root, chip=0, channel=0, gpio_root=gpio_root, direction_line=5)
    s.open()
    return s, pwm_root / "pwmchip0" / "pwm0", gpio_root / "gpio5"


def test_period_is_1e9_over_step_rate_rounded_to_the_nearest_ns():
    f = RIG.step_rate(0.06)  # 3055.775 microsteps/s -> 2 pi R / (3200 v) = 327249.23 ns
    assert period_ns(f) == 327249
    assert period_ns(-f) == 327249
    assert period_ns(4000.0) == 250000
    assert period_ns(1e9 / 100.5) == 101  # halves round up
    with pytest.raises(ValueError):
        period_ns(MIN_STEP_RATE / 2)


def test_commanded_60_mm_per_s_forward_writes_exact_period_half_duty_and_direction(stepper):
    s, ch, gpio = stepper
    out = s.apply(RIG.step_rate(0.06))
    assert read(ch / "period") == "327249"
    assert read(ch / "duty_cycle") == "163624"
    assert read(ch / "enable") == "1"
    assert read(gpio / "direction") == "out"
    assert read(gpio / "value") == "1"
    assert out.enabled and out.forward
    # the pulse rate actually produced is within half a ns of the commanded period
    assert 1e9 / out.period_ns == pytest.approx(RIG.step_rate(0.06), rel=0.5 / 327249)


def test_reverse_command_writes_the_same_period_and_direction_low(stepper):
    s, ch, gpio = stepper
    s.apply(RIG.step_rate(-0.03))
    assert read(ch / "period") == str(period_ns(RIG.step_rate(0.03)))
    assert read(ch / "period") == "654498"
    assert read(gpio / "value") == "0"


def test_inverted_direction_line(tmp_path):
    pwm_root, gpio_root = fake_tree(tmp_path)
    s = PwmStepper(pwm_root, 0, 0, gpio_root, 5, direction_invert=True)
    s.open()
    s.apply(1000.0)
    assert read(gpio_root / "gpio5" / "value") == "0"


def test_zero_rate_and_disabled_write_enable_0(stepper):
    s, ch, _ = stepper
    s.apply(3000.0)
    assert read(ch / "enable") == "1"
    s.apply(0.0)
    assert read(ch / "enable") == "0"
    s.apply(3000.0)
    s.apply(3000.0, enabled=False)
    assert read(ch / "enable") == "0"


def test_duty_never_exceeds_period_when_the_period_shrinks(tmp_path, monkeypatch):
    pwm_root, gpio_root = fake_tree(tmp_path)
    s = PwmStepper(pwm_root, 0, 0, gpio_root, 5)
    s.open()
    ch = pwm_root / "pwmchip0" / "pwm0"
    s.apply(100.0)  # period 10 ms, duty 5 ms
    import mts_core.devices.pwm_sysfs as mod

    real = mod.write_text

    def checked(path: Path, value):
        real(path, value)
        assert int(read(ch / "duty_cycle")) <= int(read(ch / "period")), (
            f"after writing {value} to {path.name}"
        )

    monkeypatch.setattr(mod, "write_text", checked)
    s.apply(10000.0)  # period 100 us: duty must be lowered first
    s.apply(100.0)
    assert read(ch / "period") == "10000000" and read(ch / "duty_cycle") == "5000000"


def test_open_exports_channel_and_line_when_missing(tmp_path):
    pwm_root, gpio_root = fake_tree(tmp_path, exported=False)
    chip = pwm_root / "pwmchip0"

    def kernel() -> None:  # what the PWM/GPIO cores do on an export write
        end = time.monotonic() + 2.0
        while time.monotonic() < end and not ((chip / "pwm1").exists() and (gpio_root / "gpio7").exists()):
            if read(chip / "export") == "1" and not (chip / "pwm1").exists():
                make_channel(chip / "pwm1")
            if read(gpio_root / "export") == "7" and not (gpio_root / "gpio7").exists():
                make_gpio(gpio_root / "gpio7")
            time.sleep(0.002)

    th = threading.Thread(target=kernel)
    th.start()
    s = PwmStepper(pwm_root, 0, 1, gpio_root, 7)
    s.open()
    th.join()
    s.apply(2000.0)
    assert read(chip / "pwm1" / "period") == "500000"
    s.close()
    assert read(chip / "pwm1" / "enable") == "0"
    assert read(chip / "unexport") == "1"
    assert read(gpio_root / "unexport") == "7"


def test_missing_chip_or_export_that_never_appears_is_a_clear_error(tmp_path):
    with pytest.raises(DeviceError, match="no PWM chip at .*pwmchip3"):
        PwmStepper(tmp_path / "nothing", chip=3).open()
    pwm_root, gpio_root = fake_tree(tmp_path, exported=False)
    s = PwmStepper(pwm_root, 0, 0, gpio_root, 5, export_timeout=0.05)
    with pytest.raises(DeviceError, match="pwm0 did not appear"):
        s.open()
