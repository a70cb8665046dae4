"""Roller-speed control laws (ROS-free): fuzzy2, fuzzy4, pi, open_loop, slipmap.

One :class:`Controller` runs every law the same way, once per sample::

    command, state = controller.step(t, sheet, rollers)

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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from mts_core.fuzzy import ScaledEvaluator, evaluator, load_rule_base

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


def default_rule_base_dir() -> Path:
    """mts_bringup/config in the source tree (the installed share dir is found by the node)."""
    return Path(__file__).resolve().parents[4] / "mts_bringup" / "config"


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
    rule_base_dir: str = ""  # '' = default_rule_base_dir()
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
class _Fuzzy:
    evaluator: ScaledEvaluator
    inputs: list[str]


@dataclass
class Controller:
    """One control law, stepped once per sample (see the module docstring)."""

    config: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        reason = self.config.check()
        if reason is not None:
            raise ValueError(reason)
        self._fuzzy: dict[str, _Fuzzy] = {}
        self.reset()
        if self.config.controller in ("fuzzy2", "fuzzy4"):
            self._load(self.config.controller)
        self.slip_map: SlipMap | None = None
        if self.config.controller == "slipmap":
            self._load_map()

    def _load_map(self) -> SlipMap:
        if self.slip_map is None:
            c = self.config
            d = Path(c.rule_base_dir) if c.rule_base_dir else default_rule_base_dir()
            self.slip_map = SlipMap.load(c.slip_map_file or d / "slip_map.csv")
        return self.slip_map

    # ------------------------------------------------------------------ configuration
    def _load(self, kind: str) -> _Fuzzy:
        if kind not in self._fuzzy:
            d = Path(self.config.rule_base_dir) if self.config.rule_base_dir else default_rule_base_dir()
            fname = self.config.fuzzy2_file if kind == "fuzzy2" else self.config.fuzzy4_file
            model = load_rule_base(d / fname)
            want = 2 if kind == "fuzzy2" else 4
            if len(model.inputs) != want or len(model.outputs) != 1:
                raise ValueError(
                    f"{d / fname}: {kind} needs {want} inputs and 1 output, "
                    f"got {model.input_names} -> {model.output_names}"
                )
            self._fuzzy[kind] = _Fuzzy(evaluator(model, self.config.semantics), model.input_names)
        return self._fuzzy[kind]

    def set_controller(self, kind: str) -> None:
        """Switch law (bumplessly: the trim is kept). Raises ValueError naming the problem."""
        if kind not in CONTROLLERS:
            raise ValueError(f"controller {kind!r} is not one of {', '.join(CONTROLLERS)}")
        if kind in ("fuzzy2", "fuzzy4"):
            self._load(kind)
        if kind == "slipmap":
            self._load_map()
        self.config.controller = kind
        if kind == "open_loop":
            self.trim = 0.0

    def set_target(self, speed: float) -> None:
        if not (math.isfinite(speed) and self.config.min_speed <= speed <= self.config.max_speed):
            raise ValueError(
                f"target speed {speed} m/s is outside [{self.config.min_speed}, {self.config.max_speed}] m/s"
            )
        self.config.target_speed = float(speed)

    def reset(self) -> None:
        self.trim = 0.0
        self.integral = 0.0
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

    def step(
        self, t: float, sheet: SheetLike | None, rollers: RollersLike | None
    ) -> tuple[float, dict[str, Any]]:
        cfg = self.config
        kind = cfg.controller
        target = cfg.target_speed
        ff = target
        if kind == "slipmap":
            ff = self._load_map().roller_speed(cfg.normal_force, target)
        state: dict[str, Any] = {
            "controller": kind,
            "target_speed": target,
            "feedforward": ff,
            "trim": self.trim,
            "error": 0.0,
            "sheet_acceleration": 0.0,
            "input_names": [],
            "inputs": [],
            "stale_input": False,
            "saturated": False,
            "rate_limited": False,
            "no_rule_fired": False,
            "stale_reason": "",
        }
        if not math.isfinite(t):
            self.invalid_inputs += 1
            cmd = self.last_command if self.last_command is not None else target
            state.update(command=cmd, stale_input=True, stale_reason="non-finite time")
            return cmd, state
        if self.last_t is not None and t < self.last_t:
            self.backwards += 1
            cmd = self.last_command if self.last_command is not None else target
            state.update(command=cmd, stale_input=True, stale_reason="time went backwards")
            return cmd, state
        dt = cfg.control_period if self.last_t is None or t == self.last_t else t - self.last_t
        dt = min(dt, 10.0 * cfg.control_period)  # a long gap must not integrate a huge step
        self.last_t = t

        stale = ""
        if rollers is not None:
            if finite(rollers.t, rollers.driving, rollers.driven):
                self._driven_acceleration(rollers)
            else:
                self.invalid_inputs += 1
                rollers = None
        if sheet is None:
            stale = "no sheet state"
        elif not finite(sheet.t, sheet.velocity, sheet.acceleration):
            self.invalid_inputs += 1
            stale = "non-finite sheet state"
        elif not sheet.sheet_present:
            stale = "sheet absent"
        elif getattr(sheet, "quality", 1.0) < cfg.min_quality:
            stale = f"measurement quality {getattr(sheet, 'quality', 1.0):.2f} below {cfg.min_quality}"
        elif t - sheet.t > cfg.stale_timeout:
            stale = f"sheet state {t - sheet.t:.3f} s old (> {cfg.stale_timeout} s)"
        elif kind == "fuzzy4" and (rollers is None or t - rollers.t > cfg.stale_timeout):
            stale = "roller speeds missing or stale"

        trim = self.trim
        if stale:
            # bumpless: hold what the law has learned (the sheet's tail is still in the nip
            # after the last printed line has passed the sensors); forget it only once the
            # sheet has been absent for hold_time
            self.stale_count += 1
            if stale in ("sheet absent", "no sheet state"):
                if self._absent_since is None:
                    self._absent_since = t
                if t - self._absent_since >= cfg.hold_time:
                    self.trim = 0.0
                    self.integral = 0.0
            if kind == "open_loop":
                self.trim = 0.0
            cmd_raw = ff + self.trim
            state["stale_input"] = True
            state["stale_reason"] = stale
        else:
            assert sheet is not None
            self._absent_since = None
            e = target - sheet.velocity
            state["error"] = e
            state["sheet_acceleration"] = sheet.acceleration
            grow = 0.0  # sign of the requested trim change, for anti-windup
            if kind == "open_loop":
                trim = 0.0
                state["input_names"] = ["error", "sheet_acceleration"]
                state["inputs"] = [e, sheet.acceleration]
            elif kind == "pi":
                self.integral_candidate = self.integral + cfg.ki * e * dt
                trim = cfg.kp * e + self.integral_candidate
                grow = e
                state["input_names"] = ["error"]
                state["inputs"] = [e]
            elif kind == "slipmap":
                trim = self.trim + cfg.ki_map * e * dt
                grow = e
                state["input_names"] = ["error"]
                state["inputs"] = [e]
            else:
                fz = self._load(kind)
                if kind == "fuzzy2":
                    x = [e, sheet.acceleration]
                else:
                    assert rollers is not None
                    x = [e, sheet.acceleration, target - rollers.driven, self.driven_accel]
                out, nf = fz.evaluator.evaluate(x)
                rate = out[0]
                if nf[0]:
                    self.no_fire_count += 1
                    state["no_rule_fired"] = True
                trim = self.trim + dt * rate
                grow = rate
                state["input_names"] = fz.inputs
                state["inputs"] = x
            trim = max(-cfg.trim_limit, min(cfg.trim_limit, trim))
            cmd_raw = ff + trim
            # anti-windup: do not accept growth that the saturation will clip anyway
            clipped_hi = cmd_raw > cfg.max_speed and grow > 0
            clipped_lo = cmd_raw < cfg.min_speed and grow < 0
            if not (clipped_hi or clipped_lo):
                self.trim = trim if kind in ("fuzzy2", "fuzzy4", "slipmap") else 0.0
                if kind == "pi":
                    self.integral = max(-cfg.trim_limit, min(cfg.trim_limit, self.integral_candidate))
            if kind == "pi":
                self.trim = trim
        cmd = min(cfg.max_speed, max(cfg.min_speed, cmd_raw))
        state["saturated"] = cmd != cmd_raw
        if self.last_command is not None:
            step_max = cfg.max_rate * dt
            if cmd > self.last_command + step_max:
                cmd = self.last_command + step_max
                state["rate_limited"] = True
            elif cmd < self.last_command - step_max:
                cmd = self.last_command - step_max
                state["rate_limited"] = True
        self.last_command = cmd
        state["trim"] = cmd_raw - ff
        state["command"] = cmd
        return cmd, state


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


__all__ = [
    "CONTROLLERS",
    "Controller",
    "ControllerConfig",
    "RollerSample",
    "RollersLike",
    "SheetLike",
    "SheetSample",
    "default_rule_base_dir",
]
