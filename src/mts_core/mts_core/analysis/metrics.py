"""Step-response and steady-state metrics of a sheet-speed run.

All inputs SI: times in s, speeds in m/s. A run is the sheet speed ``v(t)`` measured while
the sheet is under the line sensors, against a constant target ``r``. Definitions (stated
so that runs from the simulation and from the rig are compared alike):

- steady window: the last ``steady_fraction`` of the measured interval;
- steady-state error (%): ``100 * (mean(v) - r) / r`` over the steady window (signed; the
  summary reports it signed and its magnitude is what the 0.5 % target bounds);
- rise time (s): from the first measurement until ``v`` first comes within 10 % of the
  initial gap ``|r - v0|`` of the target (the 90 % point of the correction). Zero when the
  run starts within ``band`` of the target; NaN when it never gets there;
- overshoot (%): ``100 * max(v - r) / r`` after the rise point when ``v0 < r`` (mirror for
  ``v0 > r``), 0 when there is none;
- settling time (s): from the first measurement until ``v`` stays within ``band`` of ``r``
  for the rest of the run, the run's last ``tail_fraction`` excluded (where the last printed
  lines pass the sensors the estimate falls off with the sheet: not a control transient);
- IAE (m): integral of ``|r - v|`` over the measured interval (trapezoidal).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class StepMetrics:
    target_mps: float
    sheet_speed_mean_mps: float
    steady_state_error_pct: float
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    iae_m: float
    duration_s: float
    samples: int

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


# s: a sample this close to a window's computed start is in the window. A start computed from
# sample instants (2 ms multiples: the steady window's from its ends, the whole sheet's as the
# first present sample plus 0.5 s) can fall exactly on an instant; the core loop's instants are
# float sums of the period, the graph's integer nanoseconds over 1e9, so rounding alone decided
# whether that sample was in (a verify at 0.2 N / 150 mm/s, seed 0, differed by one sample:
# 1.8e-4 % of steady RMS)
WINDOW_EPS = 1e-9


def steady_start(t0: float, t1: float, steady_fraction: float) -> float:
    """s, the start of the steady window over [t0, t1] (s): its last ``steady_fraction``, less
    WINDOW_EPS, so a sample on the start is in it whichever clock stamped it. Compare
    ``t >= steady_start(...)``."""
    return t0 + (1.0 - steady_fraction) * (t1 - t0) - WINDOW_EPS


def steady_slice(t: NDArray[np.float64], steady_fraction: float) -> slice:
    if t.size == 0:
        return slice(0, 0)
    t_start = steady_start(float(t[0]), float(t[-1]), steady_fraction)
    i0 = int(np.searchsorted(t, t_start, side="left"))
    return slice(min(i0, t.size - 1), t.size)


def step_metrics(
    t_in: ArrayLike,
    v_in: ArrayLike,
    target: float,
    steady_fraction: float = 0.4,
    band: float = 0.02,
    tail_fraction: float = 0.05,
) -> StepMetrics:
    """Metrics of the measured sheet speed ``v(t)`` against the constant ``target``."""
    t: NDArray[np.float64] = np.asarray(t_in, dtype=float)
    v: NDArray[np.float64] = np.asarray(v_in, dtype=float)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError(f"t and v must be 1-D of equal length, got {t.shape} and {v.shape}")
    if not target > 0:
        raise ValueError(f"target must be > 0 m/s, got {target}")
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    if t.size < 2:
        nan = math.nan
        return StepMetrics(target, nan, nan, nan, nan, nan, nan, 0.0, int(t.size))
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    ss = steady_slice(t, steady_fraction)
    mean_ss = float(np.mean(v[ss]))
    sse = 100.0 * (mean_ss - target) / target
    err = target - v
    iae = float(np.sum(0.5 * (np.abs(err[1:]) + np.abs(err[:-1])) * np.diff(t)))
    v0 = float(v[0])
    gap = target - v0
    if abs(gap) <= band * target:
        rise = 0.0
        i_rise = 0
    else:
        reached = np.nonzero(np.sign(gap) * (v - (target - 0.1 * gap)) >= 0)[0]
        i_rise = int(reached[0]) if reached.size else -1
        rise = float(t[i_rise] - t[0]) if i_rise >= 0 else math.nan
    if i_rise >= 0:
        beyond = np.sign(gap if gap != 0 else 1.0) * (v[i_rise:] - target)
        overshoot = max(0.0, 100.0 * float(np.max(beyond)) / target)
    else:
        overshoot = 0.0
    t_end = t[0] + (1.0 - tail_fraction) * (t[-1] - t[0])
    n_body = max(1, int(np.searchsorted(t, t_end, side="right")))
    outside = np.nonzero(np.abs(v[:n_body] - target) > band * target)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == n_body - 1:
        settling = math.nan
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    return StepMetrics(
        target_mps=float(target),
        sheet_speed_mean_mps=mean_ss,
        steady_state_error_pct=sse,
        rise_time_s=rise,
        overshoot_pct=overshoot,
        settling_time_s=settling,
        iae_m=iae,
        duration_s=float(t[-1] - t[0]),
        samples=int(t.size),
    )


class Figures:
    """A window's figures as a summary's flat entries: ``PREFIX_name``, floats."""

    def as_dict(self, prefix: str) -> dict[str, float]:
        return {f"{prefix}_{k}": float(v) for k, v in asdict(self).items()}  # type: ignore[call-overload]


@dataclass(frozen=True)
class RippleMetrics(Figures):
    """How the TRUE sheet speed holds the target over a window (DESIGN.md, "A controller is
    judged ... by ripple"): the signed mean, the RMS and the peak-to-peak of the speed error
    ``v - r`` in % of ``r``, and the registration error: how far the sheet is from an ideal
    sheet that entered the window with it and moved at exactly ``r`` (max |x - x_ideal| in m)."""

    mean_pct: float
    rms_pct: float
    pp_pct: float
    position_error_m: float
    duration_s: float


def running_integral(t: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """The integral of ``y`` over ``t`` from ``t[0]`` to each sample (trapezoidal; 0 at the
    first): the ideal sheet's travel at the target, a shaft's angle from its surface speed."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))


def ripple_metrics(
    t_in: ArrayLike, v_in: ArrayLike, x_in: ArrayLike, target: float | ArrayLike
) -> RippleMetrics:
    """Ripple of the sheet speed ``v(t)`` (m/s) and position ``x(t)`` (m) against ``target``
    (m/s: a constant, or its value at each sample when it changes during the run) over the
    samples given (the caller picks the window). The ideal sheet moves at the target:
    x_ideal = x(t0) + integral of the target (trapezoidal)."""
    t = np.asarray(t_in, dtype=float)
    v = np.asarray(v_in, dtype=float)
    x = np.asarray(x_in, dtype=float)
    if not (t.shape == v.shape == x.shape) or t.ndim != 1:
        raise ValueError(f"t, v and x must be 1-D of equal length, got {t.shape}, {v.shape}, {x.shape}")
    r = np.broadcast_to(np.asarray(target, dtype=float), t.shape)
    if not np.all(r > 0):
        raise ValueError(f"target must be > 0 m/s, got {np.min(r)}")
    ok = np.isfinite(t) & np.isfinite(v) & np.isfinite(x)
    t, v, x, r = t[ok], v[ok], x[ok], r[ok]
    if t.size < 2:
        nan = math.nan
        return RippleMetrics(nan, nan, nan, nan, 0.0)
    e = 100.0 * (v - r) / r
    x_ideal = x[0] + running_integral(t, r)
    return RippleMetrics(
        mean_pct=float(np.mean(e)),
        rms_pct=float(np.sqrt(np.mean(e * e))),
        pp_pct=float(np.max(e) - np.min(e)),
        position_error_m=float(np.max(np.abs(x - x_ideal))),
        duration_s=float(t[-1] - t[0]),
    )


# A point that misses its bars is told apart by what its error is made of (mts envelope's
# "why"): the sheet stalling (stick-slip: the nip's grip, not a law), the sheet's first moments
# (the estimate and the learned feed-forwards still converging), a ripple once per turn of the
# rollers (their run-out), a bias, or none of these (the loop itself).
STALL_FRACTION = 0.5  # 1: a sheet slower than this fraction of its target is stalled
START_S = 0.5  # s: the whole-sheet window's first part whose share of its error is reported


@dataclass(frozen=True)
class ErrorMechanisms(Figures):
    """What a run's TRUE sheet-speed error ``e = 100 (v - r) / r`` is made of:

    - ``stall_fraction``: of the whole-sheet window's samples, the share with the sheet below
      STALL_FRACTION of its target (stick-slip stalls it; a held loop never does);
    - ``start_share``: of the whole-sheet window's sum of e^2, the share in its first START_S s;
    - ``turn_share``: of the steady window's variance of e, the share in its component once
      per turn of the driving shaft (the least-squares fit of cos and sin of the shaft's angle:
      what the rollers' run-out makes);
    - ``mean_share``: of the steady window's mean square of e, the share of its mean squared;
    - ``nip_force_min_n``, ``nip_force_max_n``: the true nip normal force's extremes over the
      whole-sheet window (N; NaN without it): the grip mu N swings with it, and where it falls
      below the sheet's drag over mu the nip slides and the sheet stalls (on the test-bed the
      rollers' run-out through the adjuster's spring swings it, docs/batch.md)."""

    stall_fraction: float
    start_share: float
    turn_share: float
    mean_share: float
    nip_force_min_n: float
    nip_force_max_n: float


def error_mechanisms(
    t_in: ArrayLike, v_in: ArrayLike, r_in: ArrayLike, angle_in: ArrayLike, steady_in: ArrayLike,
    whole_in: ArrayLike, force_in: ArrayLike | None = None,
) -> ErrorMechanisms:  # fmt: skip
    """:class:`ErrorMechanisms` of the sheet speed ``v`` (m/s) against the target ``r`` (m/s,
    > 0) at the samples ``t`` (s), the driving shaft at ``angle`` (rad), the true nip normal
    force ``force`` (N, optional), over the samples the masks ``steady`` and ``whole`` select
    (NaN where a window holds fewer than 3 samples)."""
    t = np.asarray(t_in, dtype=float)
    v = np.asarray(v_in, dtype=float)
    r = np.broadcast_to(np.asarray(r_in, dtype=float), t.shape)
    angle = np.asarray(angle_in, dtype=float)
    steady = np.asarray(steady_in, dtype=bool)
    whole = np.asarray(whole_in, dtype=bool)
    if not (t.shape == v.shape == angle.shape == steady.shape == whole.shape) or t.ndim != 1:
        raise ValueError("t, v, angle and the two masks must be 1-D of equal length")
    ok = np.isfinite(t) & np.isfinite(v) & np.isfinite(r) & np.isfinite(angle) & (r > 0)
    e = np.where(ok, 100.0 * (v - r) / np.where(r > 0, r, 1.0), 0.0)
    nan = math.nan
    force = np.full(t.shape, nan) if force_in is None else np.asarray(force_in, dtype=float)
    if force.shape != t.shape:
        raise ValueError("the nip force must be of t's length")
    stall = start = turn = mean_share = f_min = f_max = nan
    w = whole & ok
    if np.count_nonzero(w) >= 3:
        stall = float(np.mean(v[w] < STALL_FRACTION * r[w]))
        fw = force[w & np.isfinite(force)]
        if fw.size >= 3:
            f_min, f_max = float(np.min(fw)), float(np.max(fw))
        total = float(np.sum(e[w] ** 2))
        first = w & (t < float(t[w][0]) + START_S)
        start = float(np.sum(e[first] ** 2)) / total if total > 0.0 else 0.0
    s = steady & ok
    if np.count_nonzero(s) >= 3:
        es = e[s]
        ms = float(np.mean(es * es))
        mean_share = float(np.mean(es)) ** 2 / ms if ms > 0.0 else 0.0
        dev = es - float(np.mean(es))
        var = float(np.mean(dev * dev))
        basis = np.column_stack((np.cos(angle[s]), np.sin(angle[s]), np.ones(es.size)))
        coef, *_ = np.linalg.lstsq(basis, es, rcond=None)
        fit = basis[:, :2] @ coef[:2]
        turn = min(1.0, float(np.mean((fit - float(np.mean(fit))) ** 2)) / var) if var > 0.0 else 0.0
    return ErrorMechanisms(stall, start, turn, mean_share, f_min, f_max)
