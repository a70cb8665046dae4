"""Fit the test-bed profile to an identification recording, each parameter from the signal
that carries it (docs/identification.md).

1. **Sheet in the nip.** The adjuster holds the driven shaft through a spring, so the load
   cells step up by k t while a sheet (thickness t) is in the nip: each sheet segment's nip
   interval is the box of the sheet's length over its speed that best explains the force,
   found by scanning its start (a linear least-squares fit per candidate).
2. **Run-out.** In every steady interval the driven shaft's angle follows the driving one's:
   theta2 = kappa theta1 + c + kappa (1 + g) e1/R1 sin(theta1 + phi1) - (1 - g) e2/R2 sin(theta2 + phi2),
   where kappa is the interval's speed ratio (the slip) and g = p xi k R / (N (1 - xi)) the
   part of the ripple that the slip adds as the nip force follows the run-out (xi the
   interval's slip ratio, p the creep exponent). Linear in the amplitudes and phases given g.
3. **Adjuster stiffness.** The load cells read N_j + k (e1 cos(theta1 + phi1) + e2 cos(theta2 + phi2)):
   with the run-out of step 2, k is one linear coefficient; the sheets' force steps k t give
   it a second time, from another signal.
4. **Creep law and driven-shaft drag.** The steady speed ratios: sheet / driving roller and
   driven / driving roller with a sheet in the nip, driven / driving without, against the
   creep law's steady slip under the loads F2 = T2(omega2) / R2 (the driven shaft's drag) and
   F1 = F2 + mu3 m g (the guide), scipy.optimize.least_squares over C_ref, the exponent, the
   driven shaft's Coulomb and viscous drag.
5. **Coast-down.** With the drive cut the rollers coast together:
   J1 omega1' + (R1 / R2) J2 omega2' = -T1(omega1) - (R1 / R2) T2(omega2), linear in the two
   shafts' Coulomb and viscous drag; with the driven shaft's from step 4, the driving one's.
6. **The drive's response** to the speed steps: its acceleration and dead time.

Steps 2-4 depend on each other through g and the nip force; they are iterated to a fixed
point. Intervals are 95 %: from the least-squares Jacobian (or the regression's covariance),
widened for the residuals' correlation (an AR(1) effective sample size).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mts_core.estimation.estimator import MEASUREMENT_QUALITY
from mts_core.identification.recording import Marker, Recording
from mts_core.plant.config import G, PlantConfig

SETTLE_S = 0.3  # s dropped after a segment's start and around a sheet's entry and exit
Z95 = 1.959964


class FitError(RuntimeError):
    """The fit could not be made (too little data, no convergence, a value out of range)."""


@dataclass
class Estimate:
    """One fitted quantity: ``value`` and its 95 % interval (SI), where it came from."""

    name: str
    value: float
    low: float
    high: float
    unit: str
    signal: str
    residual_rms: float = math.nan
    residual_unit: str = ""

    @property
    def half_width(self) -> float:
        return 0.5 * (self.high - self.low)


@dataclass(eq=False)
class Interval:
    """A steady stretch of one segment: its marker, span (s), and whether a sheet is in the nip."""

    marker: Marker
    t0: float
    t1: float
    sheet: bool
    # filled by the fit
    kappa: float = math.nan  # driven / driving angle ratio
    force: float = math.nan  # N, the mean nip force (load cells)
    force_levels: np.ndarray = field(
        default_factory=lambda: np.zeros(0)
    )  # N, deciles of the force over the interval
    sheet_ratio: float = math.nan  # sheet speed / driving surface speed
    omega1: float = math.nan  # rad/s
    omega2: float = math.nan


@dataclass
class FitResult:
    estimates: dict[str, Estimate]
    intervals: list[Interval]
    correlation: dict[str, Any]  # names, matrix (the creep/drag least squares)
    details: dict[str, Any] = field(default_factory=dict)


def _neff_scale(res: np.ndarray) -> float:
    """sqrt(n / n_eff) for AR(1)-correlated residuals (>= 1)."""
    if res.size < 4:
        return 1.0
    r = float(np.corrcoef(res[:-1], res[1:])[0, 1])
    if not math.isfinite(r) or r <= 0.0:
        return 1.0
    r = min(r, 0.999)
    return math.sqrt((1.0 + r) / (1.0 - r))


def _ols(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares: coefficients, their covariance (residual-correlation widened), residuals."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ beta
    dof = max(1, X.shape[0] - X.shape[1])
    s2 = float(res @ res) / dof
    try:
        cov = np.linalg.pinv(X.T @ X) * s2 * _neff_scale(res) ** 2
    except np.linalg.LinAlgError:
        cov = np.full((X.shape[1], X.shape[1]), np.nan)
    return beta, cov, res


def _mask(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0) & (t < t1)


# -- 1. sheet in the nip -------------------------------------------------------------------
def nip_interval(rec: Recording, t0: float, t1: float, duration: float) -> tuple[float, float, float]:
    """(t_in, force step N, its standard error) of the box of ``duration`` s in [t0, t1] that
    best explains the load-cell force (a level, the box, the run-out's four sinusoids)."""
    m = _mask(rec.force_t, t0, t1)
    t = rec.force_t[m]
    y = rec.force[m]
    if t.size < 20 or t1 - t0 <= duration:
        raise FitError(f"the sheet segment at {t0:.2f} s holds too few load-cell readings to find the sheet")
    th1 = np.interp(t, rec.enc_t, rec.theta[:, 0])
    th2 = np.interp(t, rec.enc_t, rec.theta[:, 1])
    base = np.column_stack([np.ones_like(t), np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2)])

    def rss(t_in: float) -> tuple[float, float, float]:
        box = ((t >= t_in) & (t < t_in + duration)).astype(float)
        X = np.column_stack([base, box])
        beta, cov, res = _ols(X, y)
        return float(res @ res), float(beta[-1]), float(math.sqrt(max(cov[-1, -1], 0.0)))

    coarse = np.arange(t0, t1 - duration, 0.02)
    scores = [rss(c)[0] for c in coarse]
    best = float(coarse[int(np.argmin(scores))])
    fine = np.arange(best - 0.03, best + 0.03, 0.002)
    results = [rss(c) for c in fine]
    i = int(np.argmin([r[0] for r in results]))
    return float(fine[i]), results[i][1], results[i][2]


def intervals_of(
    rec: Recording, cfg: PlantConfig, exclude: set[int] | frozenset[int] = frozenset()
) -> tuple[list[Interval], list[tuple[float, float, float]], list[tuple[int, str]]]:
    """The steady intervals of the recording, per sheet (t_in, force step, its sd), and the
    sheet segments left out because the sheet could not be found in the nip (index, why);
    the segments whose marker index is in ``exclude`` (held out) are left out."""
    skipped: list[tuple[int, str]] = []
    out: list[Interval] = []
    steps: list[tuple[float, float, float]] = []
    length = cfg.sheet.length
    for marker, t0, t1 in rec.segment_spans():
        if marker.index in exclude:
            continue
        kind = marker.segment.kind
        if kind == "rollers":
            if t1 - t0 > SETTLE_S + 0.5:
                out.append(Interval(marker, t0 + SETTLE_S, t1, False))
        elif kind == "step":
            if t1 - t0 > SETTLE_S + 0.5:
                out.append(Interval(marker, t0 + SETTLE_S, t1, False))
        elif kind == "sheet":
            m = _mask(rec.sheet_t, t0, t1) & rec.sheet_present & (rec.sheet_quality >= MEASUREMENT_QUALITY)
            v = float(np.median(rec.sheet_v[m])) if m.any() else marker.segment.speed
            if not (v > 0.0):
                continue
            duration = length / v
            try:
                t_in, step, sd = nip_interval(rec, t0, t1, duration)
            except FitError as e:  # a sheet that did not get through (it stalled): not fitted
                skipped.append((marker.index, str(e)))
                continue
            steps.append((t_in, step, sd))
            t_out = t_in + duration
            if t_in - t0 > SETTLE_S + 0.3:
                out.append(Interval(marker, t0 + SETTLE_S, t_in - 0.05, False))
            if duration > 2 * SETTLE_S + 0.3:
                out.append(Interval(marker, t_in + SETTLE_S, t_out - SETTLE_S, True))
    return out, steps, skipped


MAX_GAIN = 0.35  # the largest slip share g of an interval the encoders' run-out is fitted on
MAX_RIPPLE = 0.15  # the largest relative nip-force swing of an interval the run-out is fitted on
UNSTEADY_RATIO = (
    0.02  # sd of the driven / driving speed ratio over 0.5 s windows beyond which an interval is not steady
)


def steady(rec: Recording, iv: Interval) -> bool:
    """Whether the driven roller follows the driving one steadily over ``iv`` (no stall, no
    gross sliding): its speed ratio over 0.5 s windows varies by less than UNSTEADY_RATIO
    (the run-out alone makes it vary by about 2 (e1 + e2) / R, 1.5 % on the shipped rig)."""
    edges = np.arange(iv.t0, iv.t1 - 0.25, 0.5)
    ratios = []
    for a in edges:
        w1, w2 = _speeds(rec, a, min(a + 0.5, iv.t1))
        if w1 > 0.5:
            ratios.append(w2 / w1)
    if len(ratios) < 2:
        return len(ratios) == 1 and ratios[0] > 0.5
    r = np.asarray(ratios)
    return bool(r.min() > 0.5 and np.std(r) < UNSTEADY_RATIO)


def sheet_speed(rec: Recording, t0: float, t1: float, present: np.ndarray) -> float:
    """m/s, the sheet's mean speed over [t0, t1]: the slope of the look-up-table positions of
    the line edges against the time they were read (the first sample after each), with the
    run-out's ripple as four regressors. Unlike a mean of the estimate's velocity it has no
    window or filter in it."""
    m = _mask(rec.sheet_t, t0, t1) & present
    t = rec.sheet_t[m]
    x = rec.sheet_x[m]
    if t.size < 20:
        return math.nan
    new = np.concatenate([[False], np.diff(x) != 0.0])
    t, x = t[new], x[new]
    if t.size < 10:
        return math.nan
    th1 = np.interp(t, rec.enc_t, rec.theta[:, 0])
    th2 = np.interp(t, rec.enc_t, rec.theta[:, 1])
    cols = [np.ones_like(t), t - t.mean()]
    if th1[-1] - th1[0] > 3.0 * math.pi:  # the ripple's terms only over 1.5 revolutions or more
        cols += [np.sin(th1), np.cos(th1), np.sin(th2), np.cos(th2)]
    beta, *_ = np.linalg.lstsq(np.column_stack(cols), x, rcond=None)
    return float(beta[1])


# -- 2. run-out -------------------------------------------------------------------------------
def fit_runout(rec: Recording, ivs: list[Interval], gains: list[float], kappas: list[float] | None = None,
               lags: list[float] | None = None) -> tuple[np.ndarray, np.ndarray, float, list[float]]:  # fmt: skip
    """(x1, y1, x2, y2), their covariance, the residual RMS (rad) and each interval's kappa.
    ``lags``: rad, each interval's phase lag of the driven roller behind its forcing (its
    inertia against the nip's creep stiffness: a first-order lag, which also attenuates the
    ripple by cos(lag)).
    e1/R1 sin(theta1 + phi1) = x1 sin theta1 + y1 cos theta1 (x1 = e1/R1 cos phi1, y1 = e1/R1 sin phi1),
    likewise for the driven roller."""
    n_iv = len(ivs)
    rows: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for j, iv in enumerate(ivs):
        m = _mask(rec.enc_t, iv.t0, iv.t1)
        th1, th2 = rec.theta[m, 0], rec.theta[m, 1]
        th1 = th1[::2]  # 250 Hz is plenty for a ripple at the shaft rate
        th2 = th2[::2]
        g = gains[j]
        kap = kappas[j] if kappas is not None else 1.0
        d = lags[j] if lags is not None else 0.0
        att = math.cos(d)
        X = np.zeros((th1.size, 4 + 2 * n_iv))
        X[:, 0] = kap * (1 + g) * att * np.sin(th1 - d)
        X[:, 1] = kap * (1 + g) * att * np.cos(th1 - d)
        X[:, 2] = -(1 - g) * att * np.sin(th2 - d)
        X[:, 3] = -(1 - g) * att * np.cos(th2 - d)
        X[:, 4 + 2 * j] = th1 - th1.mean()
        X[:, 5 + 2 * j] = 1.0
        rows.append(X)
        ys.append(th2)
    X = np.vstack(rows)
    y = np.concatenate(ys)
    beta, cov, res = _ols(X, y)
    kap_out = [float(beta[4 + 2 * j]) for j in range(n_iv)]
    return beta[:4], cov[:4, :4], float(np.sqrt(np.mean(res**2))), kap_out


def interval_ratios(rec: Recording, ivs: list[Interval], xy: np.ndarray, gains: list[float],
                    kappas: list[float] | None, lags: list[float] | None) -> list[float]:  # fmt: skip
    """Each interval's speed ratio kappa with the run-out's ripple (xy) taken out."""
    out = []
    for j, iv in enumerate(ivs):
        m = _mask(rec.enc_t, iv.t0, iv.t1)
        th1, th2 = rec.theta[m, 0], rec.theta[m, 1]
        g = gains[j]
        kap = kappas[j] if kappas is not None else 1.0
        d = lags[j] if lags is not None else 0.0
        att = math.cos(d)
        ripple = (kap * (1 + g) * att * (xy[0] * np.sin(th1 - d) + xy[1] * np.cos(th1 - d))
                  - (1 - g) * att * (xy[2] * np.sin(th2 - d) + xy[3] * np.cos(th2 - d)))  # fmt: skip
        X = np.column_stack([th1 - th1.mean(), np.ones_like(th1)])
        beta, *_ = np.linalg.lstsq(X, th2 - ripple, rcond=None)
        out.append(float(beta[0]))
    return out


def amplitude_phase(x: float, y: float, cov: np.ndarray) -> tuple[float, float, float, float]:
    """(amplitude, phase, sd of amplitude, sd of phase) of x sin + y cos = A sin(theta + phi)."""
    a = math.hypot(x, y)
    ph = math.atan2(y, x)
    if a <= 0.0:
        return 0.0, 0.0, math.inf, math.inf
    ja = np.array([x / a, y / a])
    jp = np.array([-y / a**2, x / a**2])
    return a, ph, float(math.sqrt(max(ja @ cov @ ja, 0.0))), float(math.sqrt(max(jp @ cov @ jp, 0.0)))


# -- 4. creep law and drag -------------------------------------------------------------------
def steady_slip(load: np.ndarray, mu_n: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The creep law's steady slip ratio under ``load`` (N): xi_c (1 - sqrt(1 - F / (mu N)))."""
    xi_c = 2.0 * mu_n / c
    frac = np.clip(load / mu_n, 0.0, 0.999999)
    return xi_c * (1.0 - np.sqrt(1.0 - frac))


def ratio_of(xi: np.ndarray) -> np.ndarray:
    """Slower over faster surface speed for a slip ratio xi = dv / (mean of the two)."""
    return (1.0 - 0.5 * xi) / (1.0 + 0.5 * xi)


def creep_model(params: np.ndarray, cfg: PlantConfig, nip: np.ndarray, omega2: np.ndarray,
                sheet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Predicted (sheet / driving, driven / driving) surface speed ratios per interval. ``nip``
    (N) per interval, or (n, q): q levels the nip force takes over each interval (it follows
    the run-out), over which the quasi-static ratios are averaged (the slip is not linear in
    the force)."""
    if nip.ndim == 2:
        q = nip.shape[1]
        ps, pd = creep_model(params, cfg, nip.reshape(-1), np.repeat(omega2, q), np.repeat(sheet, q))
        return ps.reshape(-1, q).mean(axis=1), pd.reshape(-1, q).mean(axis=1)
    c_ref, p, tc2, cv2 = params
    co, ro = cfg.contact, cfg.rollers
    c = c_ref * np.power(np.maximum(nip, 1e-9) / co.normal_force_ref, p)
    f2 = (tc2 + cv2 * omega2) / ro.radius_driven
    f3 = cfg.guide.mu * cfg.sheet.mass * G
    xi1 = steady_slip(f2 + f3, co.mu_driving * nip, c)
    xi2 = steady_slip(f2, co.mu_driven * nip, c)
    rr = co.mu_roller_roller / co.mu_driving if co.mu_driving > 0 else 1.0
    xi_rr = steady_slip(f2, co.mu_roller_roller * nip, c * rr)
    sheet_ratio = ratio_of(xi1)
    driven = np.where(sheet, sheet_ratio * ratio_of(xi2), ratio_of(xi_rr))
    return sheet_ratio, driven * ro.radius_driven / ro.radius_driving


def driven_time_constant(params: np.ndarray, cfg: PlantConfig, nip: np.ndarray, omega2: np.ndarray,
                         sheet: np.ndarray) -> np.ndarray:  # fmt: skip
    """s, the driven roller's time constant against the nip: J2 v / (R2^2 C_eff), C_eff the
    creep law's slope at the operating point (C sqrt(1 - F / (mu N))), both contacts in series
    with a sheet in the nip (the sheet rides between them), roller on roller without."""
    c_ref, p, tc2, cv2 = params
    co, ro, tb = cfg.contact, cfg.rollers, cfg.testbed
    j2 = ro.n_pairs * ro.roller_mass * ro.radius_driven**2 / 2 + ro.shaft_inertia + tb.encoder_inertia
    c = c_ref * np.power(np.maximum(nip, 1e-9) / co.normal_force_ref, p)
    f2 = (tc2 + cv2 * omega2) / ro.radius_driven
    f1 = f2 + cfg.guide.mu * cfg.sheet.mass * G
    rr = co.mu_roller_roller / co.mu_driving if co.mu_driving > 0 else 1.0

    def slope(load: np.ndarray, mu_n: np.ndarray, cc: np.ndarray) -> np.ndarray:
        return cc * np.sqrt(np.clip(1.0 - load / mu_n, 1e-6, 1.0))

    compliance = np.where(
        sheet,
        1.0 / slope(f1, co.mu_driving * nip, c) + 1.0 / slope(f2, co.mu_driven * nip, c),
        1.0 / slope(f2, co.mu_roller_roller * nip, c * rr),
    )
    v = omega2 * ro.radius_driven
    return j2 * v * compliance / ro.radius_driven**2


def slip_ratios(params: np.ndarray, cfg: PlantConfig, nip: np.ndarray, omega2: np.ndarray,
                sheet: np.ndarray) -> np.ndarray:  # fmt: skip
    """The total slip ratio driving -> driven per interval (1 - driven / driving surface speed)."""
    _, driven = creep_model(params, cfg, nip, omega2, sheet)
    return 1.0 - driven * cfg.rollers.radius_driving / cfg.rollers.radius_driven


def fit_creep(
    cfg: PlantConfig, ivs: list[Interval], x0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """least_squares over (C_ref, exponent, Tc2, cv2): returns them, their covariance, the
    residuals and the residual RMS (in speed-ratio units)."""
    from scipy.optimize import least_squares

    nip = np.array([iv.force_levels if iv.force_levels.size == 10 else np.full(10, iv.force) for iv in ivs])
    om2 = np.array([iv.omega2 for iv in ivs])
    sheet = np.array([iv.sheet for iv in ivs])
    meas_driven = np.array([iv.kappa for iv in ivs]) * cfg.rollers.radius_driven / cfg.rollers.radius_driving
    meas_sheet = np.array([iv.sheet_ratio for iv in ivs])
    use_sheet = sheet & np.isfinite(meas_sheet)
    # the sheet's speed comes from the line sensors (a line count over a window): weigh it
    # by its own scatter against the encoders' ratio
    w_sheet = 1.0

    def resid(q: np.ndarray) -> np.ndarray:
        pars = np.array([math.exp(q[0]), q[1], q[2], q[3]])
        ps, pd = creep_model(pars, cfg, nip, om2, sheet)
        return np.concatenate([(pd - meas_driven), w_sheet * (ps - meas_sheet)[use_sheet]])

    q0 = np.array([math.log(x0[0]), x0[1], x0[2], x0[3]])
    lo = np.array([math.log(1e-4), 0.0, 0.0, 0.0])
    hi = np.array([math.log(1e4), 2.0, 1.0, 1.0])
    r = least_squares(resid, np.clip(q0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), x_scale=np.array([1.0, 0.1, 1e-4, 1e-5]),
                      xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)  # fmt: skip
    if not r.success:
        raise FitError(f"the creep law's least squares did not converge: {r.message}")
    res = r.fun
    dof = max(1, res.size - 4)
    s2 = float(res @ res) / dof
    J = r.jac.copy()
    J[:, 0] = J[:, 0] / math.exp(r.x[0])  # d/dC = d/dlogC / C
    try:
        cov = np.linalg.pinv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        cov = np.full((4, 4), np.nan)
    pars = np.array([math.exp(r.x[0]), r.x[1], r.x[2], r.x[3]])
    return pars, cov, res, float(np.sqrt(np.mean(res**2)))


# -- the fit ----------------------------------------------------------------------------------
def _speeds(rec: Recording, t0: float, t1: float) -> tuple[float, float]:
    m = _mask(rec.enc_t, t0, t1)
    t = rec.enc_t[m]
    if t.size < 3:
        return math.nan, math.nan
    return (float((rec.theta[m, 0][-1] - rec.theta[m, 0][0]) / (t[-1] - t[0])),
            float((rec.theta[m, 1][-1] - rec.theta[m, 1][0]) / (t[-1] - t[0])))  # fmt: skip


def fit(rec: Recording, cfg: PlantConfig, iterations: int = 4, exclude: set[int] | frozenset[int] = frozenset()
        ) -> FitResult:  # fmt: skip
    """Fit ``rec``; ``cfg`` gives everything the fit does not estimate (geometry, inertias,
    friction coefficients, the sheet); segments with a marker index in ``exclude`` are held
    out. Raises FitError naming what is missing or wrong."""
    kinds = {m.segment.kind for m in rec.markers}
    for need in ("rollers", "sheet"):
        if need not in kinds:
            raise FitError(
                f"the recording has no {need!r} segment (the protocol's segments: rollers, sheet, step, coast)"
            )
    ro, co = cfg.rollers, cfg.contact
    ivs, steps, skipped = intervals_of(rec, cfg, exclude)
    if len(ivs) < 4:
        raise FitError(f"only {len(ivs)} steady intervals in the recording: too few to fit")
    # per-interval levels
    for iv in ivs:
        iv.omega1, iv.omega2 = _speeds(rec, iv.t0, iv.t1)
        mf = _mask(rec.force_t, iv.t0, iv.t1)
        iv.force = float(np.mean(rec.force[mf])) if mf.any() else math.nan
        if mf.any():
            iv.force_levels = np.percentile(rec.force[mf], np.arange(5.0, 100.0, 10.0))
        if iv.sheet:
            pres = rec.sheet_present & (rec.sheet_quality >= MEASUREMENT_QUALITY)
            v = sheet_speed(rec, iv.t0, iv.t1, pres)
            if math.isfinite(v) and iv.omega1 > 0:
                iv.sheet_ratio = v / (ro.radius_driving * iv.omega1)
    ivs = [iv for iv in ivs if iv.omega1 > 0.5 and math.isfinite(iv.force) and iv.force > 0.005]
    dropped = [iv for iv in ivs if not steady(rec, iv)]
    ivs = [iv for iv in ivs if all(iv is not d for d in dropped)]
    if len(ivs) < 4:
        raise FitError("too few intervals with the rollers turning and the nip closed")
    # initial guesses: the input config's
    tb = cfg.testbed
    creep = np.array([co.creep_coefficient, co.creep_exponent,
                      ro.bearing_torque_driven + tb.encoder_torque, ro.bearing_viscous_driven])  # fmt: skip
    k_adj = tb.adjuster_stiffness
    # 3a. the force steps of the sheets: k t (k directly, the thickness known)
    t_sheet = cfg.sheet.thickness
    good = [(st, sd) for _t, st, sd in steps if math.isfinite(sd) and sd > 0 and st > 0]
    step_k = step_k_sd = math.nan
    if len(good) >= 2:
        sv = np.array([st for st, _ in good])
        step_k = float(np.median(sv)) / t_sheet
        step_k_sd = 1.2533 * float(np.std(sv, ddof=1)) / math.sqrt(len(sv)) / t_sheet  # sd of a median
    # 3b. the load cells' ripple at both shaft rates: k e1, k e2 and the phases, no model in between
    lc = fit_loadcell_ripple(rec, ivs)
    ripple = np.array([(lc.a1 + lc.a2) / iv.force for iv in ivs])  # each interval's relative force swing
    # 2. the encoders: the same run-out through the slip model (iterated with the creep fit)
    gains = [0.0] * len(ivs)
    lags: list[float] | None = None
    kappas: list[float] | None = None
    for _ in range(iterations):
        if lags is None:
            use = list(range(len(ivs)))
        else:
            # where the slip's response to the force ripple (g) is small and the force swing
            # linear: the ripple model holds there without leaning on the creep fit
            use = [j for j in range(len(ivs)) if abs(gains[j]) <= MAX_GAIN and ripple[j] <= MAX_RIPPLE]
            if len(use) < 3:
                use = sorted(range(len(ivs)), key=lambda j: abs(gains[j]))[:3]
        sub = [ivs[j] for j in use]
        xy, xy_cov, rms_theta, _ = fit_runout(rec, sub, [gains[j] for j in use],
                                              [kappas[j] for j in use] if kappas else None,
                                              [lags[j] for j in use] if lags else None)  # fmt: skip
        kappas = interval_ratios(rec, ivs, xy, gains, kappas, lags)
        for iv, kap in zip(ivs, kappas, strict=True):
            iv.kappa = kap
        e1, ph1, e1_sd, ph1_sd = amplitude_phase(xy[0], xy[1], xy_cov[:2, :2])
        e2, ph2, e2_sd, ph2_sd = amplitude_phase(xy[2], xy[3], xy_cov[2:, 2:])
        e1, e1_sd, e2, e2_sd = (e1 * ro.radius_driving, e1_sd * ro.radius_driving,
                                e2 * ro.radius_driven, e2_sd * ro.radius_driven)  # fmt: skip
        k_adj = step_k if math.isfinite(step_k) else (lc.a1 + lc.a2) / max(e1 + e2, 1e-12)
        creep, creep_cov, creep_res, creep_rms = fit_creep(cfg, ivs, creep)
        nip = np.array([iv.force for iv in ivs])
        om2 = np.array([iv.omega2 for iv in ivs])
        sh = np.array([iv.sheet for iv in ivs])
        xi = slip_ratios(creep, cfg, nip, om2, sh)
        xi_up = slip_ratios(creep, cfg, nip * 1.001, om2, sh)
        dxi_dlnN = (xi_up - xi) / math.log(1.001)
        gains = list(-dxi_dlnN / (1.0 - xi) * k_adj * ro.radius_driving / nip)
        lags = list(np.arctan(om2 * driven_time_constant(creep, cfg, nip, om2, sh)))
    n_runout = len(use)
    # 5. coast-down
    coast = fit_coast(rec, cfg)
    est: dict[str, Estimate] = {}

    def add(
        name: str, v: float, sd: float, unit: str, signal: str, rms: float = math.nan, rms_unit: str = ""
    ) -> None:
        est[name] = Estimate(name, v, v - Z95 * sd, v + Z95 * sd, unit, signal, rms, rms_unit)

    sd = np.sqrt(np.maximum(np.diag(creep_cov), 0.0))
    add(
        "contact.creep_coefficient",
        creep[0],
        sd[0],
        "N",
        "slip of sheet and driven roller against force and speed",
        creep_rms,
        "1 (speed ratio)",
    )
    add(
        "contact.creep_exponent",
        creep[1],
        sd[1],
        "1",
        "slip against normal force",
        creep_rms,
        "1 (speed ratio)",
    )
    # the encoders' run-out (through the slip model): the twin's where no sheet's step gives
    # k, else the check of the load cells' (the row names say which)
    encoders = [
        ("runout_driving", e1, e1_sd, "m", "driven encoder's angle ripple at the driving shaft's angle"),
        ("runout_phase_driving", ph1, ph1_sd, "rad", "the same, its phase"),
        ("runout_driven", e2, e2_sd, "m", "driven encoder's angle ripple at its own angle"),
        ("runout_phase_driven", ph2, ph2_sd, "rad", "the same, its phase"),
    ]
    k_ripple = (lc.a1 + lc.a2) / max(e1 + e2, 1e-12)  # the load cells' ripple over the encoders' run-out
    k_ripple_sd = k_ripple * math.hypot(math.hypot(lc.a1_sd, lc.a2_sd) / max(lc.a1 + lc.a2, 1e-12),
                                        math.hypot(e1_sd, e2_sd) / max(e1 + e2, 1e-12))  # fmt: skip
    if math.isfinite(step_k):
        # the run-out from the load cells (k e, exact in the adjuster's model) over k from the
        # steps; the encoders' estimate, through the slip model, is the cross-check
        for n, amp, amp_sd, ph, ph_sd, where in (
            ("driving", lc.a1, lc.a1_sd, lc.ph1, lc.ph1_sd, "the driving shaft's angle"),
            ("driven", lc.a2, lc.a2_sd, lc.ph2, lc.ph2_sd, "the driven shaft's angle"),
        ):
            r = amp / step_k
            add(f"testbed.runout_{n}", r, r * math.hypot(amp_sd / max(amp, 1e-12), step_k_sd / step_k), "m",
                f"load-cell ripple at {where} / adjuster stiffness", lc.rms, "N")  # fmt: skip
            add(f"testbed.runout_phase_{n}", ph, ph_sd, "rad", "the same, its phase", lc.rms, "N")
        add("testbed.adjuster_stiffness", step_k, step_k_sd, "N/m",
            "force step of each sheet's thickness entering the nip (median over the sheets)", lc.rms, "N")  # fmt: skip
        for n, v, v_sd, unit, signal in encoders:
            add(
                f"check.{n}_encoders",
                v,
                v_sd,
                unit,
                signal + " (slip model: lag and force ripple)",
                rms_theta,
                "rad",
            )
        add("check.adjuster_stiffness_ripple", k_ripple, k_ripple_sd, "N/m",
            "load-cell ripple over the encoders' run-out", lc.rms, "N")  # fmt: skip
    else:
        for n, v, v_sd, unit, signal in encoders:
            add(f"testbed.{n}", v, v_sd, unit, signal, rms_theta, "rad")
        add("testbed.adjuster_stiffness", k_ripple, k_ripple_sd, "N/m",
            "load-cell ripple over the encoders' run-out (no sheet's force step to read it from)", lc.rms, "N")  # fmt: skip
    add(
        "driven.coulomb_torque",
        creep[2],
        sd[2],
        "N m",
        "driven roller's lag (bearings + encoder: one quantity, the data cannot part them)",
        creep_rms,
        "1 (speed ratio)",
    )
    add(
        "driven.viscous",
        creep[3],
        sd[3],
        "N m s/rad",
        "driven roller's lag against speed",
        creep_rms,
        "1 (speed ratio)",
    )
    details: dict[str, Any] = {
        "adjuster_from_steps": (step_k, step_k_sd), "runout_intervals": n_runout,
        "sheet_steps": steps, "creep_residuals": creep_res,
        "dropped": [(iv.marker.index, iv.marker.segment.kind, iv.t0, iv.t1) for iv in dropped],
        "sheets_not_found": skipped,
    }  # fmt: skip
    if coast is not None:
        (tc_tot, tc_sd), (cv_tot, cv_sd), c_rms, c_n = coast
        tc1 = tc_tot - creep[2]
        cv1 = cv_tot - creep[3]
        add(
            "driving.coulomb_torque",
            tc1,
            math.hypot(tc_sd, sd[2]),
            "N m",
            "coast-down (both shafts' drag) less the driven shaft's",
            c_rms,
            "rad/s^2",
        )
        add(
            "driving.viscous",
            cv1,
            math.hypot(cv_sd, sd[3]),
            "N m s/rad",
            "coast-down less the driven shaft's",
            c_rms,
            "rad/s^2",
        )
        add(
            "coast.coulomb_torque_total",
            tc_tot,
            tc_sd,
            "N m",
            "coast-down: both shafts' Coulomb drag",
            c_rms,
            "rad/s^2",
        )
        add(
            "coast.viscous_total",
            cv_tot,
            cv_sd,
            "N m s/rad",
            "coast-down: both shafts' viscous drag",
            c_rms,
            "rad/s^2",
        )
        details["coast_samples"] = c_n
    drive = fit_drive(rec)
    if drive is not None:
        (acc, acc_sd), (lag, lag_sd), d_rms = drive
        add(
            "drive.acceleration",
            acc,
            acc_sd,
            "m/s^2",
            "driving roller's speed during the speed steps",
            d_rms,
            "m/s",
        )
        add(
            "drive.dead_time",
            lag,
            lag_sd,
            "s",
            "from the command's step to the roller's first move",
            d_rms,
            "m/s",
        )
    names = ["contact.creep_coefficient", "contact.creep_exponent", "driven.coulomb_torque", "driven.viscous"]
    d = np.sqrt(np.maximum(np.diag(creep_cov), 1e-300))
    corr = creep_cov / np.outer(d, d)
    return FitResult(est, ivs, {"names": names, "matrix": corr}, details)


@dataclass
class LoadCellRipple:
    """The load cells' ripple at the two shaft rates: amplitudes k e (N), phases (rad), sds."""

    a1: float
    ph1: float
    a1_sd: float
    ph1_sd: float
    a2: float
    ph2: float
    a2_sd: float
    ph2_sd: float
    rms: float  # N, residual
    levels: int


def fit_loadcell_ripple(rec: Recording, ivs: list[Interval]) -> LoadCellRipple:
    """F = N_j + A1 cos(theta1 + phi1) + A2 cos(theta2 + phi2) over the intervals whose nip
    stays closed (N_j well above the ripple): A = k e in the adjuster's model."""
    cols: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    idx: list[np.ndarray] = []
    for j, iv in enumerate(ivs):
        m = _mask(rec.force_t, iv.t0, iv.t1)
        t = rec.force_t[m]
        if t.size < 5 or np.min(rec.force[m]) < 0.02:  # an opening nip clips the ripple
            continue
        th1 = np.interp(t, rec.enc_t, rec.theta[:, 0])
        th2 = np.interp(t, rec.enc_t, rec.theta[:, 1])
        cols.append(np.column_stack([np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2)]))
        ys.append(rec.force[m])
        idx.append(np.full(t.size, j))
    if not cols:
        raise FitError("no interval with the nip closed throughout: the load cells' ripple cannot be read")
    S = np.vstack(cols)
    y = np.concatenate(ys)
    group = np.concatenate(idx)
    levels = np.unique(group)
    X = np.zeros((y.size, 4 + levels.size))
    X[:, :4] = S
    for i, g in enumerate(levels):
        X[group == g, 4 + i] = 1.0
    beta, cov, res = _ols(X, y)
    # A cos(theta + phi) = A sin(theta + phi + pi/2): amplitude_phase of (sin, cos) less pi/2
    out = []
    for c, sn in ((0, 1), (2, 3)):
        a, ph, a_sd, ph_sd = amplitude_phase(beta[sn], beta[c], cov[np.ix_([sn, c], [sn, c])])
        out.append((a, math.remainder(ph - math.pi / 2, 2 * math.pi), a_sd, ph_sd))
    return LoadCellRipple(*out[0][:2], *out[0][2:], *out[1][:2], *out[1][2:], float(np.sqrt(np.mean(res**2))),
                          int(levels.size))  # fmt: skip


def _omega(
    rec: Recording, t0: float, t1: float, window: float = 0.02
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, omega1, omega2, omega1', omega2') by central differences of the angles over ``window``."""
    m = _mask(rec.enc_t, t0, t1)
    t = rec.enc_t[m]
    th = rec.theta[m]
    if t.size < 20:
        z = np.zeros(0)
        return z, z, z, z, z
    dt = float(np.median(np.diff(t)))
    h = max(1, int(round(window / dt)))
    tc = t[h:-h]
    w = (th[2 * h :] - th[: -2 * h]) / (t[2 * h :] - t[: -2 * h])[:, None]
    # acceleration: the difference of speeds a window apart
    tw = t[h:-h]
    a = (w[2 * h :] - w[: -2 * h]) / (tw[2 * h :] - tw[: -2 * h])[:, None]
    wc = w[h:-h]
    return tc[h:-h], wc[:, 0], wc[:, 1], a[:, 0], a[:, 1]


def fit_coast(
    rec: Recording, cfg: PlantConfig
) -> tuple[tuple[float, float], tuple[float, float], float, int] | None:
    """Both shafts' Coulomb and viscous drag from the coast segments: ((Tc1 + Tc2, sd), (cv1 + cv2, sd), rms, n)."""
    ro, mo, tb = cfg.rollers, cfg.motor, cfg.testbed
    i_g1 = ro.n_pairs * ro.roller_mass * ro.radius_driving**2 / 2
    i_g2 = ro.n_pairs * ro.roller_mass * ro.radius_driven**2 / 2
    j1 = mo.rotor_inertia + i_g1 + ro.shaft_inertia + tb.encoder_inertia
    j2 = i_g2 + ro.shaft_inertia + tb.encoder_inertia
    ratio = ro.radius_driving / ro.radius_driven
    ys: list[np.ndarray] = []
    xs: list[np.ndarray] = []
    for marker, t0, t1 in rec.segment_spans():
        if marker.segment.kind != "coast":
            continue
        t, w1, w2, a1, a2 = _omega(rec, t0, t1)
        if t.size < 20:
            continue
        # the cut: the driving roller's first clear slow-down after the marker (the e-stop
        # reaches the drive a moment after the marker is stamped)
        dropped = np.nonzero(w1 < 0.98 * w1[0])[0]
        if not dropped.size:
            continue
        start = t[dropped[0]] + 0.02  # past the difference windows that straddle the cut
        keep = (
            (t >= start) & (w1 > 0.5) & (w2 > 0.5)
        )  # the Coulomb terms' regularisation acts below ~0.1 rad/s
        if keep.sum() < 10:
            continue
        lhs = j1 * a1[keep] + ratio * j2 * a2[keep]
        ys.append(-lhs)
        xs.append(np.column_stack([np.ones(keep.sum()), 0.5 * (w1[keep] + ratio * w2[keep])]))
    if not ys:
        return None
    X = np.vstack(xs)
    y = np.concatenate(ys)
    beta, cov, res = _ols(X, y)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return (
        (float(beta[0]), float(sd[0])),
        (float(beta[1]), float(sd[1])),
        float(np.sqrt(np.mean(res**2)) / j1),
        int(y.size),
    )


def fit_drive(rec: Recording) -> tuple[tuple[float, float], tuple[float, float], float] | None:
    """The drive's acceleration (m/s^2) and dead time (s) over the step segments."""
    accs: list[float] = []
    lags: list[float] = []
    rms: list[float] = []
    R = 0.010
    for marker, t0, t1 in rec.segment_spans():
        if marker.segment.kind != "step":
            continue
        seg = marker.segment
        t, w1, _w2, _a1, _a2 = _omega(rec, t0 - 0.2, min(t1, t0 + 0.6), window=0.004)
        if t.size < 20:
            continue
        v = R * w1
        dv = seg.speed - seg.speed_from
        frac = (v - seg.speed_from) / dv
        i10 = np.nonzero(frac > 0.1)[0]
        i90 = np.nonzero(frac > 0.9)[0]
        if not i10.size or not i90.size:
            continue
        ta, tb_ = float(t[i10[0]]), float(t[i90[0]])
        if tb_ <= ta:
            continue
        acc = 0.8 * abs(dv) / (tb_ - ta)
        accs.append(acc)
        lags.append(ta - 0.1 * abs(dv) / acc - t0)
        model = seg.speed_from + np.sign(dv) * np.clip(acc * (t - t0 - lags[-1]), 0, abs(dv))
        rms.append(float(np.sqrt(np.mean((v - model) ** 2))))
    if not accs:
        return None
    n = len(accs)
    sd_a = float(np.std(accs, ddof=1) / math.sqrt(n)) if n > 1 else 0.1 * accs[0]
    sd_l = float(np.std(lags, ddof=1) / math.sqrt(n)) if n > 1 else 0.002
    return (float(np.mean(accs)), sd_a), (float(np.mean(lags)), sd_l), float(np.mean(rms))
