"""What the controller is told and what it answers (SI): its configuration
(:class:`ControllerConfig`), the samples it steps on (:class:`SheetLike` /
:class:`RollersLike`, plain :class:`SheetSample` / :class:`RollerSample`) and one step's
result (:class:`ControlStep`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol

from mts_core.control.laws import CONTROLLERS, LAWS, FuzzyConfig, Law, PIConfig, SlipMapConfig, slip_map_files
from mts_core.estimation.estimator import MEASUREMENT_QUALITY
from mts_core.fields import setting

# N, m/s: where the paper's gains were tuned (its operating point, 0.7 N and 60 mm/s), the
# point gain_schedule scales from
GAIN_TUNED_FORCE = 0.7
GAIN_TUNED_SPEED = 0.060
# gain_schedule's choices: which factors scale the law's action (docs/fuzzy.md)
GAIN_SCHEDULES = ("none", "slip_map", "speed", "slip_map_speed")


class SheetLike(Protocol):
    t: float
    velocity: float
    acceleration: float
    sheet_present: bool


class RollersLike(Protocol):
    t: float
    driving: float
    driven: float
    driving_angle: float
    driven_angle: float


@dataclass(slots=True)
class SheetSample:
    """A plain sheet state (what SheetState carries that the controller uses)."""

    t: float
    velocity: float
    acceleration: float = 0.0
    sheet_present: bool = True
    quality: float = 1.0  # 0..1, the estimator's confidence (SheetState.quality)


@dataclass(slots=True)
class RollerSample:
    """Plain roller surface speeds (what RollerSpeeds carries)."""

    t: float
    driving: float
    driven: float
    driving_angle: float = math.nan  # rad, the driving shaft's unwrapped angle (nan: not known)
    driven_angle: float = math.nan  # rad, the driven shaft's


@dataclass
class ControllerConfig(SlipMapConfig, FuzzyConfig, PIConfig):
    """The controller's settings (SI), each described by its field (mts_core.fields.setting):
    the fuzzy_controller node's parameters of the same names are generated from them. The
    laws' own settings are their configs' (:class:`PIConfig`, :class:`FuzzyConfig`,
    :class:`SlipMapConfig`, defined beside the laws): this flat configuration is made of them,
    as the node's flat parameters are, and each law gets its own (:func:`law_config`)."""

    controller: str = setting("fuzzy4", "control law", choices=CONTROLLERS)
    target_speed: float = setting(0.060, "target sheet speed (the feedforward roller speed)", "m/s", 0.0, 1.0)
    control_period: float = setting(0.002, "nominal sample period", "s", 1e-4, 1.0)  # (first step, bad dt)
    stale_timeout: float = setting(
        0.05, "sheet/roller data older than this holds the feedforward", "s", 1e-3, 10.0
    )
    max_speed: float = setting(0.200, "command upper limit", "m/s", 1e-3, 1.0)
    min_speed: float = setting(0.0, "command lower limit", "m/s", 0.0, 1.0)
    max_rate: float = setting(2.0, "command rate limit", "m/s^2", 1e-4, 100.0)
    trim_limit: float = setting(0.030, "bound on |trim|", "m/s", 0.0, 1.0)
    accel_filter: float = 0.02  # s, time constant of the driven-roller acceleration filter
    hold_time: float = setting(
        1.0, "the trim is held this long after the sheet is lost (its tail is still in the nip), then reset",
        "s", 0.0, 3600.0,
    )  # fmt: skip
    min_quality: float = setting(
        MEASUREMENT_QUALITY,
        "sheet/state quality below which the estimate is no measurement (acquiring, extrapolated past "
        "overdue edges): the law holds",
        lo=0.0,
        hi=1.0,
    )
    # Normal tracking stays within 2.1 mm/s at 30-100 mm/s and 7.9 mm/s at 150 mm/s (docs/fuzzy.md)
    tracking_tolerance: float = setting(
        0.010,
        "the driving roller further than this from the last command is not following it (drive stopped "
        "or paused): the trim does not grow toward the gap (anti-windup)",
        "m/s", 1e-4, 1.0,
    )  # fmt: skip
    # off by default, on for the fused estimate (ESTIMATOR_DEFAULTS)
    slip_feedforward: bool = setting(
        False, "every law starts from the slip map's roller speed for the target at slip_map_force (the "
        "slipmap law's feed-forward) instead of the target itself: the trim corrects what the map misses",
    )  # fmt: skip
    # off by default, on for the fused estimate (ESTIMATOR_DEFAULTS): the adjuster's spring swings
    # the nip force with the rollers' run-out (+-19 % of 0.2 N on the test-bed), and the creep
    # with it; the load cells measure it (docs/fuzzy.md, "The nip force's feed-forward")
    force_feedforward: bool = setting(
        False, "with slip_feedforward, the slip map is read at the nip force the load cells measure "
        "(nip/force, the newest reading before the previous step, no older than force_timeout; else "
        "at slip_map_force), carried from slip_map_force by the map's local power law slip ~ N^-p "
        "(within half and twice slip_map_force)",
    )  # fmt: skip
    # off by default, on for the fused estimate (ESTIMATOR_DEFAULTS): a reading is 2-15 ms old
    # when a step reads it, 0.03-0.25 rad of the force's ripple at 150 mm/s (docs/fuzzy.md)
    force_by_angle: bool = setting(
        False, "force_feedforward: the force read is the one where the command acts (the shafts' angles "
        "half a period ahead) from a fit of the readings to a first harmonic in each shaft's angle "
        "(mts_core.control.nipforce), not the newest reading as it is; needs the shafts' angles",
    )  # fmt: skip
    # HX711-class ADCs convert at 10 or 80 Hz: 0.25 s is two and a half periods at 10 Hz (the
    # simulated rig's are at 80 Hz, 12.5 ms)
    force_timeout: float = setting(
        0.25, "force_feedforward: a nip/force reading older than this is not read (the slip map at "
        "slip_map_force, and a warning on /diagnostics)", "s", 1e-3, 10.0,
    )  # fmt: skip
    # off by default, on for the fused estimate (ESTIMATOR_DEFAULTS): its phase is that of the fused
    # estimate's lag (0.06 rad of shaft angle); on the counted lines' 0.3 s it makes fuzzy4 worse
    # (0.37 -> 0.52 % at 0.7 N, 60 mm/s)
    runout_feedforward: bool = setting(
        False, "every law's command carries a correction of the rollers' run-out, learned by shaft angle "
        "from the measured sheet speed (mts_core.control.runout; for the fused estimate); needs the "
        "shafts' angles",
    )  # fmt: skip
    runout_limit: float = setting(
        0.02, "run-out feed-forward: largest relative change of the command", lo=0.0, hi=0.1
    )
    # with the fused estimate's driving-shaft harmonic (its estimate then carries the creep's
    # ripple): on the test-bed's grid x 3 seeds 0.2 won 0.2 N at 30-90 mm/s for fuzzy4, where
    # 0.03 won none; 0.2 without the cap made 150 mm/s worse (docs/estimator.md has the figures)
    runout_gain: float = setting(
        0.2, "run-out feed-forward: the weights' step per radian the driving shaft turns, per unit "
        "relative error", "1/rad", 0.0, 10.0,
    )  # fmt: skip
    runout_max_rate: float = setting(
        1.8, "run-out feed-forward: the learning at most this fast per second (above it, from 90 mm/s "
        "at the default gain, the per-radian step falls as 1 / speed)", "1/s", 0.0, 100.0,
    )  # fmt: skip
    # off by default (the paper's fuzzy4 reads target - v_driven; 1 s for the fused estimate,
    # ESTIMATOR_DEFAULTS): the driven roller creeps
    # behind the sheet by its drag's slip (3.9 % at 0.7 N, 8 % at 0.3 N on the test-bed), which
    # an absolute error reads as the sheet running slow (docs/fuzzy.md)
    driven_creep_time: float = setting(
        0.0, "the driven roller's error a law reads is taken against its creep behind the sheet, "
        "learned while the sheet is measured as a low-pass (this time constant) of "
        "1 - v_driven / v_sheet: target - v_driven / (1 - creep); 0 = off (target - v_driven)",
        "s", 0.0, 100.0,
    )  # fmt: skip

    # off by default (slip_map_speed for the fused estimate, ESTIMATOR_DEFAULTS): the paper's laws
    # act with the gains they were tuned with everywhere
    gain_schedule: str = setting(
        "none", "every law's action (fuzzy output, pi's kp and ki, slipmap's ki_map) is scaled from the "
        "point its gains were tuned at (0.7 N, 60 mm/s) to the local one (slip_map_force, the target): "
        "slip_map by the nip's loop gain d(sheet speed)/d(roller speed) there over the local one, both "
        "read from the slip map; speed by the target over 60 mm/s (the same action per radian the "
        "shafts turn); slip_map_speed by both; none = 1",
        choices=GAIN_SCHEDULES,
    )  # fmt: skip
    gain_schedule_limit: float = setting(
        4.0, "gain_schedule: the scale is kept within [1 / this, this]", lo=1.0, hi=10.0
    )

    def check(self) -> str | None:
        """Reason the configuration is refused, or None."""
        if self.controller not in CONTROLLERS:
            return f"controller {self.controller!r} is not one of {', '.join(CONTROLLERS)}"
        if self.gain_schedule not in GAIN_SCHEDULES:
            return f"gain_schedule {self.gain_schedule!r} is not one of {', '.join(GAIN_SCHEDULES)}"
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
            "slip_map_force",
            "ki_map",
            "runout_limit",
            "force_timeout",
            "runout_gain",
            "runout_max_rate",
            "driven_creep_time",
            "gain_schedule_limit",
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
        if not 0.0 <= self.runout_limit <= 0.1:
            return f"runout_limit must be in [0, 0.1], got {self.runout_limit}"
        if not 0.0 <= self.runout_gain <= 10.0:
            return f"runout_gain must be in [0, 10] per rad, got {self.runout_gain}"
        if not 0.0 <= self.runout_max_rate <= 100.0:
            return f"runout_max_rate must be in [0, 100] per s, got {self.runout_max_rate}"
        if self.driven_creep_time < 0:
            return f"driven_creep_time must be >= 0 s, got {self.driven_creep_time}"
        if not 1.0 <= self.gain_schedule_limit <= 10.0:
            return f"gain_schedule_limit must be in [1, 10], got {self.gain_schedule_limit}"
        if self.hold_time < 0:
            return f"hold_time must be >= 0 s, got {self.hold_time}"
        if not 0.0 <= self.min_speed < self.max_speed:
            return f"need 0 <= min_speed < max_speed, got {self.min_speed}, {self.max_speed}"
        if not self.min_speed <= self.target_speed <= self.max_speed:
            return f"target_speed {self.target_speed} m/s is outside [{self.min_speed}, {self.max_speed}] m/s"
        return None


# the settings the fuzzy_controller node exposes as parameters of the same names (generated
# from the fields), and a user may set (--set controller.NAME=VALUE)
NODE_SETTINGS = (
    "controller", "target_speed", "rule_base_dir", "fuzzy2_file", "fuzzy4_file", "semantics", "control_period",
    "stale_timeout", "max_speed", "min_speed", "max_rate", "kp", "ki", "trim_limit", "hold_time", "min_quality",
    "tracking_tolerance", "slip_map_file", "slip_map_force", "ki_map", "slip_feedforward", "force_feedforward",
    "force_by_angle", "force_timeout", "runout_feedforward",
    "runout_limit", "runout_gain", "runout_max_rate", "driven_creep_time", "gain_schedule",
    "gain_schedule_limit",
)  # fmt: skip


# The settings whose default depends on the estimate the controller is fed (the
# line_velocity_estimator's method), by method: the one place they are decided. A method not
# listed takes the paper's (the fields' defaults: every one off). Each is designed for the
# fused estimate (docs/fuzzy.md, "Defaults by estimator"): the run-out feed-forward's phase is
# that of its lag (on the counted lines' 0.3 s it makes fuzzy4 worse, 0.37 -> 0.52 % at 0.7 N,
# 60 mm/s), and the creep, the slip map's start and the schedule were measured on it. Every
# place that builds a controller for a known estimator applies them under the user's own
# settings (estimator_defaults): the core loop, the experiments' keys, the graph.
ESTIMATOR_DEFAULTS: dict[str, dict[str, Any]] = {
    "fused": {
        "runout_feedforward": True,
        "slip_feedforward": True,
        "force_feedforward": True,
        "force_by_angle": True,
        # with the nip force's swing taken by force_feedforward, what is left to the run-out
        # feed-forward is the driving roller's own run-out, 38 um on 10 mm (0.38 %): bounded
        # near it, it no longer learns a first sheet's start as run-out (docs/fuzzy.md)
        "runout_limit": 0.005,
        # and so it need not learn as fast as when it carried the force's swing: at 1.8 per s
        # (a time constant of 1.6 turns at 150 mm/s) its learning rode fuzzy4's own trim swing,
        # which follows the driven roller's creep ripple and so the shafts' relative phase;
        # 0.6 is too slow for a first sheet at 90 mm/s (docs/fuzzy.md, "How fast the run-out
        # feed-forward learns")
        "runout_max_rate": 0.9,
        "driven_creep_time": 1.0,
        "gain_schedule": "slip_map_speed",
    },
}


def paper_settings() -> dict[str, Any]:
    """The paper's values of every estimator-dependent setting (the fields' defaults): what a
    run pins to reproduce the paper's controller on any estimate."""
    names = {n for d in ESTIMATOR_DEFAULTS.values() for n in d}
    return {f.name: f.default for f in fields(ControllerConfig) if f.name in names}


def estimator_defaults(method: str) -> dict[str, Any]:
    """The controller settings whose default differs from the field's for an estimator
    ``method`` (kalman | counting | fused; '' or any other: none), name -> value: applied
    under a run's explicit settings, which win."""
    return dict(ESTIMATOR_DEFAULTS.get(method, {}))


def config_for(method: str, **settings: Any) -> ControllerConfig:
    """A ControllerConfig for a controller fed by estimator ``method``: ``settings`` over the
    method's defaults (:func:`estimator_defaults`) over the fields'."""
    return ControllerConfig(**{**estimator_defaults(method), **settings})


def uses_slip_map_gain(cfg: ControllerConfig) -> bool:
    """gain_schedule reads the slip map's loop gain."""
    return cfg.gain_schedule in ("slip_map", "slip_map_speed")


def law_class(cfg: ControllerConfig) -> type[Law]:
    """The law ``cfg.controller`` names (ValueError naming it when unknown)."""
    law = LAWS.get(cfg.controller)
    if law is None:
        raise ValueError(f"controller {cfg.controller!r} is unknown")
    return law


def law_config(cfg: ControllerConfig, law: type[Law]) -> Any:
    """``law``'s own settings, taken from the flat ``cfg`` (None for a law that reads none)."""
    if law.config is None:
        return None
    return law.config(**{f.name: getattr(cfg, f.name) for f in fields(law.config)})


def rule_base_dir(cfg: ControllerConfig) -> Path:
    """The directory the rule bases are read from."""
    from mts_core.data import data_dir

    return Path(cfg.rule_base_dir) if cfg.rule_base_dir else data_dir()


def make_law(cfg: ControllerConfig) -> Law:
    """The law ``cfg.controller`` names, with its settings, its rule base or slip map loaded
    (ValueError naming the file and the problem)."""
    law = law_class(cfg)
    return law.from_config(law_config(cfg, law), rule_base_dir(cfg))


def law_files(cfg: ControllerConfig) -> list[Path]:
    """Every file a controller of ``cfg`` reads (its law's, and the slip map of
    slip_feedforward): a result computed with it is valid while none of them changed."""
    law = law_class(cfg)
    files = law.input_files(law_config(cfg, law), rule_base_dir(cfg))
    if cfg.slip_feedforward or uses_slip_map_gain(cfg):
        files += slip_map_files(cfg)
    return files


@dataclass(slots=True)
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
