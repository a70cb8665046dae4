"""Sheet position, velocity, acceleration and skew from two line sensors' edge timestamps.

Each line of the printed pattern has two edges (leading, trailing) whose positions along the
sheet come from the look-up table (seed paper, section 2.2: the profile-machine measurement
that corrects the uneven spacing). An edge event therefore is a *position measurement at a
known time*: the sheet coordinate under the sensor equals the table position of the edge it
just crossed. Velocity and acceleration come from a filter on those (time, position) pairs.

Filter: a Kalman filter per sensor with a constant-acceleration (white-jerk) model,
state X = [x, v, a] (m, m/s, m/s^2), transition over tau seconds

    F = [[1, tau, tau^2/2], [0, 1, tau], [0, 0, 1]],
    Q = q [[tau^5/20, tau^4/8, tau^3/6], [tau^4/8, tau^3/3, tau^2/2], [tau^3/6, tau^2/2, tau]]

(q = ``jerk_psd``, m^2/s^5) and measurement z = x + e, var(e) = sigma_x^2 + (v sigma_t)^2
(table accuracy and timestamp jitter seen as position). Edge intervals are irregular (lines
and gaps differ, edges go missing, the speed changes the rate): the Kalman gain follows the
actual interval, which a fixed-gain alpha-beta-gamma filter cannot; the figures that decided
this are in docs/estimator.md. The alpha-beta-gamma filter (gains from alpha by the
Gray-Murray relations) is kept selectable for comparison (``filter="alpha_beta"``).

Data association (which table edge did this event cross?): by polarity and direction
(moving forward a rising edge is a leading edge, a falling one a trailing edge; moving
backward the reverse), the table edge nearest the filter's prediction, accepted if the
innovation is inside the gate max(gate_min, gate_sigma * sqrt(S)). So a missed edge (a gap
longer than expected) advances the index by what the speed implies; a spurious edge far from
any expected edge is rejected; an edge sooner than the minimum pulse width
``pulse_fraction * spot_size / |v|`` after the last one on that sensor is a bounce (the
comparator chattering while the 0.2 mm spot crosses a line edge) and is rejected. After
``reacquire_after`` consecutive rejections the tracker re-acquires.

Between edges the state is extrapolated (``predict``). When no edge arrives although the
sheet should have reached the next table edge, the sheet has slowed or stopped: the speed is
bounded by the distance to that edge over the time since the last one (it decays as 1/t), and
the next edge is taken as the next table edge in the direction of motion. The direction is
not observable from single-channel line sensors while the sheet is still: after a stop the
sheet is assumed to resume in its previous direction (``set_direction`` overrides it, e.g.
from the roller encoder). A smooth reversal while moving is followed by the filter.

Sheet leaving: after the last line has been crossed (forward) or the first (backward), no edge
for ``leave_periods`` expected line periods means the sheet has gone; no edge at all for
``lost_timeout`` seconds means it is lost. Either way sheet_present becomes false, quality 0,
and the next edge starts a new sheet.

Joining a sheet part-way: the first rising edge of a sheet is taken as line 0's, which holds
only if the sensor saw the sheet's blank leading margin pass (``start_quiet_lines`` pitches of
travel without an edge, at the speed the first edges show). An estimator started or respawned
with a sheet under the sensors, or a sheet lost before its last line (it stopped part-way and
may go on), does not know the line index: that sheet is reported present with quality
``JOINED_QUALITY`` (no measurement) until it has gone, which for it means its edges stop for
``leave_periods`` line periods (its pattern's end is unknown).

Coordinates: ``position`` is the distance along the sheet from its leading edge to the point
under sensor 0 (m, table-corrected); velocity positive when feeding. Skew (rad) is
atan((x0 - x1) / spacing), x1 the coordinate under sensor 1: positive when sensor 1 reads a
point nearer the sheet's leading edge.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mts_core.estimation.lut import LineTable
from mts_core.fields import setting
from mts_core.values import frozen_reduce

FILTERS = ("kalman", "alpha_beta")
# quality of an estimate from a sheet joined part-way: its speed comes from table positions
# that belong to other lines (10-180 % off in a check of 28 joins at 60 mm/s), so it is no
# measurement (below every controller's min_quality); the sheet is still reported present
JOINED_QUALITY = 0.1
# the quality at or above which an estimate is a measurement of the sheet's speed; below it
# the estimator is acquiring (a sheet's first edges), extrapolating past overdue edges (0.5)
# or on a sheet joined part-way (JOINED_QUALITY). The one owner of the threshold: the
# controllers' min_quality default, the analysis' measured window, the identification's sheet
# samples and the core loop's measured flag read it here.
MEASUREMENT_QUALITY = 0.6


@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator settings. Lengths m, times s, speeds m/s.

    Attributes:
        table: line positions (look-up table).
        sensor_spacing: m, distance between the two sensors across the sheet (skew baseline).
        spot_size: m, laser spot diameter (bounce window scale).
        pulse_fraction: minimum pulse width = pulse_fraction * spot_size / |v|.
        v_max: m/s, fastest plausible sheet speed (bounds the pulse width before a speed is known).
        v_min: m/s, speed below which the sheet counts as still.
        filter: "kalman" (default) or "alpha_beta".
        jerk_psd: m^2/s^5, Kalman process noise (white jerk spectral density).
        position_noise: m, standard deviation of a table edge position (LUT accuracy).
        timing_noise: s, standard deviation of an edge timestamp.
        alpha: position gain of the alpha-beta-gamma filter.
        gate_sigma: gate in innovation standard deviations.
        gate_min: m, the gate never narrower than this.
        a_max: m/s^2, acceleration change the gate allows for (0.5 a_max tau^2 added).
        reacquire_after: consecutive rejected edges on one sensor before it re-acquires.
        max_missed: consecutive missed edges still bridged by the prediction; no edge within
            the time the sheet needs to cross max_missed + 1 edges means it slowed or stopped.
        stale_margin: fraction of that time added before extrapolation is bounded.
        leave_periods: line periods without an edge after the last line: the sheet has gone.
        lost_timeout: s without any edge: the sheet is lost.
        acquire_edges: edges associated sequentially when a tracker (re)starts.
        start_quiet_lines: line pitches of sheet travel without an edge that must precede a
            sensor's first edge for it to be the sheet's first line (the blank leading margin,
            9 mm on the paper's sheets, passes before it). Less, or no history at all (the
            estimator started, or restarted, with a sheet already under the sensors), and the
            sheet was joined part-way: the line index is unknown, so the table positions do not
            apply, and the estimate's quality is held at ``JOINED_QUALITY`` until the next sheet.
    """

    table: LineTable
    sensor_spacing: float = setting(
        0.05, "distance between the two line sensors across the sheet", "m", 1e-3, 1.0
    )
    spot_size: float = setting(0.2e-3, "laser spot diameter (sets the minimum pulse width)", "m", 1e-6, 5e-3)
    pulse_fraction: float = setting(
        0.5, "minimum pulse width = pulse_fraction * spot_size / |v|", lo=0.0, hi=0.99
    )
    v_max: float = setting(0.5, "fastest plausible sheet speed", "m/s", 1e-3, 10.0)
    v_min: float = 1e-3
    filter: str = setting("kalman", "velocity filter", choices=FILTERS)
    jerk_psd: float = setting(
        0.03, "Kalman process noise (white-jerk spectral density)", "m^2/s^5", 1e-9, 1e6
    )
    position_noise: float = setting(2e-6, "standard deviation of a table edge position", "m", 1e-9, 1e-3)
    timing_noise: float = setting(10e-6, "standard deviation of an edge timestamp", "s", 0.0, 1e-2)
    alpha: float = setting(0.5, "alpha-beta-gamma position gain (filter alpha_beta)", lo=0.01, hi=0.99)
    gate_sigma: float = setting(5.0, "association gate, innovation standard deviations", lo=0.5, hi=100.0)
    gate_min: float = setting(30e-6, "narrowest association gate", "m", 1e-7, 1e-3)
    a_max: float = 1.0
    reacquire_after: int = 3
    max_missed: int = 3
    stale_margin: float = 0.25
    leave_periods: float = setting(
        3.0, "line periods without an edge after the last line: sheet gone", lo=1.01, hi=1000.0
    )
    lost_timeout: float = setting(2.0, "time without any edge: sheet lost", "s", 0.01, 3600.0)
    acquire_edges: int = 3
    start_quiet_lines: float = 3.0

    def __post_init__(self) -> None:
        checks = {
            "sensor_spacing": self.sensor_spacing > 0.0,
            "spot_size": self.spot_size > 0.0,
            "pulse_fraction": 0.0 <= self.pulse_fraction < 1.0,
            "v_max": self.v_max > 0.0,
            "v_min": 0.0 < self.v_min < self.v_max,
            "jerk_psd": self.jerk_psd > 0.0,
            "position_noise": self.position_noise > 0.0,
            "timing_noise": self.timing_noise >= 0.0,
            "alpha": 0.0 < self.alpha < 1.0,
            "gate_sigma": self.gate_sigma > 0.0,
            "gate_min": self.gate_min > 0.0,
            "a_max": self.a_max >= 0.0,
            "reacquire_after": self.reacquire_after >= 1,
            "stale_margin": self.stale_margin >= 0.0,
            "max_missed": self.max_missed >= 0,
            "leave_periods": self.leave_periods > 1.0,
            "lost_timeout": self.lost_timeout > 0.0,
            "acquire_edges": self.acquire_edges >= 2,
            "start_quiet_lines": self.start_quiet_lines >= 0.0,
        }
        for name, ok in checks.items():
            if not ok or not math.isfinite(float(getattr(self, name))):
                raise ValueError(f"EstimatorConfig.{name} = {getattr(self, name)} is out of range")
        if self.filter not in FILTERS:
            raise ValueError(f"EstimatorConfig.filter must be one of {FILTERS}, got {self.filter!r}")
        if self.pulse_fraction * self.spot_size >= 0.9 * _min_feature(self.table):
            raise ValueError(
                f"pulse_fraction * spot_size = {self.pulse_fraction * self.spot_size} m would reject real "
                f"edges (shortest line or gap {_min_feature(self.table)} m)"
            )

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


def _min_feature(table: LineTable) -> float:
    feats = _features(table)
    return float(np.min(np.diff(feats)))


def _diag(a: float, b: float, c: float) -> list[list[float]]:
    return [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]]


def _features(table: LineTable) -> NDArray[np.float64]:
    """All edges in order: index 2i = leading edge of line i, 2i+1 = its trailing edge."""
    f = np.empty(2 * table.n_lines)
    f[0::2] = table.leading
    f[1::2] = table.trailing
    return f


@dataclass(slots=True)
class Estimate:
    """The sheet state at time t (the fields of mts_interfaces/SheetState)."""

    t: float  # s
    position: float  # m, sheet coordinate under sensor 0 (from the sheet's leading edge)
    velocity: float  # m/s, positive = feeding
    acceleration: float  # m/s^2
    skew: float  # rad
    sheet_present: bool
    quality: float  # 0..1
    extrapolated: bool
    line_index: int  # last line crossed by sensor 0, -1 = none
    edges_accepted: int  # since the sheet arrived
    edges_rejected: int  # since start


@dataclass
class _Tracker:
    """One sensor's filter and association state."""

    feats: NDArray[np.float64]
    active: bool = False
    # state [x, v, a] and its covariance as plain floats: a 3-state filter on numpy arrays
    # spends most of its time creating them
    X: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    P: list[list[float]] = field(default_factory=lambda: _diag(1.0, 1.0, 1.0))
    t: float = 0.0  # s, time of the state (last accepted edge)
    k: int = -1  # feature index of the last accepted edge
    direction: int = 1  # +1 feeding, -1 backward
    acquiring: int = 0  # edges still to associate sequentially
    rejects: int = 0  # consecutive rejections
    t_seen: float = -math.inf  # s, latest timestamp seen on this sensor
    reject_ema: float = 0.0
    done: bool = False  # passed the end of the pattern
    speed_known: bool = False  # at least two edges since the start
    interval: float = 0.0  # s between the last two edges seen (accepted or not)
    quiet: float = math.inf  # s without an edge (or without listening) before this sheet's first edge
    joined: bool | None = None  # the sheet was joined part-way (None: not decided, speed unknown)
    # the state before the last accepted update and that update's (time, feature, |innovation|):
    # an edge that crosses the same feature better within the bounce window replaces it
    undo: tuple[list[float], list[list[float]], float, int, int, int, bool, int] | None = None
    last_fit: tuple[float, int, float] | None = None

    def snapshot(self) -> tuple[list[float], list[list[float]], float, int, int, int, bool, int]:
        """The state an update changes (an update replaces X and P, never mutates them)."""
        return (
            self.X,
            self.P,
            self.t,
            self.k,
            self.direction,
            self.acquiring,
            self.speed_known,
            self.rejects,
        )

    def restore(self, s: tuple[list[float], list[list[float]], float, int, int, int, bool, int]) -> None:
        self.X, self.P, self.t, self.k, self.direction, self.acquiring, self.speed_known, self.rejects = s

    def predict(self, t: float, q: float) -> tuple[list[float], list[list[float]]]:
        """(F X, F P F^T + Q) of the constant-jerk-noise model over t - self.t."""
        tau = t - self.t
        h = 0.5 * tau * tau
        t2, t3 = tau * tau, tau * tau * tau
        x, v, a = self.X
        (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = self.P
        # rows of F P, then (F P) F^T
        r00, r01, r02 = p00 + tau * p10 + h * p20, p01 + tau * p11 + h * p21, p02 + tau * p12 + h * p22
        r10, r11, r12 = p10 + tau * p20, p11 + tau * p21, p12 + tau * p22
        q00, q01, q02 = q * (t3 * t2 / 20.0), q * (t2 * t2 / 8.0), q * (t3 / 6.0)
        q11, q12, q22 = q * (t3 / 3.0), q * (t2 / 2.0), q * abs(tau)
        P = [
            [r00 + tau * r01 + h * r02 + q00, r01 + tau * r02 + q01, r02 + q02],
            [r10 + tau * r11 + h * r12 + q01, r11 + tau * r12 + q11, r12 + q12],
            [p20 + tau * p21 + h * p22 + q02, p21 + tau * p22 + q12, p22 + q22],
        ]
        return [x + tau * v + h * a, v + tau * a, a], P

    def next_feature(self, direction: int) -> int:
        return self.k + direction


class Estimator:
    """Line-sensor sheet-state estimator. ``on_edge`` for each event (in time order per
    sensor), ``predict`` for the state at any later time."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self._feats = _features(config.table)
        self._featl: list[float] = self._feats.tolist()  # the same, as floats (scalar look-ups)
        self._sub = (self._featl[0::2], self._featl[1::2])  # leading, trailing edges
        self._nfeat = len(self._featl)
        self._pitch = config.table.pitch
        self._trackers = [_Tracker(self._feats), _Tracker(self._feats)]
        self.present = False
        self.sheets = 0  # sheets started (a new one resets what belongs to a sheet)
        self.edges_accepted = 0
        self.edges_rejected = 0
        self.counts: dict[str, int] = {}
        self._t_last_edge = -math.inf
        self._t_heard: float | None = None  # s, the first time this estimator was given
        self.joined_sheets = 0  # sheets joined part-way (the line index unknown)
        self._suspect_next = False  # the last sheet was lost part-way: the next may be it again
        self._suspect = False  # this sheet is such a one
        self._hint: int | None = None
        self._skew = 0.0
        # alpha-beta-gamma gains (Gray & Murray): beta = 2(2 - a) - 4 sqrt(1 - a), gamma = beta^2 / (2 a)
        a = config.alpha
        self._abg = (a, 2.0 * (2.0 - a) - 4.0 * math.sqrt(1.0 - a), 0.0)
        self._abg = (a, self._abg[1], self._abg[1] ** 2 / (2.0 * a))

    # --- public API ----------------------------------------------------------------------
    def set_direction(self, direction: int | None) -> None:
        """Direction hint (+1 feeding, -1 backward, None = infer) used when the sheet restarts
        after a stop, e.g. from the sign of the roller speed."""
        if direction not in (None, 1, -1):
            raise ValueError(f"direction must be +1, -1 or None, got {direction}")
        self._hint = direction

    def on_encoder(self, t: float, angle: float, rate: float, driving_angle: float = math.nan) -> None:
        """The line filter reads the line sensors only (the fused method adds the encoder)."""

    def edge_position(self, sensor: int) -> float:
        """m, the table position of the edge ``sensor`` last crossed (nan: none yet)."""
        k = self._trackers[sensor].k
        return self._featl[k] if 0 <= k < self._nfeat else math.nan

    def on_edge(self, t: float, sensor: int, rising: bool) -> Estimate | None:
        """Process one edge: t (s), sensor 0/1, rising = spot entered a dark line.

        Returns the state at t (extrapolated=False) when the edge is accepted, None when it
        is dropped (invalid, bounce, spurious); ``counts`` says why."""
        if sensor not in (0, 1):
            return self._drop("bad_sensor")
        if not math.isfinite(t):
            return self._drop("nan_stamp")
        tr = self._trackers[sensor]
        if t < tr.t_seen:
            return self._drop("backwards_stamp")
        if self._t_heard is None:
            self._t_heard = t
        t_prev, tr.t_seen = tr.t_seen, t
        if t_prev > -math.inf:
            tr.interval = t - t_prev
        self._check_gone(t)
        if not tr.active:
            if not self._start(tr, t, bool(rising)):
                return self._reject(tr, "spurious")
            # (a sheet lost while part-way through its pattern stopped under the sensors: what
            # moves next may be that sheet, from the line it stopped at)
            tr.quiet = 0.0 if self._suspect else t - max(t_prev, self._t_heard)
            return self._accepted(t)
        c = self.config
        Xp, Pp = tr.predict(t, c.jerk_psd)
        tau = t - tr.t
        speed = min(max(abs(Xp[1]), c.v_min), c.v_max)
        if tr.acquiring > 0:  # (re)starting: the speed is not known yet, bound the pulse width by v_max
            speed = c.v_max
        # a real edge is never sooner than the minimum pulse width after the previous one on
        # this sensor, accepted or not (chatter and specks come as short pulses)
        if t - max(t_prev, tr.t) < c.pulse_fraction * c.spot_size / speed:
            better = self._replace_if_better(tr, t, bool(rising))
            if better is not None:
                return better
            return self._reject(tr, "bounce")
        stale = self._stale(tr, t)
        if tr.acquiring > 0 or stale:
            reverse = self._reversal(tr, tau)
            direction = -tr.direction if reverse else tr.direction
            # a reversal re-crosses the last edge; otherwise the next edge in the direction
            k = tr.k if reverse else tr.k + direction
            if self._parity(bool(rising), direction) != k % 2:
                # the polarity says a line edge was missed: skip it
                k += direction
            if not 0 <= k < self._nfeat:
                return self._reject(tr, "spurious")
            if stale and not reverse:
                self._restart(tr, t, k, direction)
                return self._accepted(t)
            self._update(tr, t, k, Xp, Pp, sequential=True)
            tr.direction = direction
            tr.acquiring = max(tr.acquiring - 1, 0)
            return self._accepted(t)
        found = self._associate(tr, bool(rising), Xp)
        if found is None:
            return self._reject(tr, "spurious")
        k = found
        y = self._featl[k] - Xp[0]
        S = Pp[0][0] + self._R(Xp[1])
        # plus what an unmodelled acceleration change of a_max does over the interval
        gate = max(c.gate_min, c.gate_sigma * math.sqrt(S)) + 0.5 * c.a_max * tau * tau
        if abs(y) > gate:
            if tr.rejects + 1 >= c.reacquire_after:
                # lost lock: trust the polarity and the prediction, restart the filter there
                self._restart(tr, t, k, 1 if Xp[1] >= 0.0 else -1)
                return self._accepted(t)
            return self._reject(tr, "spurious")
        self._update(tr, t, k, Xp, Pp, sequential=False)
        return self._accepted(t)

    def predict(self, t: float) -> Estimate:
        """The state at t (s), extrapolated from the last edges (extrapolated=True)."""
        if math.isfinite(t):
            if self._t_heard is None:
                self._t_heard = t
            self._check_gone(t)
        return self._estimate(t, extrapolated=True)

    # --- internals -----------------------------------------------------------------------
    def _drop(self, reason: str) -> Estimate | None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self.edges_rejected += 1
        return None

    def _reject(self, tr: _Tracker, reason: str) -> Estimate | None:
        if reason == "spurious":
            tr.rejects += 1
        tr.reject_ema += 0.1 * (1.0 - tr.reject_ema)
        return self._drop(reason)

    def _accepted(self, t: float) -> Estimate:
        self.edges_accepted += 1
        self._t_last_edge = max(self._t_last_edge, t)
        return self._estimate(t, extrapolated=False)

    @staticmethod
    def _parity(rising: bool, direction: int) -> int:
        """Feature parity an edge crosses: 0 = leading edges, 1 = trailing edges."""
        return 0 if rising == (direction > 0) else 1

    def _R(self, v: float) -> float:
        c = self.config
        return c.position_noise**2 + (v * c.timing_noise) ** 2

    def _start(self, tr: _Tracker, t: float, rising: bool) -> bool:
        """First edge of a sheet on this sensor: the leading edge of line 0, entered feeding."""
        if not rising:
            return False
        if not self.present:
            self.present = True
            self.sheets += 1
            self.edges_accepted = 0
            self._suspect, self._suspect_next = self._suspect_next, False
        c = self.config
        tr.undo = tr.last_fit = None
        tr.active, tr.done = True, False
        tr.k, tr.direction, tr.t = 0, 1, t
        tr.X = [self._featl[0], 0.0, 0.0]
        tr.P = _diag(self._R(c.v_max), c.v_max**2, (c.v_max / 0.01) ** 2)
        tr.acquiring = c.acquire_edges - 1
        tr.rejects = 0
        tr.reject_ema = 0.0
        tr.speed_known = False
        tr.joined = None
        return True

    def _restart(self, tr: _Tracker, t: float, k: int, direction: int) -> None:
        """Re-acquire at feature k after a stop or a lost lock: the speed is the average over
        the gap since the last accepted edge, its uncertainty wide open."""
        tr.undo = tr.last_fit = None
        c = self.config
        tau = max(t - tr.t, 1e-9)
        v = (self._featl[k] - self._featl[tr.k]) / tau
        tr.X = [self._featl[k], v, 0.0]
        tr.P = _diag(self._R(v), max(v * v, (10 * c.v_min) ** 2), (c.v_max / 0.01) ** 2)
        tr.t, tr.k, tr.direction = t, k, direction
        tr.acquiring = c.acquire_edges - 1
        tr.rejects = 0
        tr.reject_ema += 0.1 * (1.0 - tr.reject_ema)
        tr.speed_known = True

    def _reversal(self, tr: _Tracker, tau: float) -> bool:
        """Does the overdue edge come from the sheet turning back over the last edge?

        With a direction hint, the hint decides. Otherwise: when the filter has the sheet
        decelerating, constant deceleration brings it back over the last edge after
        tau_r = -2 v / a; an edge near that time (0.5 to 2 tau_r) is the reversal. A sheet
        that stopped and stood still delivers its next edge much later: it resumes."""
        if self._hint is not None:
            return self._hint != tr.direction
        if not tr.speed_known:
            return False
        v, a = tr.X[1] * tr.direction, tr.X[2] * tr.direction
        if v <= 0.0 or a >= 0.0:
            return False
        tau_r = -2.0 * v / a
        return 0.5 * tau_r <= tau <= 2.0 * tau_r

    def _associate(self, tr: _Tracker, rising: bool, Xp: list[float]) -> int | None:
        x, v = Xp[0], Xp[1]
        dirs = [1 if v >= 0.0 else -1]
        if abs(v) < max(self.config.v_min, 0.02 * abs(tr.X[1]) + self.config.v_min):
            dirs.append(-dirs[0])
        best: int | None = None
        best_err = math.inf
        for d in dirs:
            par = self._parity(rising, d)
            sub = self._sub[par]
            j = min(max(bisect_left(sub, x), 1), len(sub) - 1)
            for jj in (j - 1, j):
                err = abs(sub[jj] - x)
                if err < best_err:
                    best_err, best = err, 2 * jj + par
        return best

    def _replace_if_better(self, tr: _Tracker, t: float, rising: bool) -> Estimate | None:
        """An edge inside the bounce window of the last accepted one, of the polarity of the
        feature that one was taken for: if it lies nearer that feature's predicted crossing,
        it is the real edge and the accepted one was a false pulse (a speck, or a flicker
        inside a line, that a gate widened by a missed edge let in): undo that update and make
        this one. Chatter after a real edge comes later than it, never nearer."""
        if tr.undo is None or tr.last_fit is None or tr.last_fit[0] != tr.t:
            return None
        _, k1, y1 = tr.last_fit
        if self._parity(rising, tr.direction) != k1 % 2:
            return None
        now = tr.snapshot()
        tr.restore(tr.undo)
        Xp, Pp = tr.predict(t, self.config.jerk_psd)
        if abs(self._featl[k1] - Xp[0]) >= y1:
            tr.restore(now)
            return None
        self._update(tr, t, k1, Xp, Pp, sequential=False)
        self.edges_accepted -= 1  # the edge taken before is dropped instead
        self._drop("replaced")
        return self._accepted(t)

    def _update(
        self,
        tr: _Tracker,
        t: float,
        k: int,
        Xp: list[float],
        Pp: list[list[float]],
        sequential: bool,
    ) -> None:
        c = self.config
        z = self._featl[k]
        y = z - Xp[0]
        tr.undo = tr.snapshot()
        tr.last_fit = (t, k, abs(y))
        tau = t - tr.t
        if c.filter == "kalman" or sequential:
            R = self._R(Xp[1])
            S = Pp[0][0] + R
            K = [Pp[0][0] / S, Pp[1][0] / S, Pp[2][0] / S]
            X = [Xp[i] + K[i] * y for i in range(3)]
            # Joseph form: (I - K H) Pp (I - K H)^T + R K K^T, H = [1 0 0]
            A = [[Pp[i][j] - K[i] * Pp[0][j] for j in range(3)] for i in range(3)]
            P = [[A[i][j] - K[j] * A[i][0] + R * K[i] * K[j] for j in range(3)] for i in range(3)]
        else:
            a, b, g = self._abg
            tau = max(tau, 1e-9)
            X = [Xp[0] + a * y, Xp[1] + b * y / tau, Xp[2] + 2.0 * g * y / (tau * tau)]
            # the covariance is kept only for the gate of the next edge
            P = _diag(self._R(X[1]) * 4.0, Pp[1][1], Pp[2][2])
        tr.X, tr.P, tr.t = X, [[0.5 * (P[i][j] + P[j][i]) for j in range(3)] for i in range(3)], t
        if k != tr.k:
            tr.direction = 1 if k > tr.k else -1
        tr.k = k
        tr.rejects = 0
        tr.reject_ema *= 0.9
        tr.speed_known = True

    def _horizon_gap(self, tr: _Tracker) -> float:
        """m, distance from the last accepted edge to the (max_missed + 1)-th edge ahead."""
        n = self.config.max_missed + 1
        k2 = tr.k + tr.direction * n
        if not 0 <= k2 < self._nfeat:
            return n * self._pitch / 2.0
        return abs(self._featl[k2] - self._featl[tr.k])

    def _interval(self, tr: _Tracker) -> float:
        """s, time the sheet needs at its current speed to cross max_missed + 1 edges."""
        return self._horizon_gap(tr) / max(abs(tr.X[1]), self.config.v_min)

    def _stale(self, tr: _Tracker, t: float) -> bool:
        return t - tr.t > (1.0 + self.config.stale_margin) * self._interval(tr)

    def _check_gone(self, t: float) -> None:
        if not self.present:
            return
        c = self.config
        # (a sheet joined part-way: its edges are rarely associated, any edge keeps it here)
        heard = max([self._t_last_edge] + [tr.t_seen for tr in self._trackers if tr.active and tr.joined])
        if t - heard > c.lost_timeout:
            # lost, not gone: a tracker that had not reached the pattern's end stopped part-way
            ends = [
                tr.k == self._nfeat - 1 if tr.direction > 0 else tr.k == 0
                for tr in self._trackers
                if tr.active
            ]
            # (not after a joined sheet, whose end is unknown: else one join would make every
            # later sheet a join)
            self._suspect_next = not all(ends) and not any(tr.joined for tr in self._trackers if tr.active)
            self._gone()
            return
        act = [tr for tr in self._trackers if tr.active]
        for tr in act:
            at_end = (tr.k == self._nfeat - 1 and tr.direction > 0) or (tr.k == 0 and tr.direction < 0)
            period = self._pitch / max(abs(tr.X[1]), c.v_min)
            if at_end and not tr.joined and t - tr.t > c.leave_periods * period:
                tr.done = True
            elif tr.joined and t - tr.t_seen > c.leave_periods * max(period, 2.0 * tr.interval):
                # joined part-way, the pattern's end is unknown: the sheet has gone when its
                # edges stop (a joined sheet that stops and goes on starts a new one)
                tr.done = True
        if act and all(tr.done for tr in act):
            self._gone()

    def _gone(self) -> None:
        self.present = False
        for tr in self._trackers:
            tr.active = False
            tr.done = False

    def _state(self, tr: _Tracker, t: float) -> tuple[float, float, float, bool]:
        """(x, v, a, fresh) of one tracker at t, extrapolation bounded when it is overdue."""
        tau = t - tr.t
        x0, v0, a = tr.X
        x = x0 + v0 * tau + 0.5 * a * tau * tau
        v = v0 + a * tau
        if tau <= 0.0:
            return x0 + v0 * tau, v0, a, True
        T = self._interval(tr)
        lim = (1.0 + self.config.stale_margin) * T
        if tau > lim:
            gap = self._horizon_gap(tr)
            vb = gap * (1.0 + self.config.stale_margin) / tau
            if abs(v) > vb or v * tr.direction < 0.0:
                v = math.copysign(vb, tr.direction)
                a = -v / tau
            x0 = self._featl[tr.k]
            x = x0 + tr.direction * min(abs(x - x0), gap)
            return x, v, a, False
        return x, v, a, True

    def _estimate(self, t: float, extrapolated: bool) -> Estimate:
        tr0, tr1 = self._trackers
        line_index = tr0.k // 2 if tr0.active else -1
        if not self.present or not (tr0.active or tr1.active):
            return Estimate(t, 0.0, 0.0, 0.0, self._skew, False, 0.0, extrapolated, line_index,
                            self.edges_accepted, self.edges_rejected)  # fmt: skip
        states = [(tr, self._state(tr, t)) for tr in (tr0, tr1) if tr.active and tr.speed_known]
        for tr, _ in states:
            if tr.joined is None and tr.acquiring == 0:
                # decided once the speed is known: was the silence before the first edge as
                # long as the blank leading margin takes to pass at that speed?
                tr.joined = tr.quiet * abs(tr.X[1]) < self.config.start_quiet_lines * self._pitch
                if tr.joined and not any(o.joined for o in self._trackers if o is not tr):
                    self.joined_sheets += 1
        if not states:
            tr = tr0 if tr0.active else tr1
            x = self._featl[tr.k]
            return Estimate(t, x, 0.0, 0.0, self._skew, True, 0.1, extrapolated, line_index,
                            self.edges_accepted, self.edges_rejected)  # fmt: skip
        v = sum(s[1] for _, s in states) / len(states)
        a = sum(s[2] for _, s in states) / len(states)
        by_sensor = {id(tr): s for tr, s in states}
        s0, s1 = by_sensor.get(id(tr0)), by_sensor.get(id(tr1))
        if s0 is not None and s1 is not None and s0[3] and s1[3]:
            self._skew = math.atan((s0[0] - s1[0]) / self.config.sensor_spacing)
        if s0 is not None:
            x = s0[0]
        else:
            assert s1 is not None
            x = s1[0] + self.config.sensor_spacing * math.tan(self._skew)
        fresh_states = [(tr, s) for tr, s in states if s[3]]
        fresh = len(fresh_states) == len(states)
        if fresh_states and not fresh:  # an overdue sensor must not drag a fresh one
            v = sum(s[1] for _, s in fresh_states) / len(fresh_states)
            a = sum(s[2] for _, s in fresh_states) / len(fresh_states)
            fresh = True
        q = (1.0 if fresh else 0.5) * (1.0 if len(states) == 2 else 0.7)
        q *= 1.0 - max(tr.reject_ema for tr, _ in states)
        # acquisition: full quality once the filter's velocity standard deviation is below 1 %
        # of the speed (floor 0.5 mm/s); the first edges of a sheet give a rough speed only
        std_v = max(math.sqrt(max(tr.P[1][1], 0.0)) for tr, _ in states)
        if std_v > 0.0:
            q *= min(1.0, max(0.01 * abs(v), 5e-4) / std_v)
        if any(tr.joined for tr, _ in states):
            q = min(q, JOINED_QUALITY)
        return Estimate(t, x, v, a, self._skew, True, float(min(max(q, 0.0), 1.0)), extrapolated,
                        line_index, self.edges_accepted, self.edges_rejected)  # fmt: skip


# m: the edge position error of an uncalibrated pattern, the spacing irregularity the look-up
# table corrects (seed paper, sec. 2.2); 3 % of the 0.6 mm pitch, as the simulated printer
# (mts_core/lines.py, sigma 3 %)
UNCALIBRATED_POSITION_NOISE = 18e-6


DIRECTION_SPEED = 1e-3  # m/s: a driving roller slower than this gives no direction hint


def direction_hint(roller_speed: float) -> int | None:
    """The hint for ``Estimator.set_direction`` from the driving roller's surface speed: the
    sheet moves the way the roller turns; None when it is (nearly) still or not finite."""
    if not math.isfinite(roller_speed) or abs(roller_speed) < DIRECTION_SPEED:
        return None
    return 1 if roller_speed > 0.0 else -1


def uncalibrated(config: EstimatorConfig) -> EstimatorConfig:
    """``config`` for a table that is only the nominal pitch (no calibration): each edge is
    off the nominal position by the printing's irregularity, so that is the position
    measurement's noise at least. With the table's 2 um the filter trusted the nominal
    positions, slipped two lines and peaked 152 % off at 150 mm/s (RMS 7.2 %); with this floor
    4.5 % (RMS 1.6 %), and at 60 mm/s 11.8 -> 8.0 % (tests/core/test_estimator_accuracy.py)."""
    if config.position_noise >= UNCALIBRATED_POSITION_NOISE:
        return config
    return replace(config, position_noise=UNCALIBRATED_POSITION_NOISE)


def with_table(config: EstimatorConfig, table: LineTable) -> EstimatorConfig:
    """The same settings over another table."""
    return replace(config, table=table)
