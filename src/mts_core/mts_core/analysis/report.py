"""Summary, metrics and the report figure of one run (as the paper's Figs. 9-13)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mts_core.analysis.metrics import (
    WINDOW_EPS,
    ErrorMechanisms,
    RippleMetrics,
    StepMetrics,
    error_mechanisms,
    ripple_metrics,
    running_integral,
    steady_slice,
    steady_start,
    step_metrics,
)
from mts_core.analysis.series import Run, Series
from mts_core.estimation.estimator import MEASUREMENT_QUALITY

MIN_QUALITY = MEASUREMENT_QUALITY  # below: no measurement (the estimator's threshold)


def measured_window(run: Run) -> NDArray[np.bool_]:
    """Mask of sheet/state samples taken while the sheet was being read (present, quality at
    least MIN_QUALITY: the first edges of a sheet give a rough speed only, and an estimate
    extrapolated past overdue edges, as after the last line, is a prediction)."""
    s = run["sheet"]
    if len(s) == 0:
        return np.zeros(0, dtype=bool)
    mask = (s["sheet_present"] > 0.5) & (s["quality"] >= MIN_QUALITY) & np.isfinite(s["velocity"])
    idx = np.nonzero(mask)[0]
    if idx.size == 0:
        return mask
    out = np.zeros_like(mask)
    out[idx[0] : idx[-1] + 1] = mask[idx[0] : idx[-1] + 1]
    return out


def _in_nip(truth: Series) -> NDArray[np.bool_]:
    """Mask of the sim/truth samples taken with the sheet in the nip (``sheet_in_nip`` is
    recorded as 0 or 1)."""
    return truth["sheet_in_nip"] > 0.5


def run_target(run: Run, default: float | None = None) -> float:
    if run.has("controller"):
        # the target in force at the end (a scenario may step it): what the steady window is
        # judged against; the ripple metrics follow the target sample by sample
        return float(run["controller"]["target_speed"][-1])
    if default is not None:
        return default
    raise ValueError("the bag has no controller/state: give the target speed")


def normal_force(run: Run, t0: float = -math.inf, t1: float = math.inf) -> float:
    """Median measured nip force (N) over samples stamped in [t0, t1]: a window the run
    fixes, not how many samples the recorder caught while the graph stopped (the median of
    an even count averages two adjacent ADC levels)."""
    if not run.has("force"):
        return math.nan
    f = run["force"]
    sel = (f.t >= t0) & (f.t <= t1)
    return float(np.median(f["normal_force"][sel])) if sel.any() else math.nan


def sheet_metrics(run: Run, target: float, steady_fraction: float = 0.4) -> StepMetrics:
    s = run["sheet"]
    m = measured_window(run)
    return step_metrics(s.t[m], s["velocity"][m], target, steady_fraction=steady_fraction)


def steady_mean(
    series_t: NDArray[np.float64],
    values: NDArray[np.float64],
    t0: float,
    t1: float,
    steady_fraction: float = 0.4,
) -> float:
    sel = (series_t >= t0) & (series_t <= t1) & np.isfinite(values)
    t, v = series_t[sel], values[sel]
    if t.size == 0:
        return math.nan
    return float(np.mean(v[steady_slice(t, steady_fraction)]))


def steady_truth(run: Run) -> tuple[float, float]:
    """The plant's true steady slip (m/s, %) over the run's measured window (NaN, NaN when
    the run holds no sim/truth or no measured sheet/state)."""
    if not run.has("truth") or not run.has("sheet"):
        return math.nan, math.nan
    m = measured_window(run)
    if not m.any():
        return math.nan, math.nan
    t0, t1 = float(run["sheet"].t[m][0]), float(run["sheet"].t[m][-1])
    tr = run["truth"]
    return (steady_mean(tr.t, tr["slip"], t0, t1), steady_mean(tr.t, tr["slip_percent"], t0, t1))


# s after the first line is read (the sheet reported present) that the whole-sheet figures
# (true_whole_*) start: the "whole sheet", the start of the sheet included
WHOLE_SHEET_DELAY = 0.5


def ripple_windows(run: Run, steady_fraction: float = 0.4) -> dict[str, tuple[float, float]]:
    """The windows the ripple metrics are taken over (s, sample stamps): ``steady``, the last
    ``steady_fraction`` of the interval the line sensors measured the sheet (as the
    steady-state error); ``sheet``, from the same start until the sheet's trailing edge left
    the nip (its tail included: the last lines have passed the sensors, the rollers still
    drive it); ``whole``, from WHOLE_SHEET_DELAY after the first line was read (the sheet
    reported present) until its trailing edge left the nip: the start of the sheet included,
    where an estimator that must fill a window first is blind."""
    s = run["sheet"]
    mask = measured_window(run)
    if not mask.any():
        return {}
    t0, t1 = float(s.t[mask][0]), float(s.t[mask][-1])
    ts = steady_start(t0, t1, steady_fraction)
    out = {"steady": (ts, t1)}
    if run.has("truth"):
        tr = run["truth"]
        nip = _in_nip(tr) & (tr.t >= ts)
        if nip.any():
            out["sheet"] = (ts, float(tr.t[nip][-1]))
        whole = whole_window(s.t, s["sheet_present"] > 0.5, tr.t, _in_nip(tr))
        if whole is not None:
            out["whole"] = whole
    return out


def whole_window(
    t_sheet: NDArray[np.float64],
    present: NDArray[np.bool_],
    t_truth: NDArray[np.float64],
    in_nip: NDArray[np.bool_],
) -> tuple[float, float] | None:
    """(start, end), s, of the whole-sheet figures: WHOLE_SHEET_DELAY after the first sample
    with the sheet reported present, until the last truth sample with it in the nip from
    then on (the recorded run's and the core loop's, alike); None without either."""
    if not present.any():
        return None
    # (less WINDOW_EPS: a sample instant plus 0.5 s is a sample instant, which the core's float
    # instants and the graph's ns ones would put on different sides)
    tw = float(t_sheet[present][0]) + WHOLE_SHEET_DELAY - WINDOW_EPS
    nip = in_nip & (t_truth >= tw)
    if not nip.any():
        return None
    return tw, float(t_truth[nip][-1])


def truth_ripple(run: Run, target: float, window: tuple[float, float]) -> RippleMetrics:
    """Ripple of the TRUE sheet speed (sim/truth) over ``window``."""
    tr = run["truth"]
    sel = (tr.t >= window[0]) & (tr.t <= window[1]) & _in_nip(tr)
    r = target_at(run, tr.t[sel], target)
    return ripple_metrics(tr.t[sel], tr["sheet_velocity"][sel], tr["sheet_position"][sel], r)


def truth_mechanisms(
    run: Run, target: float, steady: tuple[float, float], whole: tuple[float, float]
) -> ErrorMechanisms:
    """What the TRUE sheet speed's error is made of over the steady and whole-sheet windows
    (mts_core.analysis.metrics.error_mechanisms; the core loop's metrics_of computes the same):
    the driving shaft's angle integrated from its encoder's surface speed (rollers/surface_speeds
    at the truth's stamps) over its nominal radius."""
    from mts_core.control.runout import ROLLER_RADIUS

    tr = run["truth"]
    t = tr.t
    nip = _in_nip(tr)
    rollers = run["rollers"]
    speed = np.interp(t, rollers.t, rollers["driving"])
    angle = running_integral(t, speed) / ROLLER_RADIUS
    in_steady = (t >= steady[0]) & (t <= steady[1]) & nip
    in_whole = (t >= whole[0]) & (t <= whole[1]) & nip
    return error_mechanisms(
        t, tr["sheet_velocity"], target_at(run, t, target), angle, in_steady, in_whole, tr["normal_force"]
    )


def target_at(run: Run, t: NDArray[np.float64], default: float) -> NDArray[np.float64]:
    """m/s, the controller's target at the stamps ``t`` (it may change during a run), from
    controller/state (the value in force at or before each stamp); ``default`` without it."""
    if not run.has("controller") or len(run["controller"]) == 0:
        return np.full(t.shape, default)
    cs = run["controller"]
    i = np.clip(np.searchsorted(cs.t, t, side="right") - 1, 0, len(cs) - 1)
    return np.asarray(cs["target_speed"][i], dtype=float)


def summarize(
    run: Run, bag: Path, target: float | None = None, steady_fraction: float = 0.4
) -> dict[str, Any]:
    """The run's summary.json content (SI units, percentages in %)."""
    r = run_target(run, target)
    met = sheet_metrics(run, r, steady_fraction)
    s = run["sheet"]
    mask = measured_window(run)
    t0, t1 = (float(s.t[mask][0]), float(s.t[mask][-1])) if mask.any() else (math.nan, math.nan)
    slip_pct = slip_mps = roller = math.nan
    if run.has("slip") and mask.any():
        sl = run["slip"]
        valid = sl["valid"] > 0.5
        slip_pct = steady_mean(sl.t[valid], sl["slip_percent"][valid], t0, t1, steady_fraction)
        slip_mps = steady_mean(sl.t[valid], sl["slip"][valid], t0, t1, steady_fraction)
    if run.has("rollers") and mask.any():
        roller = steady_mean(run["rollers"].t, run["rollers"]["driving"], t0, t1, steady_fraction)
    truth_speed = math.nan
    if run.has("truth") and mask.any():
        truth_speed = steady_mean(run["truth"].t, run["truth"]["sheet_velocity"], t0, t1, steady_fraction)
    ripple: dict[str, float] = {}
    windows = ripple_windows(run, steady_fraction)
    if "steady" in windows:
        sel = (s.t >= windows["steady"][0]) & (s.t <= windows["steady"][1]) & mask
        ripple.update(
            ripple_metrics(
                s.t[sel], s["velocity"][sel], s["position"][sel], target_at(run, s.t[sel], r)
            ).as_dict("measured_steady")
        )
    if run.has("truth"):
        for name in ("steady", "sheet", "whole"):
            if name in windows:
                ripple.update(truth_ripple(run, r, windows[name]).as_dict(f"true_{name}"))
        if "steady" in windows and "whole" in windows and run.has("rollers") and len(run["rollers"]):
            ripple.update(truth_mechanisms(run, r, windows["steady"], windows["whole"]).as_dict("true"))
    out: dict[str, Any] = {
        "controller": run.controller,
        "lockstep_stalls": run.lockstep_stalls,
        "line_table": run.line_table,
        "normal_force_n": normal_force(run, *((t0, t1) if mask.any() else ())),
        "target_speed_mps": r,
        "sheet_speed_mean_mps": met.sheet_speed_mean_mps,
        "steady_state_error_pct": met.steady_state_error_pct,
        "slip_pct": slip_pct,
        "slip_mps": slip_mps,
        "roller_speed_mean_mps": roller,
        "true_sheet_speed_mean_mps": truth_speed,
        "rise_time_s": met.rise_time_s,
        "overshoot_pct": met.overshoot_pct,
        "settling_time_s": met.settling_time_s,
        "iae_m": met.iae_m,
        **ripple,
        "measured_from_s": t0,
        "measured_to_s": t1,
        "steady_fraction": steady_fraction,
        "bag": str(bag),
    }
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


# plant-truth traces are drawn thinner and faded under the measured ones
_TRUTH_STYLE: dict[str, Any] = {"lw": 0.8, "alpha": 0.7}
# the report's panels, top to bottom: y label, legend position
_PANELS = (
    ("sheet speed (mm/s)", "lower right"),
    ("roller surface speed (mm/s)", "lower right"),
    ("slip (mm/s)", "upper right"),
    ("command (mm/s)", "center right"),
)


def _trace(
    ax: Any,
    series: Series,
    name: str,
    t_ref: float,
    label: str,
    sel: NDArray[np.bool_] | None = None,
    lw: float = 1.0,
    **style: Any,
) -> None:
    """Plot the speed ``series[name]`` (m/s) in mm/s against the time since ``t_ref`` (s),
    over the samples ``sel`` (all without)."""
    t, y = (series.t, series[name]) if sel is None else (series.t[sel], series[name][sel])
    ax.plot(t - t_ref, 1e3 * y, lw=lw, label=label, **style)


def plot_report(run: Run, path: Path, title: str, target: float | None = None) -> Path:
    """Sheet speed, roller speeds, slip and command against time (the paper's Fig. 13)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True, constrained_layout=True)
    s = run["sheet"]
    mask = measured_window(run)
    t_ref = float(s.t[mask][0]) if mask.any() else (float(s.t[0]) if len(s) else 0.0)
    r = run_target(run, target) if (run.has("controller") or target is not None) else None
    tr = run["truth"] if run.has("truth") else None
    speed_ax, roller_ax, slip_ax, command_ax = axes
    if mask.any():
        _trace(speed_ax, s, "velocity", t_ref, "sheet (line sensors)", mask)
    if tr is not None:
        _trace(speed_ax, tr, "sheet_velocity", t_ref, "sheet (plant truth)", _in_nip(tr), **_TRUTH_STYLE)
    if r is not None:
        speed_ax.axhline(1e3 * r, color="k", ls="--", lw=0.8, label=f"target {1e3 * r:.0f} mm/s")
        lo, hi = 1e3 * r * 0.93, 1e3 * r * 1.05
        if tr is not None:  # a run that oscillates beyond the usual band is shown whole
            v = 1e3 * tr["sheet_velocity"][_in_nip(tr) & (tr.t >= t_ref)]
            if v.size:
                lo, hi = min(lo, float(v.min()) - 1.0), max(hi, float(v.max()) + 1.0)
        speed_ax.set_ylim(lo, hi)
    if run.has("rollers"):
        for shaft, lw in (("driving", 1.0), ("driven", 0.8)):
            _trace(roller_ax, run["rollers"], shaft, t_ref, f"{shaft} roller", lw=lw)
    if run.has("slip"):
        sl = run["slip"]
        valid = sl["valid"] > 0.5
        if mask.any():  # only while the sheet speed is a measurement (not during acquisition)
            valid &= (sl.t >= s.t[mask][0]) & (sl.t <= s.t[mask][-1])
        _trace(slip_ax, sl, "slip", t_ref, "slip (measured)", valid)
    if tr is not None:
        _trace(slip_ax, tr, "slip", t_ref, "slip (plant truth)", _in_nip(tr), **_TRUTH_STYLE)
    if run.has("command"):
        _trace(command_ax, run["command"], "speed", t_ref, "speed command")
    if run.has("controller"):
        _trace(command_ax, run["controller"], "trim", t_ref, "trim", lw=0.8)
    command_ax.set_xlabel("time since the first line was read (s)")
    for a, (ylabel, legend_at) in zip(axes, _PANELS, strict=True):
        a.set_ylabel(ylabel)
        a.legend(loc=legend_at, fontsize=8)
        a.grid(True, alpha=0.3)
    if mask.any():
        speed_ax.set_xlim(min(-0.2, float(speed_ax.get_xlim()[0])), float(s.t[mask][-1] - t_ref) + 0.3)
    fig.suptitle(title)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
