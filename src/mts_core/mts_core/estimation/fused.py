"""The fused estimator (``method: fused``): the driven roller's encoder as the fast channel, the
line sensors as the slow, unbiased one.

The driven roller is turned by the sheet: it is a measuring wheel on the sheet. Its encoder
(10,000 counts per turn) is read every sample, with no window to fill, but its scale is not
the sheet's: the roller creeps behind the sheet (its bearing and encoder drag, a slip that
changes with force and speed) and its eccentric radius makes its surface speed differ from
R * omega by a ripple once per turn (38 um on 10 mm: +-0.38 %). The line sensors have no bias
(the look-up table places every edge to 2 um) but are slow: counted over the paper's window,
the count lags by W / 2 + tau and its resolution is one edge over the window.

Fusion, as a measuring wheel is calibrated against marks: the sheet coordinate is modelled as
a function of the driven shaft's angle theta (rad, from the encoder),

    X(theta) = c + a (theta - theta_r) + p sin(theta) + q cos(theta)      (+ d on sensor 1)
               + u sin(phi) + w cos(phi)                                (learn_driving_runout)
               + b omega^2 / 2                                          (learn_inertia)

``a`` (m/rad) is the effective radius, R (1 - creep): the slip the fusion tracks; (p, q) the
first harmonic of the run-out, learned once and kept from sheet to sheet (it is the roller's);
``c`` the sheet's offset at the reference angle, ``d`` sensor 1's offset (the skew); (u, w)
the first harmonic in the driving shaft's angle phi (the adjuster makes the nip force follow
both rollers' run-out, and the driven roller's creep the force: docs/estimator.md); b the
driven roller's inertia over its creep coefficient, J / C (m s^2), with omega its rate: the
sheet must also accelerate the roller (its shaft, three rollers and on the test-bed the
encoder's rotor), so while it speeds up the roller creeps by J alpha / (R C) more, and the
position gains (J / C) omega^2 / 2 (docs/estimator.md, "The driven roller's inertia"). Each
accepted line edge is a measurement of X at the shaft angle of its instant (interpolated
between the encoder samples around it). A linear Kalman filter in the angle domain fits them:
``a`` and ``c`` drift as random walks per radian turned (``scale_walk``, ``offset_walk``),
so the creep is followed as force and speed change; nothing else drifts. Then at any instant

    position = X(theta(t), phi(t)),
    velocity = (a + p cos(theta) - q sin(theta)) omega(t) + (u cos(phi) - w sin(phi)) omega1(t)
               + b omega alpha

omega the least-squares slope of the encoder's angles over the last ``rate_angle`` turned,
alpha the change of the encoder's rates over the last ACCEL_WINDOW. The estimate is a measurement from the sheet's
first accepted edge: the scale is known from the last sheet (or the prior on the first), so
there is no window to fill (the counting method is blind for W after a sheet's first line).
The sheet's presence, its line index, joins part-way and the drop counts are the line
channel's (counting or kalman, ``slow_channel``); without encoder samples (none for ``encoder_stale``
seconds) the estimate is the line channel's own.

Why not the driving roller: it is the motor's, and the sheet slips on it by the very creep the
controller must correct; the driven roller's creep is that of its drag only (its bearing's, and
on the test-bed its encoder's): open loop at 60 mm/s, 1.4 % at 0.7 N and 2.1 % at 0.3 N on the
ideal plant, 3.8 % and 5.8 % on the test-bed, against 3.0-8.4 % on the driving side; it is
followed by ``a``. (The scale's prior, ``scale_prior`` 1 %, is narrower than that creep: a
first sheet's scale is its edges'. A wider prior was measured and did not help the envelope:
docs/estimator.md.)

The design's figures (fuzzy2 and fuzzy4 unchanged, test-bed profile) are in docs/estimator.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from mts_core.estimation.anglefit import AngleFit
from mts_core.estimation.estimator import JOINED_QUALITY, Estimate
from mts_core.fields import setting
from mts_core.values import frozen_reduce

LINE_METHODS = ("counting", "kalman")
# the scale's standard deviation, relative, below which the estimate is a measurement (the
# Kalman line filter's rule for its speed: 1 %)
SCALE_CONFIDENCE = 0.01
# s: an edge this close to an encoder sample is at it (an edge on the DAQ's 1 kHz grid falls on
# the 500 Hz sample instants; the graph carries times as integer nanoseconds, the core as
# floats, and a tie must not go one way in one and the other in the other)
TIME_EPS = 1e-9
# an edge further than this many standard deviations of its innovation from the fit is not the
# edge the count says
OUTLIER_SIGMA = 6.0
# m: and never nearer than this: a slipped count moves an edge by a line or a gap (0.27 mm at
# the least), where the DAQ's 1 ms puts a true edge up to 0.15 mm off at 150 mm/s
OUTLIER_MIN = 0.2e-3
OUTLIER_RUN = 3  # outliers in a row: the count slipped, the offsets are taken again
TIME_RESET = 1.0  # s: an encoder sample this much older than the last is a new run's
MAX_RATE_WINDOW = 0.1  # s, the longest the shaft rate is fitted over (the encoder's max_window)
# rad/s: a driving shaft's angle that moves faster than this from one sample to the next (0.5 m/s
# on a 10 mm roller, 2.5 times the controller's max_speed), plus 0.1 rad, is not its angle
MAX_SHAFT_RATE = 50.0
ACCEL_WINDOW = 0.02  # s: the driven shaft's angular acceleration is its rate's change over this (10, 20,
# 40 ms measured over the grid: fuzzy4 24, 24, 23 of 30 points, pi 17, 18, 21, fuzzy2 17 each)


def _shaft_rate_ok(rate: float) -> bool:
    """A rate some shaft can turn at (MAX_SHAFT_RATE): one beyond is a counter's glitch, and in
    the inertia's term (as its square) it would swamp the fit for good. An edge whose rate is
    not is not fitted (``fit_rate_glitch`` in the counts)."""
    return abs(rate) <= MAX_SHAFT_RATE


@dataclass(frozen=True)
class FusedConfig:
    """Settings of the fused estimator. Lengths m, angles rad, times s."""

    slow_channel: str = setting(
        "counting", "fused: the line sensors' method (the slow channel)", choices=LINE_METHODS
    )
    roller_radius: float = setting(
        0.010, "fused: the driven roller's nominal radius (the scale's prior)", "m", 1e-3, 0.1
    )
    scale_prior: float = setting(
        0.01, "fused: relative standard deviation of the scale before any edge", lo=1e-5, hi=0.5
    )
    runout_prior: float = setting(
        100e-6, "fused: standard deviation of the run-out before any edge", "m", 0.0, 1e-3
    )
    edge_noise: float = setting(
        20e-6, "fused: standard deviation of an edge's position in the fit", "m", 1e-7, 1e-3
    )
    scale_walk: float = setting(
        2e-6,
        "fused: random walk of the scale (the driven roller's creep), per sqrt(rad) turned",
        "m/rad",
        0.0,
        1e-3,
    )
    offset_walk: float = setting(
        2e-6, "fused: random walk of the sheet's offset on the roller, per sqrt(rad) turned", "m", 0.0, 1e-3
    )
    learn_runout: bool = setting(
        True, "fused: learn the driven roller's run-out (first harmonic in its angle)"
    )
    learn_driving_runout: bool = setting(
        True,
        "fused: learn the driven roller's creep ripple once per turn of the driving shaft (first "
        "harmonic in its angle: the adjuster makes the nip force, and the creep, follow both rollers' "
        "run-out); needs the driving shaft's angle",
    )
    driving_runout_prior: float = setting(
        300e-6,
        "fused: standard deviation of that harmonic before any edge",
        "m",
        0.0,
        1e-3,
    )
    learn_inertia: bool = setting(
        True,
        "fused: learn the driven roller's inertia over its creep coefficient (J / C): while the sheet "
        "speeds the roller up it creeps by J alpha / (R C) more, and the sheet's position gains "
        "(J / C) omega^2 / 2 over the fit's line",
    )
    inertia_prior: float = setting(
        2e-5,
        "fused: standard deviation of J / C before any edge (the test-bed's at 0.2 N: 1.7e-5)",
        "m s^2",
        0.0,
        1e-2,
    )
    rate_angle: float = setting(
        0.12,
        "fused: the shaft rate is the least-squares slope of the angles over this much turn",
        "rad",
        1e-3,
        10.0,
    )
    accel_filter: float = setting(0.05, "fused: low-pass time constant on the acceleration", "s", 1e-4, 10.0)
    encoder_stale: float = setting(
        0.1, "fused: encoder silent this long, the line channel's estimate", "s", 1e-3, 10.0
    )

    def __post_init__(self) -> None:
        if self.slow_channel not in LINE_METHODS:
            raise ValueError(
                f"FusedConfig.slow_channel must be one of {LINE_METHODS}, got {self.slow_channel!r}"
            )
        for name in (
            "roller_radius",
            "scale_prior",
            "edge_noise",
            "rate_angle",
            "accel_filter",
            "encoder_stale",
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"FusedConfig.{name} = {v} must be finite and > 0")
        for name in ("runout_prior", "driving_runout_prior", "inertia_prior", "scale_walk", "offset_walk"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"FusedConfig.{name} = {v} must be finite and >= 0")

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


class FusedEstimator:
    """Same interface as :class:`~mts_core.estimation.estimator.Estimator` (``on_edge``,
    ``predict``, ``set_direction``, ``counts``, ``present``) plus ``on_encoder`` for the
    driven roller's samples; ``line`` is the slow channel (a counting or Kalman estimator)."""

    def __init__(self, line: Any, fused: FusedConfig | None = None) -> None:
        self.line = line
        self.fused = fused or FusedConfig()
        cfg = self.fused
        self.fit = AngleFit(cfg.roller_radius, cfg.scale_prior, cfg.runout_prior, cfg.edge_noise, cfg.scale_walk,
                            cfg.offset_walk, channels=2, harmonic=cfg.learn_runout,
                            other=cfg.learn_driving_runout, other_prior=cfg.driving_runout_prior,
                            inertia=cfg.learn_inertia, inertia_prior=cfg.inertia_prior)  # fmt: skip
        # (t, theta, omega, phi): the driven shaft's angle and rate, the driving shaft's angle
        # (nan: not known)
        self._enc: deque[tuple[float, float, float, float]] = deque(maxlen=256)
        # (t, rad/s, rad/s) of the last fitted rates, the driven shaft's and the driving's
        self._rate: tuple[float, float, float] | None = None
        self._queue: deque[tuple[float, int, float]] = deque()  # edges (t, sensor, x) awaiting angles
        self._sheet = False  # a sheet is being fitted (its first edge has been fitted)
        self._edges = 0  # edges fitted on this sheet
        self._v_prev: tuple[float, float] | None = None
        self._acc = 0.0
        self.fitted = 0  # edges fitted since start
        self._sheet_no = -1  # the line channel's sheet count when this sheet's fit began
        self._outliers = [0, 0]  # per sensor: its edges in a row too far from the fit
        self._counts: dict[str, int] = {}

    # --- the line channel's interface -----------------------------------------------------
    @property
    def config(self) -> Any:
        """The line channel's EstimatorConfig (its table and filter settings)."""
        return self.line.config

    @config.setter
    def config(self, value: Any) -> None:
        self.line.config = value

    @property
    def present(self) -> bool:
        return bool(self.line.present)

    @property
    def counts(self) -> dict[str, int]:
        """The line channel's drop counts and the fit's own (``fit_outlier``: an edge too far
        from the fit to be the line the count says, ``fit_reanchored``: the fit's offsets taken
        again after OUTLIER_RUN of those in a row: the count slipped)."""
        return {**self.line.counts, **self._counts}

    @property
    def edges_accepted(self) -> int:
        return int(self.line.edges_accepted)

    @property
    def edges_rejected(self) -> int:
        return int(self.line.edges_rejected)

    @property
    def joined_sheets(self) -> int:
        return int(self.line.joined_sheets)

    @property
    def sheets(self) -> int:
        """Sheets started, as the line channel counts them."""
        return int(self.line.sheets)

    def set_direction(self, direction: int | None) -> None:
        self.line.set_direction(direction)

    def on_edge(self, t: float, sensor: int, rising: bool) -> Estimate | None:
        """One line edge into the line channel; an accepted one waits for the encoder sample
        after it (its shaft angle is interpolated), then enters the fit."""
        e: Estimate | None = self.line.on_edge(t, sensor, rising)
        if e is None:
            return None
        if not self._sheet or self.line.sheets != self._sheet_no:
            # a new sheet (the line channel may end one and start the next in this one edge)
            self._new_sheet()
        self._queue.append((t, int(sensor), self.line.edge_position(sensor)))
        self._fit_ready()
        return self._estimate(t, e, extrapolated=False)

    def on_encoder(self, t: float, angle: float, rate: float, driving_angle: float = math.nan) -> None:
        """The driven roller's sample: shaft angle (rad, unwrapped) and angular velocity
        (rad/s, positive feeding) at ``t`` (s), with the driving shaft's angle (rad, unwrapped;
        nan: not known, the driving shaft's harmonic is left out). Not finite or not after the
        last: ignored."""
        if not (math.isfinite(t) and math.isfinite(angle) and math.isfinite(rate)):
            return
        if self._enc and t <= self._enc[-1][0]:
            if t >= self._enc[-1][0] - TIME_RESET:
                return
            self._enc.clear()  # time went back a long way (a new run, a looped bag): start over
            self._rate = None
        if self._enc and math.isfinite(driving_angle):
            t_prev, _, _, b_prev = self._enc[-1]
            if math.isfinite(b_prev) and abs(driving_angle - b_prev) > MAX_SHAFT_RATE * (t - t_prev) + 0.1:
                # faster than any shaft turns: the counter was reset, or the field is not an
                # angle. Not used, counted, and the harmonic learned in the old angle forgotten
                self._counts["driving_angle_jump"] = self._counts.get("driving_angle_jump", 0) + 1
                self.fit.forget_other()
                driving_angle = math.nan
        self._enc.append((t, angle, rate, driving_angle))
        self._fit_ready()

    def predict(self, t: float) -> Estimate:
        e: Estimate = self.line.predict(t)
        if not self.line.present:
            self._sheet = False
            self._queue.clear()
        return self._estimate(t, e, extrapolated=True)

    # --- the fit --------------------------------------------------------------------------
    def _new_sheet(self) -> None:
        """A new sheet: its offsets are unknown, the scale and run-out carry over (the
        roller's), the scale a little looser (another sheet may creep differently)."""
        cfg = self.fused
        self._queue.clear()
        self.fit.new_offsets(0.1 * cfg.scale_prior * cfg.roller_radius)
        self._sheet = True
        self._sheet_no = self.line.sheets
        self._edges = 0
        self._outliers = [0, 0]
        self._v_prev, self._acc = None, 0.0  # the last sheet's speed is not this one's

    def _angle_at(self, t: float) -> tuple[float, float, float] | None:
        """The shafts' angles (driven, driving) and the driven shaft's rate at ``t`` between two
        encoder samples (None: no sample after it yet, or ``t`` older than those kept)."""
        enc = self._enc
        if len(enc) < 2 or t > enc[-1][0] + TIME_EPS:
            return None
        for i in range(len(enc) - 1, 0, -1):  # the edge is one of the newest
            t0, a0, r0, b0 = enc[i - 1]
            t1, a1, r1, b1 = enc[i]
            if t0 - TIME_EPS <= t <= t1 + TIME_EPS:
                w = min(1.0, max(0.0, (t - t0) / (t1 - t0)))
                phi = b0 if w == 0.0 else b1 if w == 1.0 else b0 + (b1 - b0) * w  # (nan at one end)
                return a0 + (a1 - a0) * w, phi, r0 + (r1 - r0) * w
            if t0 < t:
                break
        return None

    def _shaft_rate(self) -> tuple[float, float]:
        """rad/s, the driven shaft's and the driving shaft's: the least-squares slopes of the
        angles over the last ``rate_angle`` the driven shaft turned (20 ms at 60 mm/s, 8 ms at
        150), at most MAX_RATE_WINDOW: the counts' quantisation averaged (the M method's two
        points at 400 counts step by 0.25 %; this slope's error is about 0.05 % at 60 mm/s), a
        lag of half the window. Fewer than 3 samples: the encoder's own rate. The driving
        shaft's is over the samples of the window whose angle is known, nan with fewer than
        two of them (or the newest's not known, or its harmonic not fitted)."""
        t_last, a_last, omega, b_last = self._enc[-1]
        if self._rate is not None and self._rate[0] == t_last:
            return self._rate[1], self._rate[2]
        lo = t_last - MAX_RATE_WINDOW
        span = self.fused.rate_angle
        n = st = sa = stt = sta = 0.0
        m = mt = mtt = mb = mtb = 0.0  # the driving shaft's: over its known angles only
        last_known = self.fit.other and math.isfinite(b_last)  # (not fitted: not needed)
        for t, a, _, b in reversed(self._enc):
            if t < lo:
                break
            dt, da = t - t_last, a - a_last
            n += 1.0
            st += dt
            sa += da
            stt += dt * dt
            sta += dt * da
            if last_known and math.isfinite(b):
                db = b - b_last
                m += 1.0
                mt += dt
                mtt += dt * dt
                mb += db
                mtb += dt * db
            if abs(da) >= span and n >= 3.0:
                break  # (two samples: their difference, at the very start)
        den = n * stt - st * st
        rate = (n * sta - st * sa) / den if n >= 2.0 and den > 0.0 else omega
        den1 = m * mtt - mt * mt
        rate1 = (m * mtb - mt * mb) / den1 if m >= 2.0 and den1 > 0.0 else math.nan
        self._rate = (t_last, rate, rate1)
        return rate, rate1

    def _fit_ready(self) -> None:
        while self._queue:
            t, sensor, x = self._queue[0]
            if self._enc and t > self._enc[-1][0] + TIME_EPS:
                return  # its angle is not known yet
            self._queue.popleft()
            angles = self._angle_at(t)
            if angles is None:
                continue
            if self.fit.inertia and not _shaft_rate_ok(angles[2]):
                # not fitted: the term cannot be left out of one edge (a regressor of 0 where
                # the others read omega^2 / 2 would tell b from the offset on no evidence)
                self._counts["fit_rate_glitch"] = self._counts.get("fit_rate_glitch", 0) + 1
                continue
            self._fit_edge(angles[0], sensor, x, angles[1], angles[2])

    def _shaft_accel(self) -> float:
        """rad/s^2, the driven shaft's angular acceleration: its rate's change from the oldest
        sample of the last ACCEL_WINDOW to the newest; 0 when those span less than half the
        window (the start of the encoder's samples, after a gap: two samples close together
        would divide their rates' quantisation by a small time) or a rate is no shaft's."""
        t_last, _, r_last, _ = self._enc[-1]
        t0, r0 = t_last, r_last
        for t, _, r, _ in reversed(self._enc):
            if t < t_last - ACCEL_WINDOW - TIME_EPS:
                break
            t0, r0 = t, r
        if t_last - t0 < 0.5 * ACCEL_WINDOW or not (_shaft_rate_ok(r0) and _shaft_rate_ok(r_last)):
            return 0.0
        return (r_last - r0) / (t_last - t0)

    def _fit_edge(
        self, theta: float, sensor: int, x: float, phi: float = math.nan, omega: float = math.nan
    ) -> None:
        """One edge into the fit, unless it is OUTLIER_SIGMA from it (a flicker the count took
        as a line, a count that slipped); OUTLIER_RUN of those in a row on one sensor: its
        count slipped for good, and its offset is taken again from this edge on (the other
        sensor's, the scale and the run-out kept). ``phi``: the driving shaft's angle (nan: not
        known, its harmonic left out of this edge); ``omega``: the driven shaft's rate then."""
        y, var = self.fit.innovation(theta, sensor, x, phi, omega)
        if self._edges > 0 and abs(y) > max(OUTLIER_SIGMA * math.sqrt(var), OUTLIER_MIN):
            self._counts["fit_outlier"] = self._counts.get("fit_outlier", 0) + 1
            self._outliers[sensor] += 1
            if self._outliers[sensor] < OUTLIER_RUN:
                return
            self._counts["fit_reanchored"] = self._counts.get("fit_reanchored", 0) + 1
            self.fit.new_offset(sensor)  # that sensor's count slipped; the other's is good
        self._outliers[sensor] = 0
        self.fit.update(theta, sensor, x, phi, omega)
        self._edges += 1
        self.fitted += 1

    # --- the estimate ---------------------------------------------------------------------
    def _estimate(self, t: float, line: Estimate, extrapolated: bool) -> Estimate:
        if not line.sheet_present or not self._sheet or not self._enc or self._edges == 0:
            return line
        te, theta, rate, phi = self._enc[-1]
        if abs(t - te) > self.fused.encoder_stale:
            return line  # the encoder is silent (or from another time): the line channel's own estimate
        omega, omega1 = self._shaft_rate()
        theta += omega * (t - te)
        v = self.fit.slope(theta) * omega
        if math.isfinite(omega1):  # (its rate not known: phi held, its velocity term left out)
            phi += omega1 * (t - te)
            v += self.fit.other_slope(phi) * omega1  # (0 when not fitted)
        alpha = self._shaft_accel() if self.fit.inertia else 0.0
        v += self.fit.inertia_velocity(omega, alpha)  # (0 when not fitted)
        rate = rate + alpha * (t - te) if _shaft_rate_ok(rate) else math.nan  # (as theta is extrapolated)
        position = self.fit.position(theta, 0, phi, rate)
        if self._v_prev is not None and t > self._v_prev[0]:
            T = t - self._v_prev[0]
            g = T / (self.fused.accel_filter + T)
            self._acc += g * ((v - self._v_prev[1]) / T - self._acc)
        if self._v_prev is None or t > self._v_prev[0]:
            self._v_prev = (t, v)
        rel = self.fit.scale_std() / max(abs(self.fit.scale), 1e-12)
        quality = 1.0 if rel <= SCALE_CONFIDENCE else max(0.5, SCALE_CONFIDENCE / rel)
        if line.quality <= JOINED_QUALITY:
            quality = line.quality  # joined part-way: the position is not the sheet's
        return Estimate(t, position, v, self._acc, line.skew, True, quality, extrapolated,
                        line.line_index, line.edges_accepted, line.edges_rejected)  # fmt: skip

    @property
    def slip(self) -> float:
        """The driven roller's creep behind the sheet the fit holds, 1 - a / R (fraction)."""
        return self.fit.creep

    @property
    def runout(self) -> tuple[float, float]:
        """(amplitude m, phase rad) of the learned run-out: p sin + q cos = amp cos(theta - phase)."""
        return self.fit.runout
