"""The paper's velocity computation: lines counted over a window, low-pass filtered, and the
acceleration by differentiation (seed paper, sec. 5.2: "proper signal filtering is used to
remove the noise from the sensor signals"; conclusions: the "relatively coarse resolution of
the laser on/off sensor").

The sheet's position is known only at the edges it has crossed: the table position of the
last edge counted (the look-up table corrects the uneven spacing, as the paper's Simulink LUT
block did). Once per sample, at a fixed rate as a DAQ model runs,

    v_raw(t) = (x(t) - x(t - W)) / W        x(t): table position of the last edge at or before t
    v(t)     = v(t - T) + T / (tau + T) (v_raw(t) - v(t - T))               first-order low-pass
    a(t)     = a(t - T) + T / (tau + T) ((v(t) - v(t - T)) / T - a(t - T))  differentiated, filtered

averaged over the two sensors. The resolution of v_raw is one edge spacing over the window
(0.3 mm / W); the window and the filter delay the estimate by about W / 2 + tau.

Counting, as a counter on the sensor's output does: every switch of a sensor advances its
count by one edge, by two when the polarity shows that a switch was missed (a dark line starts
with a rising edge, at an even table index). The first rising edge of a sheet is the leading
edge of line 0. The sheet is present from its first edge until, past its last line, no edge
has come for ``leave_periods`` times the last edge interval; part-way through the pattern
only ``lost_timeout`` s without an edge ends it (a pause there is the sheet slowing or
stopping). Edge times only order the edges in the window: the method needs no
finer timing than the DAQ sample that saw the switch. Feeding forward only (the paper's rig).

A sheet joined part-way (the estimator started with it under the sensors: less than
``start_quiet_lines`` pitches of travel without a switch before the first one) is counted from
an unknown line: its quality is held at ``JOINED_QUALITY`` until the next sheet, as in
:class:`Estimator`. So is the sheet after one that went quiet before its last line (it stopped
under the sensors: it may be the same sheet going on).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from mts_core.estimation.estimator import JOINED_QUALITY, Estimate, Estimator, EstimatorConfig, _features
from mts_core.estimation.fused import FusedConfig, FusedEstimator
from mts_core.fields import Described, described
from mts_core.values import frozen_reduce

METHODS = ("kalman", "counting", "fused")
TIME_EPS = 1e-9  # s, two instants this close are the same DAQ sample


@dataclass(frozen=True)
class CountingConfig:
    """Window and filter of the counting method (docs/estimator.md argues the defaults)."""

    window: float = 0.5  # s, W: edges counted over this long
    filter_time: float = 0.05  # s, tau of the low-pass on velocity and on acceleration

    def __post_init__(self) -> None:
        for name in ("window", "filter_time"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v <= 10.0):
                raise ValueError(f"CountingConfig.{name} = {v} s is outside (0, 10] s")

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


class _Counter:
    """One sensor: its edge count and the (t, table position) of the edges in the window."""

    def __init__(self) -> None:
        self.k = -1  # table index of the last edge counted, -1 = none yet
        self.t_last = -math.inf
        self.interval = math.inf  # s, between the last two edges
        self.hist: deque[tuple[float, float]] = deque()

    def reset(self) -> None:
        self.__init__()  # type: ignore[misc]


class CountingEstimator:
    """Same interface as :class:`Estimator` (``on_edge``, ``predict``, ``counts``,
    ``present``), with the paper's counting in place of the Kalman filter."""

    def __init__(self, config: EstimatorConfig, counting: CountingConfig | None = None) -> None:
        self.config = config
        self.counting = counting or CountingConfig()
        self._featl: list[float] = _features(config.table).tolist()  # read per edge and sample
        self._last_feat = len(self._featl) - 1
        self._sensors = (_Counter(), _Counter())
        self.present = False
        self.sheets = 0  # sheets started (a new one resets what belongs to a sheet)
        self.edges_accepted = 0
        self.edges_rejected = 0
        self.counts: dict[str, int] = {}
        self._v: float | None = None
        self._a = 0.0
        self._t: float | None = None
        self._skew = 0.0
        self._t_heard: float | None = None  # s, the first time this estimator was given
        self._quiet = math.inf  # s without a switch (or without listening) before this sheet's first
        self._joined: bool | None = None  # this sheet joined part-way (None: speed not known yet)
        self.joined_sheets = 0
        self._suspect_next = False  # the last sheet stopped part-way: the next may be it again

    def set_direction(self, direction: int | None) -> None:
        if direction not in (None, 1, -1):
            raise ValueError(f"direction must be +1, -1 or None, got {direction}")

    def on_encoder(self, t: float, angle: float, rate: float, driving_angle: float = math.nan) -> None:
        """The counting method reads the line sensors only."""

    def edge_position(self, sensor: int) -> float:
        """m, the table position of the last edge ``sensor`` counted (nan: none yet)."""
        k = self._sensors[sensor].k
        return self._featl[k] if k >= 0 else math.nan

    def _drop(self, reason: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self.edges_rejected += 1

    def on_edge(self, t: float, sensor: int, rising: bool) -> Estimate | None:
        """Count one switch of a sensor; None when it is dropped (``counts`` says why)."""
        if sensor not in (0, 1):
            self._drop("bad_sensor")
            return None
        if not math.isfinite(t):
            self._drop("nan_stamp")
            return None
        c = self._sensors[sensor]
        if t < c.t_last:
            self._drop("backwards_stamp")
            return None
        if self._t_heard is None:
            self._t_heard = t
        self._check_gone(t)
        if not self.present:
            seen = max(self._t_heard, *(s.t_last for s in self._sensors))
            c.t_last = t  # a dropped switch still ends the silence
            if not rising:  # a sheet starts dark: its first switch is line 0's leading edge
                self._drop("spurious")
                return None
            for s in self._sensors:
                s.reset()
            self.present = True
            self.sheets += 1
            self._v, self._a, self._t = None, 0.0, None
            self._quiet, self._joined = (0.0 if self._suspect_next else t - seen), None
            self._suspect_next = False
        if c.k < 0:
            if not rising:
                self._drop("spurious")
                return None
            k = 0
        else:
            k = c.k + 1
            if (k % 2 == 0) != bool(rising):
                k += 1  # the polarity says one switch was missed
        if k > self._last_feat:
            self._drop("beyond_pattern")
            return None
        if c.t_last > -math.inf:
            c.interval = t - c.t_last
        c.k, c.t_last = k, t
        c.hist.append((t, self._featl[k]))
        self.edges_accepted += 1
        return self._estimate(t, extrapolated=False)

    def _check_gone(self, t: float) -> None:
        if not self.present:
            return
        c = self.config
        s0, s1 = self._sensors
        last = max(s0.t_last, s1.t_last)
        interval = min(s0.interval, s1.interval)
        # past its last line (or joined, its end unknown) the sheet has gone once no switch has
        # come for leave_periods edge intervals; part-way through the pattern a pause is the
        # sheet slowing or stopping (stick-slip at a light nip): only lost_timeout ends it
        end = self._last_feat  # every sensor that has counted is at the pattern's end
        at_end = (s0.k >= 0 or s1.k >= 0) and (s0.k < 0 or s0.k >= end) and (s1.k < 0 or s1.k >= end)
        limit = c.lost_timeout
        if (at_end or self._joined) and math.isfinite(interval):
            limit = min(c.leave_periods * interval, c.lost_timeout)
        # (edges and samples on the DAQ's grid put t - last exactly on the limit: a tie the graph's
        # integer ns and the core's floats broke apart, the sheet gone one sample apart)
        if t - last > limit + TIME_EPS:
            self.present = False
            # lost before its last line: the sheet stopped part-way, and what moves next may be
            # that sheet again, from the line it stopped at (not after a joined sheet, whose
            # end is unknown: else one join would make every later sheet a join)
            self._suspect_next = not at_end and self._joined is not True

    def predict(self, t: float) -> Estimate:
        """The state at the sample instant t (s): advances the window and the filters."""
        if math.isfinite(t):
            if self._t_heard is None:
                self._t_heard = t
            self._check_gone(t)
        if not self.present or not math.isfinite(t):
            return self._estimate(t, extrapolated=True)
        W = self.counting.window
        t_w = t - W + TIME_EPS  # edges on a DAQ sample grid fall exactly on the window's start
        raws = []
        for s in self._sensors:
            h = s.hist
            while len(h) > 2 and h[1][0] <= t_w:
                h.popleft()  # keep the last edge at or before t - W
            if len(h) < 2:
                continue
            t_then, x_then = h[0]
            span = W if t_then <= t_w else t - t_then  # the window is not yet full
            if span > 0.0:
                raws.append((h[-1][1] - x_then) / span)
        if raws:
            v_raw = sum(raws) / len(raws)
            if self._v is None or self._t is None:
                self._v, self._t = v_raw, t
            elif t > self._t:
                T = t - self._t
                g = T / (self.counting.filter_time + T)
                v_new = self._v + g * (v_raw - self._v)
                self._a += g * ((v_new - self._v) / T - self._a)
                self._v, self._t = v_new, t
        return self._estimate(t, extrapolated=True)

    def _estimate(self, t: float, extrapolated: bool) -> Estimate:
        s0, s1 = self._sensors
        line_index = s0.k // 2 if s0.k >= 0 else -1
        if not self.present:
            return Estimate(t, 0.0, 0.0, 0.0, self._skew, False, 0.0, extrapolated, line_index,
                            self.edges_accepted, self.edges_rejected)  # fmt: skip
        feats = self._featl
        if s0.k >= 0 and s1.k >= 0:
            self._skew = math.atan((feats[s0.k] - feats[s1.k]) / self.config.sensor_spacing)
        ref = s0 if s0.k >= 0 else s1
        x = feats[ref.k] if ref.k >= 0 else 0.0
        # full quality once both sensors fill a whole window
        t_w = t - self.counting.window + TIME_EPS
        h0, h1 = s0.hist, s1.hist
        full = len(h0) >= 2 and h0[0][0] <= t_w and len(h1) >= 2 and h1[0][0] <= t_w
        q = 1.0 if full else (0.5 if self._v is not None else 0.1)
        if self._joined is None and self._v is not None:
            self._joined = (
                self._quiet * abs(self._v) < self.config.start_quiet_lines * self.config.table.pitch
            )
            self.joined_sheets += self._joined
        if self._joined:
            q = min(q, JOINED_QUALITY)
        return Estimate(t, x, self._v or 0.0, self._a, self._skew, True, q, extrapolated, line_index,
                        self.edges_accepted, self.edges_rejected)  # fmt: skip


def make_estimator(
    config: EstimatorConfig,
    method: str = "kalman",
    counting: CountingConfig | None = None,
    fused: FusedConfig | None = None,
) -> Estimator | CountingEstimator | FusedEstimator:
    """The sheet-state estimator of ``method``: ``kalman`` (edge timestamps into a Kalman
    filter), ``counting`` (the paper's counted lines, window and low-pass) or ``fused`` (the
    driven roller's encoder fitted to the line edges,
    mts_core.estimation.fused; ``fused.slow_channel``'s method)."""
    if method == "kalman":
        return Estimator(config)
    if method == "counting":
        return CountingEstimator(config, counting)
    if method == "fused":
        fused = fused or FusedConfig()
        line = Estimator(config) if fused.slow_channel == "kalman" else CountingEstimator(config, counting)
        return FusedEstimator(line, fused)
    raise ValueError(f"estimator method {method!r} is not one of {', '.join(METHODS)}")


# the estimator's settings by the names the line_velocity_estimator node's parameters give
# them (its parameters are generated from these): EstimatorConfig's settings, the counting
# window and filter, FusedConfig's settings
FILTER_FIELDS = (
    "sensor_spacing", "spot_size", "pulse_fraction", "filter", "jerk_psd", "position_noise", "timing_noise",
    "alpha", "gate_sigma", "gate_min", "leave_periods", "lost_timeout", "v_max",
)  # fmt: skip
FUSED_FIELDS = (
    "slow_channel", "roller_radius", "scale_prior", "runout_prior", "edge_noise", "scale_walk", "offset_walk",
    "learn_runout", "learn_driving_runout", "driving_runout_prior", "learn_inertia", "inertia_prior", "rate_angle", "accel_filter", "encoder_stale",
)  # fmt: skip
COUNTING_PARAMS = {"count_window": "window", "count_filter": "filter_time"}
COUNTING_SETTINGS = (
    Described("count_window", 0.5, "s, counting: window the lines are counted over", "s", 1e-3, 10.0, None),
    Described("count_filter", 0.05, "s, counting: low-pass time constant on velocity and acceleration", "s",
              1e-4, 10.0, None),
)  # fmt: skip


def estimator_settings() -> dict[str, Described]:
    """Every setting of the estimator a user may set, by its node parameter's name."""
    out = {d.name: d for d in described(EstimatorConfig, FILTER_FIELDS)}
    out.update({d.name: d for d in COUNTING_SETTINGS})
    out.update({d.name: d for d in described(FusedConfig, FUSED_FIELDS)})
    return out


def estimator_from_params(
    config: EstimatorConfig, method: str, params: dict[str, Any] | None = None
) -> Estimator | CountingEstimator | FusedEstimator:
    """``make_estimator`` with settings named as the node's parameters (``params``: name ->
    value; an unknown name is a ValueError naming it and the known ones)."""
    from dataclasses import fields, replace

    params = dict(params or {})
    est_names = {f.name for f in fields(EstimatorConfig)} - {"table"}
    fused_names = {f.name for f in fields(FusedConfig)}
    unknown = sorted(set(params) - est_names - fused_names - set(COUNTING_PARAMS))
    if unknown:
        known = ", ".join(sorted(est_names | fused_names | set(COUNTING_PARAMS)))
        raise ValueError(f"unknown estimator setting(s) {', '.join(unknown)} (known: {known})")
    config = replace(config, **{k: v for k, v in params.items() if k in est_names})
    counting = CountingConfig(
        **{COUNTING_PARAMS[k]: float(v) for k, v in params.items() if k in COUNTING_PARAMS}
    )
    fused = FusedConfig(**{k: v for k, v in params.items() if k in fused_names})
    return make_estimator(config, method, counting, fused)
