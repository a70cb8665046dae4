"""What the controller is told and what it answers (SI): its configuration
(:class:`ControllerConfig`), the samples it steps on (:class:`SheetLike` /
:class:`RollersLike`, plain :class:`SheetSample` / :class:`RollerSample`) and one step's
result (:class:`ControlStep`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from mts_core.control.laws import CONTROLLERS
from mts_core.estimation.estimator import MEASUREMENT_QUALITY


class SheetLike(Protocol):
    t: float
    velocity: float
    acceleration: float
    sheet_present: bool


class RollersLike(Protocol):
    t: float
    driving: float
    driven: float


@dataclass
class SheetSample:
    """A plain sheet state (what SheetState carries that the controller uses)."""

    t: float
    velocity: float
    acceleration: float = 0.0
    sheet_present: bool = True
    quality: float = 1.0  # 0..1, the estimator's confidence (SheetState.quality)


@dataclass
class RollerSample:
    """Plain roller surface speeds (what RollerSpeeds carries)."""

    t: float
    driving: float
    driven: float


@dataclass
class ControllerConfig:
    controller: str = "fuzzy4"
    target_speed: float = 0.060  # m/s
    control_period: float = 0.002  # s, the nominal sample period (first step, bad dt)
    stale_timeout: float = 0.05  # s
    max_speed: float = 0.200  # m/s
    min_speed: float = 0.0  # m/s
    max_rate: float = 2.0  # m/s^2, command rate limit
    kp: float = 0.5  # pi: (m/s)/(m/s)
    ki: float = 10.0  # pi: (m/s)/(m s^-1 s) = 1/s
    trim_limit: float = 0.030  # m/s, |trim| bound
    accel_filter: float = 0.02  # s, time constant of the driven-roller acceleration filter
    hold_time: float = 1.0  # s, the trim is held this long after the sheet is lost, then reset
    min_quality: float = (
        MEASUREMENT_QUALITY  # below: the estimate is no measurement (acquiring, extrapolated): hold
    )
    # m/s: the driving roller further than this from the last command is not following it (a
    # drive stopped by its watchdog, e-stop, power stage or a paused driver): the trim may not
    # grow toward the gap (anti-windup). Normal tracking stays within 2.1 mm/s at 30-100 mm/s
    # and 7.9 mm/s at 150 mm/s (docs/fuzzy.md)
    tracking_tolerance: float = 0.010
    rule_base_dir: str = ""  # '' = mts_core's data directory (mts_core.data)
    fuzzy2_file: str = "fuzzy2.yaml"
    fuzzy4_file: str = "fuzzy4.yaml"
    semantics: str = "skfuzzy"
    slip_map_file: str = ""  # slipmap: '' = rule_base_dir / slip_map.csv
    normal_force: float = 0.7  # N, slipmap: the normal force the adjuster is set to
    ki_map: float = 2.0  # 1/s, slipmap: integral gain on the sheet error

    def check(self) -> str | None:
        """Reason the configuration is refused, or None."""
        if self.controller not in CONTROLLERS:
            return f"controller {self.controller!r} is not one of {', '.join(CONTROLLERS)}"
        for name in (
            "target_speed",
            "control_period",
            "stale_timeout",
            "max_speed",
            "min_speed",
            "max_rate",
            "kp",
            "ki",
            "trim_limit",
            "accel_filter",
            "hold_time",
            "min_quality",
            "tracking_tolerance",
            "normal_force",
            "ki_map",
        ):
            v = getattr(self, name)
            if not math.isfinite(v):
                return f"{name} must be finite, got {v}"
        if self.control_period <= 0 or self.stale_timeout <= 0 or self.max_rate <= 0:
            return "control_period, stale_timeout and max_rate must be > 0"
        if not 0.0 <= self.min_quality <= 1.0:
            return f"min_quality must be in [0, 1], got {self.min_quality}"
        if self.tracking_tolerance <= 0:
            return f"tracking_tolerance must be > 0 m/s, got {self.tracking_tolerance}"
        if self.hold_time < 0:
            return f"hold_time must be >= 0 s, got {self.hold_time}"
        if not 0.0 <= self.min_speed < self.max_speed:
            return f"need 0 <= min_speed < max_speed, got {self.min_speed}, {self.max_speed}"
        if not self.min_speed <= self.target_speed <= self.max_speed:
            return f"target_speed {self.target_speed} m/s is outside [{self.min_speed}, {self.max_speed}] m/s"
        return None


@dataclass
class ControlStep:
    """One step's result: the fields of mts_interfaces/ControllerState (SI), plus why the
    input was stale."""

    controller: str
    target_speed: float  # m/s
    feedforward: float  # m/s
    trim: float  # m/s, command before saturation minus the feedforward
    command: float = 0.0  # m/s, after saturation and rate limit
    error: float = 0.0  # m/s, target - sheet velocity
    sheet_acceleration: float = 0.0  # m/s^2
    input_names: list[str] = field(default_factory=list)
    inputs: list[float] = field(default_factory=list)
    stale_input: bool = False
    saturated: bool = False
    rate_limited: bool = False
    no_rule_fired: bool = False
    stale_reason: str = ""
