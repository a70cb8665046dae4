"""Stepper drive logic: surface speed to step rate, acceleration ramp, watchdog, e-stop.

The driving roller (radius R1) sits on the stepper shaft, so a roller surface speed v (m/s)
is an angular speed omega1 = v / R1 (rad/s) and a microstep rate

    f = omega1 / (2 pi) * n_full * m        (microsteps/s)

with n_full full steps per revolution (200 for the rig's 1.8 deg motor) and m microsteps
per full step (16). Positive v (and f) is the feeding direction.

:class:`StepperLogic` is the whole behaviour of the stepper_driver node without ROS: it takes
commands and clock ticks (seconds on whatever clock the node runs on) and says what the drive
output is. The node only moves messages in and out of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from mts_core.values import frozen_reduce

# Rig defaults: the test-bed's stepper (200 full steps, 16 microsteps) on a 10 mm roller.
ROLLER_RADIUS = 0.010  # m, R1
FULL_STEPS_PER_REV = 200  # 1.8 deg motor
MICROSTEPS = 16
ACCEL_LIMIT = 2.0  # m/s^2 at the roller surface (see docs/drivers.md for the choice)
MAX_SPEED = 0.3  # m/s
COMMAND_TIMEOUT = 0.1  # s
MAX_DT = 0.01  # s, longest interval one update may ramp over (see StepperLogic.update)


def valid_microsteps(m: int) -> bool:
    """Microstep settings a step/direction driver offers: powers of two, 1..256."""
    return 1 <= m <= 256 and (m & (m - 1)) == 0


@dataclass(frozen=True)
class StepperGeometry:
    """Conversion between roller surface speed and microstep rate.

    Attributes:
        roller_radius: m, driving-roller radius R1 (> 0).
        full_steps_per_rev: 1, full steps per motor revolution (> 0).
        microsteps: 1, microsteps per full step (power of two, 1..256).
    """

    roller_radius: float = ROLLER_RADIUS
    full_steps_per_rev: int = FULL_STEPS_PER_REV
    microsteps: int = MICROSTEPS

    def __post_init__(self) -> None:
        if not (math.isfinite(self.roller_radius) and self.roller_radius > 0.0):
            raise ValueError(f"roller_radius must be > 0 m, got {self.roller_radius}")
        if self.full_steps_per_rev <= 0:
            raise ValueError(f"full_steps_per_rev must be > 0, got {self.full_steps_per_rev}")
        if not valid_microsteps(self.microsteps):
            raise ValueError(f"microsteps must be a power of two in 1..256, got {self.microsteps}")

    @property
    def steps_per_rev(self) -> int:
        """1, microsteps per roller revolution (n_full * m)."""
        return self.full_steps_per_rev * self.microsteps

    @property
    def metres_per_step(self) -> float:
        """m, roller surface travel per microstep: 2 pi R1 / (n_full m)."""
        return 2.0 * math.pi * self.roller_radius / self.steps_per_rev

    def step_rate(self, speed: float) -> float:
        """microsteps/s (signed) for a roller surface speed in m/s."""
        return speed / self.metres_per_step

    def speed(self, step_rate: float) -> float:
        """m/s (signed) for a microstep rate in microsteps/s."""
        return step_rate * self.metres_per_step

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


def ramp(current: float, target: float, accel_limit: float, dt: float) -> float:
    """Move ``current`` toward ``target`` by at most ``accel_limit * dt`` (m/s, m/s^2, s)."""
    step = accel_limit * max(dt, 0.0)
    if target > current:
        return min(target, current + step)
    return max(target, current - step)


class StepperState(NamedTuple):
    """The drive output at one instant.

    Attributes:
        speed: m/s, ramped roller surface speed being driven (signed).
        step_rate: microsteps/s, signed; 0 whenever ``enabled`` is false.
        enabled: driver output on (coils energised).
        reason: why the output is what it is: running, holding, watchdog, disabled, estop.
    """

    speed: float
    step_rate: float
    enabled: bool
    reason: str


@dataclass(eq=False)
class StepperLogic:
    """Commands in, drive output out: ramp, speed limit, watchdog, enable and e-stop.

    * ``command(speed, t)`` sets the target and feeds the watchdog. The target is clipped to
      max_speed, and to 0 from below unless ``allow_reverse`` (then to -max_speed);
      ``last_clip`` says which limit clipped the last command ("" when none did).
    * ``update(t)`` advances the ramp to time t (s) and returns the output.
    * Watchdog: once a command has been seen, no command for more than ``command_timeout``
      sets the target to 0; when the ramp reaches 0 the output is disabled. The next command
      clears it (the commander came back). Before the first command the output holds (enabled,
      rate 0): the motor keeps its position with holding torque.
    * ``trip()``: the watchdog's backstop (the node's wall clock saw no command for too long,
      whatever the node's own clock says): disables at once, cleared like the watchdog.
    * ``set_enabled(False)`` ramps to 0 then disables; ``set_enabled(True, t)`` re-enables,
      clears a latched e-stop and a tripped watchdog, and starts again from a target of 0 with
      the watchdog armed at t: the motor moves only on a command that comes after it.
    * ``estop()`` disables at once (no ramp) and latches until ``set_enabled(True, t)``;
      ``reset`` (activation) keeps the latch.
    """

    geometry: StepperGeometry
    accel_limit: float = ACCEL_LIMIT  # m/s^2 at the roller surface
    max_speed: float = MAX_SPEED  # m/s, largest target magnitude
    command_timeout: float = COMMAND_TIMEOUT  # s, longest silence before the watchdog stops
    max_dt: float = MAX_DT  # s, longest interval one update ramps over
    allow_reverse: bool = False  # negative targets allowed (down to -max_speed), else clipped to 0

    def __post_init__(self) -> None:
        self.last_clip = ""
        self.target = 0.0
        self.speed = 0.0
        self.enable_requested = True
        self.estopped = False
        self.watchdog_tripped = False
        self.watchdog_trips = 0
        self.last_command_time: float | None = None
        self._last_update: float | None = None
        self._stopped = False  # ramped to 0 after a disable request or watchdog trip

    def reset(self, t: float) -> None:
        """Start from rest at time t (activation): enabled, holding, no command yet. A
        latched e-stop stays latched (only ``set_enabled(True, t)`` clears it)."""
        self.target = 0.0
        self.speed = 0.0
        self.enable_requested = True
        self.watchdog_tripped = False
        self.last_command_time = None
        self._last_update = t
        self._stopped = False

    def command(self, speed: float, t: float) -> bool:
        """Set the target roller speed (m/s) at time t (s). False if refused (not finite)."""
        if not math.isfinite(speed):
            return False
        lo = -self.max_speed if self.allow_reverse else 0.0
        self.last_clip = ""
        if speed > self.max_speed or speed < -self.max_speed:
            self.last_clip = "max_speed"
        if speed < lo and not self.allow_reverse:
            self.last_clip = "reverse"
        self.target = max(lo, min(self.max_speed, speed))
        self.last_command_time = t
        if self.watchdog_tripped:
            self.watchdog_tripped = False
            self._stopped = False
        return True

    def set_enabled(self, enabled: bool, t: float) -> None:
        """Enable (from a target of 0, the watchdog armed at t s) or ramp to a stop."""
        if enabled:
            self.enable_requested = True
            self.estopped = False
            self.watchdog_tripped = False
            self._stopped = False
            self.target = 0.0
            self.last_command_time = t
        else:
            self.enable_requested = False

    def trip(self) -> None:
        """The watchdog's backstop: disable at once (no ramp); the next command clears it."""
        if not self.watchdog_tripped:
            self.watchdog_trips += 1
        self.watchdog_tripped = True
        self.speed = 0.0
        self.target = 0.0
        self._stopped = True

    def estop(self) -> None:
        """Immediate disable, no ramp; latched until set_enabled(True)."""
        self.estopped = True
        self.speed = 0.0
        self.target = 0.0

    def watchdog_expired(self, t: float) -> bool:
        return self.last_command_time is not None and t - self.last_command_time > self.command_timeout

    def update(self, t: float) -> StepperState:
        """Advance the ramp to time t (s) and return the drive output at t.

        The ramp covers at most ``max_dt`` per update: after a gap (the first sample of a
        sim-time run activated long before, a clock jump, a stalled process) the speed moves
        by ``accel_limit * max_dt``, never by a step the motor could not follow.
        """
        dt = 0.0 if self._last_update is None else t - self._last_update
        if dt < 0.0:
            dt = 0.0  # clock stepped back (sim time reset): hold, never ramp backwards
        else:
            self._last_update = t
        # to the nanosecond, the clock's resolution in the graph (integer ns stamps): the core
        # loop's float sample times (a sum of periods) and the graph's (ns / 1e9) differ in
        # their last bits, and the ramp summed those into step rates 4.5e-13 apart from 20 ms on,
        # which a sheet entering a light nip turned into runs 8e-3 % of steady RMS apart
        dt = round(min(dt, self.max_dt) * 1e9) * 1e-9
        if not self.watchdog_tripped and self.watchdog_expired(t):
            self.watchdog_tripped = True
            self.watchdog_trips += 1
        if self.estopped:
            return StepperState(0.0, 0.0, False, "estop")
        stopping = self.watchdog_tripped or not self.enable_requested
        target = 0.0 if stopping else self.target
        self.speed = ramp(self.speed, target, self.accel_limit, dt)
        if abs(self.speed - target) < 1e-12:
            self.speed = target  # no float residue: a stop must reach exactly 0
        if stopping and self.speed == 0.0:
            self._stopped = True
        if self._stopped:
            return StepperState(0.0, 0.0, False, "watchdog" if self.watchdog_tripped else "disabled")
        reason = "running" if self.speed != 0.0 else "holding"
        if stopping:
            reason = "watchdog" if self.watchdog_tripped else "disabled"
        return StepperState(self.speed, self.geometry.step_rate(self.speed), True, reason)
