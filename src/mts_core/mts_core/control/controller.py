"""The :class:`Controller`: one control law stepped once per sample, with saturation, rate
limit, anti-windup and the stale-input hold (see :mod:`mts_core.control`)."""

from __future__ import annotations

import math

from mts_core.control.config import (
    GAIN_TUNED_FORCE,
    GAIN_TUNED_SPEED,
    ControllerConfig,
    ControlStep,
    RollersLike,
    SheetLike,
    make_law,
    uses_slip_map_gain,
)
from mts_core.control.laws import Law, LawInputs, LawState, slip_map_files
from mts_core.control.nipforce import NipForceFit
from mts_core.control.runout import ROLLER_RADIUS, RunoutFeedforward
from mts_core.control.slipmap import SlipMap
from mts_core.values import finite


class Controller:
    """One control law, stepped once per sample (see :mod:`mts_core.control`).

    ``last_command`` (m/s): the command the actuator starts from, so the rate limit ramps the
    first command from it (0.0: the rollers at rest); None, no command history: the first
    command is not rate-limited.
    """

    def __init__(self, config: ControllerConfig | None = None, last_command: float | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        reason = self.config.check()
        if reason is not None:
            raise ValueError(reason)
        self.law: Law = make_law(self.config)
        self.slip_map = self._slip_map(self.config)
        # the driving roller's run-out, learned by shaft angle: the roller's, kept across
        # resets and law changes
        self.runout = RunoutFeedforward(
            self.config.runout_limit, self.config.runout_gain, self.config.runout_max_rate
        )
        # the nip force's harmonics by shaft angle (force_by_angle): the rollers', likewise kept
        self.force_fit = NipForceFit()
        self._gain_at: tuple[float, float, float] | None = None  # (force, target, scale) last computed
        self.reset(last_command)

    @staticmethod
    def _slip_map(cfg: ControllerConfig) -> SlipMap | None:
        """The slip map of ``slip_feedforward`` and ``gain_schedule`` (None when both are off);
        ValueError naming the file."""
        if not (cfg.slip_feedforward or uses_slip_map_gain(cfg)):
            return None
        return SlipMap.load(slip_map_files(cfg)[0])

    # ------------------------------------------------------------------ configuration
    def reconfigure(self, config: ControllerConfig) -> None:
        """Take a new configuration (law, gains, limits, files) bumplessly: what the laws
        learned (trim, integral) and the time and command history are kept; the open loop
        drops the trim. A configuration that is refused (ValueError naming the problem: a bad
        value, a rule base or slip map that does not load) changes nothing."""
        reason = config.check()
        if reason is not None:
            raise ValueError(reason)
        law = make_law(config)  # its files read afresh
        slip_map = self._slip_map(config)
        self.config, self.law, self.slip_map = config, law, slip_map
        self._gain_at = None
        self.runout.limit = config.runout_limit
        self.runout.gain, self.runout.max_rate = config.runout_gain, config.runout_max_rate
        if not law.holds_trim:  # the open loop starts without a trim
            self.state.trim = 0.0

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

    def reset(self, last_command: float | None = None) -> None:
        """Forget what the law learned, the time and command history and the counters;
        ``last_command`` as in the constructor. What is the rollers' is kept: the run-out's
        weights and the nip force's fit (its counts too)."""
        self.state = LawState()
        self.last_t: float | None = None
        self.last_command: float | None = last_command
        self._driven_prev: tuple[float, float] | None = None
        self.driven_accel = 0.0
        self.driven_creep = 0.0  # the driven roller's creep behind the sheet (driven_creep_time)
        self.driven_creep_seen = 0.0  # s of samples it was learned from
        # the load cells' nip force, (t, N): the newest two readings. force_feedforward reads
        # the newest stamped before the previous step (by more than STAMP_TOLERANCE): a
        # conversion within the sample's own period comes with the sample (or, its instant a
        # float's drift past the previous sample, with the next one), and in the graph it may
        # or may not reach the controller before the sample's sheet state; read only from a
        # later step, a run is the same whatever the order of delivery (and the core loop is
        # the lockstep graph's twin)
        self._forces: list[tuple[float, float]] = []
        # force_by_angle: the readings not yet fitted, and the roller samples' shaft angles
        # (t, driving, driven) their instants are interpolated between
        self._force_queue: list[tuple[float, float]] = []
        self._angles: list[tuple[float, float, float]] = []
        self._fitted_t = math.nan  # the stamp of the newest reading the fit took
        self.nip_force = math.nan  # N, the force the last step read the slip map at (nan: slip_map_force)
        # N, the last step's reading when it was beyond FORCE_SPAN (nan: within)
        self.nip_force_beyond = math.nan
        self.force_clamped = 0  # steps whose measured force was outside [1/2, 2] x slip_map_force
        self.force_missing = 0  # force_feedforward steps with no reading fresh enough: slip_map_force read
        self.invalid_inputs = 0
        self.backwards = 0
        self.no_fire_count = 0
        self.stale_count = 0
        self.tracking_holds = 0  # steps whose trim growth was refused: the drive not following
        self._absent_since: float | None = None

    # ------------------------------------------------------------------ the nip force
    # the measured force is read within this factor of slip_map_force either way: a reading
    # beyond (the nip opened, a load cell unplugged or untared) is no force the map can carry to
    FORCE_SPAN = 2.0
    # s: a reading stamped this close to the previous step (or after it) is not read until the
    # step after: a conversion on a sample instant, in integer ns in the graph and a float sum in
    # the core loop, may come with either sample (conversions and samples are otherwise at least
    # 0.5 ms apart: 80 Hz against 500 Hz)
    STAMP_TOLERANCE = 1e-6
    ANGLE_HISTORY = 16  # roller samples (and readings awaiting the fit) kept: 30 ms at 500 Hz
    # a reading's angles are interpolated between two roller samples at most this many control
    # periods apart (a gap in the samples: not across it)
    ANGLE_GAP = 10.0

    def observe_force(self, t: float, force: float) -> None:
        """The load cells' total nip force ``force`` (N) measured at ``t`` (s), for
        ``force_feedforward``. A reading that is not finite is dropped and counted
        (``invalid_inputs``); one stamped before the newest is counted (``backwards``) and
        starts the history again (a clock that restarted: the node's input gate drops such
        stamps until it resynchronises, then passes them on)."""
        if not (math.isfinite(t) and math.isfinite(force)):
            self.invalid_inputs += 1
            return
        if self._forces and t < self._forces[-1][0]:
            self.backwards += 1
            self._forces = []
            self._force_queue = []
        self._forces = [*self._forces[-1:], (t, float(force))]
        if self.config.force_by_angle:
            self._force_queue = [*self._force_queue[-(self.ANGLE_HISTORY - 1) :], (t, float(force))]

    def _angles_at(self, t: float) -> tuple[float, float] | None:
        """rad, the shafts' angles (driving, driven) at ``t`` between the two roller samples
        around it (None: not within the samples kept, or those further apart than ANGLE_GAP
        periods)."""
        a = self._angles
        for i in range(len(a) - 1, 0, -1):
            t0, p0, q0 = a[i - 1]
            t1, p1, q1 = a[i]
            if t0 <= t <= t1:
                if t1 - t0 > self.ANGLE_GAP * self.config.control_period:
                    return None
                w = (t - t0) / (t1 - t0)
                return p0 + (p1 - p0) * w, q0 + (q1 - q0) * w
            if t1 < t:
                break
        return None

    def _fit_forces(self, rollers: RollersLike | None) -> None:
        """force_by_angle: the step's roller sample into the angles kept, and every reading a
        step may read (stamped before the previous step) into the fit, at its angles."""
        if rollers is not None and finite(rollers.t, rollers.driving_angle, rollers.driven_angle):
            if not self._angles or rollers.t > self._angles[-1][0]:
                self._angles = [*self._angles[-(self.ANGLE_HISTORY - 1) :],
                                (rollers.t, rollers.driving_angle, rollers.driven_angle)]  # fmt: skip
            elif rollers.t < self._angles[-1][0] - 1.0:  # a new run's clock
                self._angles = [(rollers.t, rollers.driving_angle, rollers.driven_angle)]
        before = self.last_t
        if before is None:
            return
        while self._force_queue and self._force_queue[0][0] < before - self.STAMP_TOLERANCE:
            tf, f = self._force_queue.pop(0)
            angles = self._angles_at(tf)
            if angles is not None:
                self.force_fit.update(f, *angles)
                self._fitted_t = tf

    def _force_at(self, t: float, rollers: RollersLike | None = None) -> float | None:
        """N, the newest measured force stamped before the previous step (STAMP_TOLERANCE) and
        no older than force_timeout at ``t`` (s); with ``force_by_angle``, once the fit has
        taken that reading, the force the readings' fit (mts_core.control.nipforce) gives at
        the shafts' angles where the command acts (half a period ahead, as the run-out's
        feed-forward reads them; the reading as it is when the fit has not taken it, its angles
        not known, or the rollers' not); within FORCE_SPAN of slip_map_force (counted, and kept
        in ``nip_force_beyond``, when it was not); None when there is none (the first step, no
        load cells, a stale reading)."""
        before = self.last_t
        if before is None:
            return None
        for tf, f in reversed(self._forces):
            if tf < before - self.STAMP_TOLERANCE:
                if t - tf > self.config.force_timeout:
                    return None
                if self.config.force_by_angle and rollers is not None and self._fitted_t == tf:
                    to = self._acting_angles(t, rollers, self._dt(t))
                    if finite(*to):
                        f = self.force_fit.force(*to)
                n0 = self.config.slip_map_force
                lo, hi = n0 / self.FORCE_SPAN, n0 * self.FORCE_SPAN
                if not lo <= f <= hi:
                    self.force_clamped += 1
                    self.nip_force_beyond = f
                    f = min(hi, max(lo, f))
                return f
        return None

    @staticmethod
    def _acting_angles(t: float, rollers: RollersLike, dt: float) -> tuple[float, float]:
        """rad, the shafts' angles (driving, driven) where a command sent at ``t`` (s) acts: half
        the step's period ``dt`` ahead, from the roller sample's angles at its rates (what the
        run-out's factor and force_by_angle's force are read at)."""
        lead = t - rollers.t + 0.5 * dt
        w1, w2 = rollers.driving / ROLLER_RADIUS, rollers.driven / ROLLER_RADIUS
        return rollers.driving_angle + w1 * lead, rollers.driven_angle + w2 * lead

    def _dt(self, t: float) -> float:
        """s, the step's period: the time since the last step (the control period at the first
        or a repeated one), at most 10 periods."""
        cfg = self.config
        dt = cfg.control_period if self.last_t is None or t == self.last_t else t - self.last_t
        return min(dt, 10.0 * cfg.control_period)  # a long gap must not integrate a huge step

    def feedforward(self, t: float, target: float, rollers: RollersLike | None = None) -> float:
        """m/s, the command the law's trim is added to at ``t`` (s): the law's own (the target),
        or with ``slip_feedforward`` the slip map's roller speed for ``target`` at the adjuster's
        force slip_map_force, or with ``force_feedforward`` too at the nip force the load cells
        measure (:meth:`SlipMap.roller_speed_at_force`), with ``force_by_angle`` the force the
        readings' fit gives where the command acts, by the shafts' angles of ``rollers`` (the
        step's roller sample)."""
        cfg = self.config
        self.nip_force = self.nip_force_beyond = math.nan
        if not (cfg.slip_feedforward and self.slip_map is not None):
            return self.law.feedforward(target)
        if not cfg.force_feedforward or not math.isfinite(t) or (self.last_t is not None and t < self.last_t):
            # (a step the time refuses holds the last command: nothing to read, nothing missed)
            return self.slip_map.roller_speed(cfg.slip_map_force, target)
        if cfg.force_by_angle:
            self._fit_forces(rollers)
        force = self._force_at(t, rollers)  # (before last_t moves)
        if force is None:
            self.force_missing += 1
            return self.slip_map.roller_speed(cfg.slip_map_force, target)
        self.nip_force = force
        return self.slip_map.roller_speed_at_force(cfg.slip_map_force, force, target)

    # ------------------------------------------------------------------ the law
    def gain_scale(self, target: float) -> float:
        """The factor every law's action is multiplied by (``gain_schedule``, 1 when none), from
        the point the gains were tuned at (GAIN_TUNED_FORCE, GAIN_TUNED_SPEED) to
        (slip_map_force, ``target``): the slip map's loop gain d(sheet speed)/d(roller speed)
        there over the local one (slip_map), ``target`` / GAIN_TUNED_SPEED (speed), or both;
        within [1 / gain_schedule_limit, gain_schedule_limit]."""
        cfg = self.config
        if cfg.gain_schedule == "none" or target <= 0.0:
            return 1.0
        at = self._gain_at
        if at is not None and at[0] == cfg.slip_map_force and at[1] == target:
            return at[2]
        k = 1.0
        if uses_slip_map_gain(cfg) and self.slip_map is not None:
            m = self.slip_map
            k = m.plant_gain(GAIN_TUNED_FORCE, GAIN_TUNED_SPEED) / m.plant_gain(cfg.slip_map_force, target)
        if cfg.gain_schedule in ("speed", "slip_map_speed"):
            k *= target / GAIN_TUNED_SPEED
        lim = cfg.gain_schedule_limit
        scale = min(lim, max(1.0 / lim, k)) if math.isfinite(k) and k > 0.0 else 1.0
        self._gain_at = (cfg.slip_map_force, target, scale)
        return scale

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

    # a sample beyond this creep is not learned from: a stalled or slipping driven roller is
    # not its creep (nor is a sheet below half its target: stuck, or starting)
    MAX_DRIVEN_CREEP = 0.3

    def _driven_error(self, target: float, v_sheet: float, rollers: RollersLike | None, dt: float) -> float:
        """m/s, the driven roller's error the law reads: target - v_driven, or with
        ``driven_creep_time`` against the creep it is learned to run behind the sheet by
        (1 - v_driven / v_sheet, low-passed while the sheet is measured), so its steady lag is
        not read as the sheet running slow (0 without rollers). Until ``driven_creep_time``
        of samples has been seen the low-pass is their running mean (its time constant the
        time seen): started from 0, it read a first sheet's 10 % creep at 0.2 N as the sheet
        running slow for a second."""
        if rollers is None:
            return 0.0
        tau = self.config.driven_creep_time
        if tau <= 0.0:
            return target - rollers.driven
        if v_sheet > 0.5 * target and rollers.driven > 0.0:  # not a sheet stuck or stopping
            c = 1.0 - rollers.driven / v_sheet
            if abs(c) <= self.MAX_DRIVEN_CREEP:  # beyond: a stall or a slip, not the creep
                self.driven_creep += dt / (min(tau, self.driven_creep_seen) + dt) * (c - self.driven_creep)
                self.driven_creep_seen += dt
        return target - rollers.driven / (1.0 - self.driven_creep)

    def _tracking_gap(self, t: float, rollers: RollersLike | None) -> float:
        """m/s, the last command minus the driving roller's measured speed (0 without a
        fresh roller speed or a command sent)."""
        if rollers is None or self.last_command is None or t - rollers.t > self.config.stale_timeout:
            return 0.0
        return self.last_command - rollers.driving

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
        if not math.isfinite(quality):  # NaN < min_quality is False: it would pass as good
            self.invalid_inputs += 1
            return "non-finite measurement quality"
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
        ff = self.feedforward(t, target, rollers)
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
        dt = self._dt(t)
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
            self.runout.forget_sheet()
            cmd_raw = ff + st.trim
            out.stale_input, out.stale_reason = True, stale
        else:
            assert sheet is not None
            self._absent_since = None
            e = target - sheet.velocity
            out.error, out.sheet_acceleration = e, sheet.acceleration
            driven_error = self._driven_error(target, sheet.velocity, rollers, dt)
            x = LawInputs(e, sheet.acceleration, driven_error, self.driven_accel, dt, self.gain_scale(target))
            p = law.propose(st, x)
            if p.no_rule_fired:
                self.no_fire_count += 1
                out.no_rule_fired = True
            out.input_names, out.inputs = p.input_names, p.inputs
            trim = max(-cfg.trim_limit, min(cfg.trim_limit, p.trim))
            cmd_raw = ff + trim
            # anti-windup: do not accept growth that the saturation will clip anyway
            clipped = (cmd_raw > cfg.max_speed and p.grow > 0) or (cmd_raw < cfg.min_speed and p.grow < 0)
            # nor growth toward a drive that is not following the command it was sent: stopped
            # (watchdog, e-stop, power stage off) or paused, the sheet slows and the error
            # grows, which the trim must not learn (+22 % command after a 1 s paused driver)
            gap = self._tracking_gap(t, rollers)
            lagging = (gap > cfg.tracking_tolerance and p.grow > 0) or (
                gap < -cfg.tracking_tolerance and p.grow < 0
            )
            if lagging and not clipped:
                self.tracking_holds += 1
            law.accept(st, p, trim, clipped or lagging, cfg.trim_limit)
            if cfg.runout_feedforward and rollers is not None and target > 0.0:
                w1 = rollers.driving / ROLLER_RADIUS
                self.runout.observe(rollers.driving_angle, rollers.driven_angle, -e / target, w1)
        law_cmd = cmd_raw
        if cfg.runout_feedforward and rollers is not None:
            cmd_raw *= self.runout.factor(*self._acting_angles(t, rollers, dt))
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
        out.trim = law_cmd - ff
        out.command = cmd
        return cmd, out
