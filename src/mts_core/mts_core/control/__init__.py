"""Roller-speed control laws (ROS-free): fuzzy2, fuzzy4, pi, open_loop, slipmap.

One :class:`Controller` runs every law the same way, once per sample::

    command, step = controller.step(t, sheet, rollers)      # step: a ControlStep

and takes a new configuration bumplessly with ``controller.reconfigure(config)``. The laws
are classes of :mod:`mts_core.control.laws`, one each.

``sheet`` is anything with ``t`` (s, the sample instant), ``velocity`` (m/s),
``acceleration`` (m/s^2) and ``sheet_present``; ``rollers`` anything with ``t``,
``driving`` and ``driven`` (surface speeds, m/s); either may be None (absent).

The command is ``feedforward + trim`` with feedforward = target sheet speed (m/s):

* open_loop: trim = 0 (the sheet runs slow by the slip);
* pi: trim = kp*e + ki*integral(e), e = target - v_sheet;
* fuzzy2 / fuzzy4: the rule base gives a trim RATE (m/s^2) that is integrated,
  trim += dt * rate (a fuzzy PI in velocity form: zero steady-state error against a
  constant slip). fuzzy4 adds the driven-roller surface-speed error (target - v_driven) and
  its acceleration (a filtered finite difference of the driven speed).

* slipmap: the paper's "compensation method" made a law: the feedforward is the roller speed
  a slip map says the sheet needs to move at the target under the set normal force
  (:class:`SlipMap`, built from ``mts sweep`` results), and trim = ki_map * integral(e) corrects
  what the map does not know (a slow integrator: the line sensors lag, docs/fuzzy.md).

Then saturation to [min_speed, max_speed] and a rate limit max_rate (m/s^2) on the command.
Integration stops while the command is clipped in the direction it would grow (anti-windup),
and |trim| <= trim_limit. Stale input -- no sheet, sheet_present false, or sheet (or, for
fuzzy4, roller) data older than stale_timeout -- holds the command bumplessly (feedforward
plus the trim learned so far, frozen; the trim is reset only after the sheet has been absent
for ``hold_time``: the sheet's tail is still in the nip when its last printed line has passed
the sensors) and sets ``stale_input``. Non-finite inputs are dropped
and counted (``invalid_inputs``) and treated as stale for that step. If no fuzzy rule fires,
the trim rate is the rule base's documented no-fire value (0: hold) and ``no_rule_fired``
is set. ``step`` never raises on bad sample data.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from mts_core.data import data_dir

CONTROLLERS = ("fuzzy2", "fuzzy4", "pi", "open_loop", "slipmap")


class SlipMap:
    """Roller speed needed for a sheet speed, from measured open-loop runs (m/s, N).

    Rows (normal force N, roller speed, sheet speed) as ``mts sweep`` writes them
    (results.csv: normal_force_n, roller_speed_mps, sheet_speed_mps; other columns and
    '#' comment lines are ignored). For a force the sheet
    speed rises with the roller speed, so the map is inverted by linear interpolation
    (beyond the measured speeds: the nearest row's ratio); between forces it is interpolated
    linearly in N (outside: the nearest force).
    """

    def __init__(self, rows: list[tuple[float, float, float]], source: str = "") -> None:
        by_force: dict[float, list[tuple[float, float]]] = {}
        for n, vr, vs in rows:
            if not all(math.isfinite(x) for x in (n, vr, vs)) or vr <= 0 or vs <= 0:
                raise ValueError(f"{source}: slip map row ({n}, {vr}, {vs}) must be finite and positive")
            by_force.setdefault(float(n), []).append((float(vs), float(vr)))
        if not by_force:
            raise ValueError(f"{source}: the slip map has no rows")
        self.forces = sorted(by_force)
        self._curves = {f: sorted(by_force[f]) for f in self.forces}
        for f, pts in self._curves.items():
            if any(b[1] <= a[1] for a, b in zip(pts, pts[1:], strict=False)):
                raise ValueError(f"{source}: at {f} N the sheet speed does not rise with the roller speed")

    @classmethod
    def load(cls, path: str | Path) -> SlipMap:
        import csv

        p = Path(path)
        try:
            with open(p, newline="", encoding="utf-8") as f:
                lines = [ln for ln in f if ln.strip() and not ln.lstrip().startswith("#")]
            rows = [
                (float(r["normal_force_n"]), float(r["roller_speed_mps"]), float(r["sheet_speed_mps"]))
                for r in csv.DictReader(lines)
            ]
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(
                f"{p}: cannot read the slip map (normal_force_n, roller_speed_mps, sheet_speed_mps): {e}"
            ) from e
        return cls(rows, str(p))

    def _at_force(self, f: float, sheet_speed: float) -> float:
        pts = self._curves[f]
        vs = [p[0] for p in pts]
        if sheet_speed <= vs[0]:
            return sheet_speed * pts[0][1] / pts[0][0]
        if sheet_speed >= vs[-1]:
            return sheet_speed * pts[-1][1] / pts[-1][0]
        i = bisect_right(vs, sheet_speed)
        (s0, r0), (s1, r1) = pts[i - 1], pts[i]
        return r0 + (r1 - r0) * (sheet_speed - s0) / (s1 - s0)

    def roller_speed(self, normal_force: float, sheet_speed: float) -> float:
        """m/s, the roller speed for ``sheet_speed`` (m/s) at ``normal_force`` (N)."""
        fs = self.forces
        if normal_force <= fs[0] or len(fs) == 1:
            return self._at_force(fs[0], sheet_speed)
        if normal_force >= fs[-1]:
            return self._at_force(fs[-1], sheet_speed)
        i = bisect_right(fs, normal_force)
        f0, f1 = fs[i - 1], fs[i]
        w = (normal_force - f0) / (f1 - f0)
        return (1 - w) * self._at_force(f0, sheet_speed) + w * self._at_force(f1, sheet_speed)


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
    min_quality: float = 0.6  # below: the estimate is no measurement (acquiring, extrapolated): hold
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


class Controller:
    """One control law, stepped once per sample (see the module docstring)."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        reason = self.config.check()
        if reason is not None:
            raise ValueError(reason)
        self.law: Law = make_law(self.config, self._rule_base_dir(self.config))
        self.reset()

    @staticmethod
    def _rule_base_dir(cfg: ControllerConfig) -> Path:
        return Path(cfg.rule_base_dir) if cfg.rule_base_dir else data_dir()

    # ------------------------------------------------------------------ configuration
    def reconfigure(self, config: ControllerConfig) -> None:
        """Take a new configuration (law, gains, limits, files) bumplessly: what the laws
        learned (trim, integral) and the time and command history are kept; the open loop
        drops the trim. A configuration that is refused (ValueError naming the problem: a bad
        value, a rule base or slip map that does not load) changes nothing."""
        reason = config.check()
        if reason is not None:
            raise ValueError(reason)
        law = make_law(config, self._rule_base_dir(config))  # its files read afresh
        self.config, self.law = config, law
        if law.name == "open_loop":
            self.state.trim = 0.0

    def set_controller(self, kind: str) -> None:
        """Switch law (bumplessly). Raises ValueError naming the problem."""
        if kind not in CONTROLLERS:
            raise ValueError(f"controller {kind!r} is not one of {', '.join(CONTROLLERS)}")
        self.reconfigure(replace(self.config, controller=kind))

    def set_target(self, speed: float) -> None:
        if not (math.isfinite(speed) and self.config.min_speed <= speed <= self.config.max_speed):
            raise ValueError(
                f"target speed {speed} m/s is outside [{self.config.min_speed}, {self.config.max_speed}] m/s"
            )
        self.config.target_speed = float(speed)

    @property
    def trim(self) -> float:
        """m/s, the trim the law has learned."""
        return self.state.trim

    def reset(self) -> None:
        self.state = LawState()
        self.last_t: float | None = None
        self.last_command: float | None = None
        self._driven_prev: tuple[float, float] | None = None
        self.driven_accel = 0.0
        self.invalid_inputs = 0
        self.backwards = 0
        self.no_fire_count = 0
        self.stale_count = 0
        self._absent_since: float | None = None

    # ------------------------------------------------------------------ the law
    def _driven_acceleration(self, rollers: RollersLike) -> None:
        if self._driven_prev is not None:
            t0, v0 = self._driven_prev
            dt = rollers.t - t0
            if dt > 0:
                raw = (rollers.driven - v0) / dt
                alpha = dt / (self.config.accel_filter + dt)
                accel = self.driven_accel + alpha * (raw - self.driven_accel)
                if math.isfinite(accel):  # a finite but absurd speed jump must not poison the filter
                    self.driven_accel = accel
                else:
                    self.invalid_inputs += 1
        self._driven_prev = (rollers.t, rollers.driven)

    def _stale(self, t: float, sheet: SheetLike | None, rollers: RollersLike | None) -> str:
        """Why the input cannot be used this step ('' when it can)."""
        cfg = self.config
        if sheet is None:
            return "no sheet state"
        if not finite(sheet.t, sheet.velocity, sheet.acceleration):
            self.invalid_inputs += 1
            return "non-finite sheet state"
        if not sheet.sheet_present:
            return "sheet absent"
        quality = getattr(sheet, "quality", 1.0)
        if quality < cfg.min_quality:
            return f"measurement quality {quality:.2f} below {cfg.min_quality}"
        if t - sheet.t > cfg.stale_timeout:
            return f"sheet state {t - sheet.t:.3f} s old (> {cfg.stale_timeout} s)"
        if self.law.needs_rollers and (rollers is None or t - rollers.t > cfg.stale_timeout):
            return "roller speeds missing or stale"
        return ""

    def step(
        self, t: float, sheet: SheetLike | None, rollers: RollersLike | None
    ) -> tuple[float, ControlStep]:
        cfg = self.config
        law = self.law
        target = cfg.target_speed
        ff = law.feedforward(cfg, target)
        out = ControlStep(controller=law.name, target_speed=target, feedforward=ff, trim=self.state.trim)
        if not math.isfinite(t):
            self.invalid_inputs += 1
            out.command = self.last_command if self.last_command is not None else target
            out.stale_input, out.stale_reason = True, "non-finite time"
            return out.command, out
        if self.last_t is not None and t < self.last_t:
            self.backwards += 1
            out.command = self.last_command if self.last_command is not None else target
            out.stale_input, out.stale_reason = True, "time went backwards"
            return out.command, out
        dt = cfg.control_period if self.last_t is None or t == self.last_t else t - self.last_t
        dt = min(dt, 10.0 * cfg.control_period)  # a long gap must not integrate a huge step
        self.last_t = t

        if rollers is not None:
            if finite(rollers.t, rollers.driving, rollers.driven):
                self._driven_acceleration(rollers)
            else:
                self.invalid_inputs += 1
                rollers = None
        stale = self._stale(t, sheet, rollers)
        st = self.state
        if stale:
            # bumpless: hold what the law has learned (the sheet's tail is still in the nip
            # after the last printed line has passed the sensors); forget it only once the
            # sheet has been absent for hold_time
            self.stale_count += 1
            if stale in ("sheet absent", "no sheet state"):
                if self._absent_since is None:
                    self._absent_since = t
                if t - self._absent_since >= cfg.hold_time:
                    st.trim = 0.0
                    st.integral = 0.0
            if not law.holds_trim:
                st.trim = 0.0
            cmd_raw = ff + st.trim
            out.stale_input, out.stale_reason = True, stale
        else:
            assert sheet is not None
            self._absent_since = None
            e = target - sheet.velocity
            out.error, out.sheet_acceleration = e, sheet.acceleration
            driven_error = target - rollers.driven if rollers is not None else 0.0
            p = law.propose(cfg, st, LawInputs(e, sheet.acceleration, driven_error, self.driven_accel, dt))
            if p.no_rule_fired:
                self.no_fire_count += 1
                out.no_rule_fired = True
            out.input_names, out.inputs = p.input_names, p.inputs
            trim = max(-cfg.trim_limit, min(cfg.trim_limit, p.trim))
            cmd_raw = ff + trim
            # anti-windup: do not accept growth that the saturation will clip anyway
            clipped = (cmd_raw > cfg.max_speed and p.grow > 0) or (cmd_raw < cfg.min_speed and p.grow < 0)
            law.accept(cfg, st, p, trim, clipped)
        cmd = min(cfg.max_speed, max(cfg.min_speed, cmd_raw))
        out.saturated = cmd != cmd_raw
        if self.last_command is not None:
            step_max = cfg.max_rate * dt
            if cmd > self.last_command + step_max:
                cmd = self.last_command + step_max
                out.rate_limited = True
            elif cmd < self.last_command - step_max:
                cmd = self.last_command - step_max
                out.rate_limited = True
        self.last_command = cmd
        out.trim = cmd_raw - ff
        out.command = cmd
        return cmd, out


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


from mts_core.control.laws import Law, LawInputs, LawState, make_law  # noqa: E402

__all__ = [
    "CONTROLLERS",
    "ControlStep",
    "Controller",
    "ControllerConfig",
    "RollerSample",
    "RollersLike",
    "SheetLike",
    "SheetSample",
]
