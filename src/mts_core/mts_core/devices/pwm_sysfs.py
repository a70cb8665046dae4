"""Step pulses on a Linux PWM channel (sysfs), direction on a GPIO line (sysfs GPIO).

Layout used (Documentation/ABI/testing/sysfs-class-pwm)::

    <pwm_root>/pwmchip<C>/export            write the channel number to create pwm<N>
    <pwm_root>/pwmchip<C>/pwm<N>/period      ns, integer
    <pwm_root>/pwmchip<C>/pwm<N>/duty_cycle  ns, integer, must never exceed period
    <pwm_root>/pwmchip<C>/pwm<N>/enable      0 | 1

    <gpio_root>/export                       write the line number to create gpio<L>
    <gpio_root>/gpio<L>/direction            "out"
    <gpio_root>/gpio<L>/value                0 | 1 (1 = feeding, unless inverted)

One PWM period is one microstep: ``period = round(1e9 / |f|)`` ns (nearest integer ns, halves
up), duty 50 % (``period // 2``). A zero rate (or one slower than ``MIN_STEP_RATE``, whose
period would exceed 1 s) writes ``enable = 0``: no pulses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from mts_core.devices.sysfs import DeviceError, read_int, wait_for_path, write_text

NS_PER_S = 1_000_000_000
MIN_STEP_RATE = 1.0  # microsteps/s: slower rates stop the output (period > 1 s)
EXPORT_TIMEOUT = 1.0  # s, time allowed for udev to create an exported node


def period_ns(step_rate: float) -> int:
    """PWM period in ns for a microstep rate (microsteps/s): nearest integer, halves up.

    Raises ValueError for a rate below MIN_STEP_RATE in magnitude (or not finite).
    """
    f = abs(step_rate)
    if not math.isfinite(f) or f < MIN_STEP_RATE:
        raise ValueError(f"step rate {step_rate} microsteps/s is below {MIN_STEP_RATE} or not finite")
    return math.floor(NS_PER_S / f + 0.5)


@dataclass(frozen=True)
class PwmOutput:
    """What was written for one rate: period and duty in ns (0 when off), enable, direction."""

    period_ns: int
    duty_ns: int
    enabled: bool
    forward: bool


class PwmStepper:
    """A step/direction drive on PWM sysfs plus a sysfs-GPIO direction line."""

    def __init__(
        self,
        pwm_root: str | Path = "/sys/class/pwm",
        chip: int = 0,
        channel: int = 0,
        gpio_root: str | Path = "/sys/class/gpio",
        direction_line: int = 0,
        direction_invert: bool = False,
        export_timeout: float = EXPORT_TIMEOUT,
    ) -> None:
        self.chip_dir = Path(pwm_root) / f"pwmchip{chip}"
        self.channel = channel
        self.pwm_dir = self.chip_dir / f"pwm{channel}"
        self.gpio_root = Path(gpio_root)
        self.direction_line = direction_line
        self.gpio_dir = self.gpio_root / f"gpio{direction_line}"
        self.direction_invert = direction_invert
        self.export_timeout = export_timeout
        self._period = 0
        self._duty = 0
        self._enabled = False
        self._forward: bool | None = None
        self._open = False
        self._exported_pwm = False
        self._exported_gpio = False

    # -- lifecycle ---------------------------------------------------------------------
    def open(self) -> None:
        """Export the PWM channel and the direction line if needed, and stop the output."""
        if not self.chip_dir.is_dir():
            raise DeviceError(f"no PWM chip at {self.chip_dir}")
        if not self.pwm_dir.is_dir():
            write_text(self.chip_dir / "export", self.channel)
            self._exported_pwm = True
            if not wait_for_path(self.pwm_dir / "enable", self.export_timeout):
                raise DeviceError(f"exported channel {self.channel} but {self.pwm_dir} did not appear")
        if not self.gpio_dir.is_dir():
            write_text(self.gpio_root / "export", self.direction_line)
            self._exported_gpio = True
            if not wait_for_path(self.gpio_dir / "value", self.export_timeout):
                raise DeviceError(f"exported GPIO {self.direction_line} but {self.gpio_dir} did not appear")
        write_text(self.gpio_dir / "direction", "out")
        write_text(self.pwm_dir / "enable", 0)
        self._enabled = False
        self._period = read_int(self.pwm_dir / "period")
        self._duty = read_int(self.pwm_dir / "duty_cycle")
        self._forward = None
        self._open = True

    def close(self) -> None:
        """Stop the output and unexport what open() exported."""
        if not self._open:
            return
        try:
            self.stop()
        finally:
            self._open = False
            if self._exported_pwm:
                write_text(self.chip_dir / "unexport", self.channel)
            if self._exported_gpio:
                write_text(self.gpio_root / "unexport", self.direction_line)

    # -- output ------------------------------------------------------------------------
    def stop(self) -> None:
        write_text(self.pwm_dir / "enable", 0)
        self._enabled = False

    def reassert(self) -> None:
        """Write the enable state again: the power-stage supervisor writes enable=0 when this
        process falls silent; once it is heard again, its running output comes back here."""
        if self._open and self._enabled:
            write_text(self.pwm_dir / "enable", 1)

    def apply(self, step_rate: float, enabled: bool = True) -> PwmOutput:
        """Drive ``step_rate`` microsteps/s (signed, + = feeding); stop if 0 or not enabled."""
        if not self._open:
            raise DeviceError(f"{self.pwm_dir} is not open")
        if not enabled or not math.isfinite(step_rate) or abs(step_rate) < MIN_STEP_RATE:
            self.stop()
            return PwmOutput(0, 0, False, self._forward is not False)
        forward = step_rate > 0.0
        if forward != self._forward:
            # Direction before pulses: a step/dir driver samples DIR on the step edge.
            level = int(forward != self.direction_invert)
            write_text(self.gpio_dir / "value", level)
            self._forward = forward
        period = period_ns(step_rate)
        duty = period // 2
        # The kernel refuses duty_cycle > period at every instant: order the two writes.
        if period >= self._duty:
            if period != self._period:
                write_text(self.pwm_dir / "period", period)
            if duty != self._duty:
                write_text(self.pwm_dir / "duty_cycle", duty)
        else:
            write_text(self.pwm_dir / "duty_cycle", duty)
            write_text(self.pwm_dir / "period", period)
        self._period, self._duty = period, duty
        if not self._enabled:
            write_text(self.pwm_dir / "enable", 1)
            self._enabled = True
        return PwmOutput(period, duty, True, forward)
