"""Filter choice for the line-sensor velocity estimator: the figures in docs/estimator.md.

Runs the estimator core on exact synthetic edge streams (mts_core.simulation.edges) over
the plant's line pattern (seed 0, sigma 3 % of the pitch), 10 us timestamp jitter, and prints
side by side, for each filter setting:
  noise at 30/60/150 mm/s (velocity RMS error, % of speed, true table),
  ripple: RMS error while the speed carries a 1 %, 5 Hz ripple (%),
  ramp: RMS error over a gentle 60 -> 54 mm/s ramp in 100 ms (%),
  step: peak error and settling time (to 0.5 %) after a fast 60 -> 54 mm/s change in 10 ms,
  a-noise: acceleration RMS error at constant 60 mm/s (m/s^2),
  raw: the unfiltered baseline, one line period's distance over its time (dx/dt).

    python benchmarks/estimator_filters.py
"""

from __future__ import annotations

import math
import sys

import numpy as np
from mts_core.estimation import Estimator, EstimatorConfig, LineTable
from mts_core.lines import generate
from mts_core.simulation import edges as syn

JITTER = 10e-6


TRUTH = LineTable.from_pattern(generate(0))


def run(cfg: EstimatorConfig, mot: syn.Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    st = syn.edges(TRUTH, mot, jitter=JITTER, seed=1)  # the sheet's true lines, whatever table cfg has
    est = Estimator(cfg)
    ts, vs, acc = [], [], []
    for t, s, r in zip(st.t, st.sensor, st.rising, strict=True):
        e = est.on_edge(float(t), int(s), bool(r))
        if e is not None and e.sheet_present:
            ts.append(t)
            vs.append(e.velocity)
            acc.append(e.acceleration)
    return np.array(ts), np.array(vs), np.array(acc)


def rms_pct(
    ts: np.ndarray, vs: np.ndarray, mot: syn.Motion, t0: float, t1: float = math.inf, ref: float = 0.06
) -> float:
    m = (ts > t0) & (ts < t1)
    return float(100 * np.sqrt(np.mean(((vs[m] - mot.velocity(ts[m])) / ref) ** 2)))


def ripple_motion(v: float = 0.06, amp: float = 0.01, f: float = 5.0, dur: float = 4.0) -> syn.Motion:
    n = int(dur * 2000)
    dt = dur / n
    t = (np.arange(n) + 0.5) * dt
    acc = v * amp * 2 * math.pi * f * np.cos(2 * math.pi * f * t)
    return syn.Motion(-1e-3, v, tuple((dt, float(a)) for a in acc))


def figures(cfg: EstimatorConfig) -> dict[str, float]:
    out: dict[str, float] = {}
    for v in (0.03, 0.06, 0.15):
        mot = syn.constant_speed(v, 0.28 / v)
        ts, vs, acc = run(cfg, mot)
        out[f"noise{int(v * 1e3)}"] = rms_pct(ts, vs, mot, ts[0] + 20 * 0.6e-3 / v, ref=v)
        if v == 0.06:
            m = ts > ts[0] + 0.2
            out["a_noise"] = float(np.sqrt(np.mean(acc[m] ** 2)))
    mot = ripple_motion()
    ts, vs, _ = run(cfg, mot)
    out["ripple"] = rms_pct(ts, vs, mot, 0.4)
    mot = syn.Motion(-1e-3, 0.06, ((0.5, 0.0), (0.1, -0.06), (0.5, 0.0)))
    ts, vs, _ = run(cfg, mot)
    out["ramp"] = rms_pct(ts, vs, mot, 0.5, 0.7)
    mot = syn.Motion(-1e-3, 0.06, ((0.5, 0.0), (0.01, -0.6), (0.5, 0.0)))
    ts, vs, _ = run(cfg, mot)
    err = np.abs(vs - mot.velocity(ts)) / 0.06 * 100
    m = ts > 0.5
    out["step_peak"] = float(err[m].max())
    bad = ts[m & (err > 0.5)]
    out["settle_ms"] = float((bad.max() - 0.51) * 1e3) if bad.size else 0.0
    return out


def raw_figures(table: LineTable) -> dict[str, float]:
    """Unfiltered: velocity = (x_k - x_{k-2}) / (t_k - t_{k-2}) on sensor 0 (one line period)."""
    out: dict[str, float] = {}
    feats = np.empty(2 * table.n_lines)
    feats[0::2], feats[1::2] = table.leading, table.trailing
    for v in (0.03, 0.06, 0.15):
        mot = syn.constant_speed(v, 0.28 / v)
        st = syn.edges(table, mot, jitter=JITTER, seed=1, sensors=(0,))
        x = feats[2 * st.line + np.where(st.leading, 0, 1)]
        vel = (x[2:] - x[:-2]) / (st.t[2:] - st.t[:-2])
        out[f"noise{int(v * 1e3)}"] = float(100 * np.sqrt(np.mean(((vel - v) / v) ** 2)))
    return out


def main() -> int:
    pattern = generate(0)
    true = TRUTH
    rows: list[tuple[str, dict[str, float]]] = [("raw dx/dt (no filter)", raw_figures(true))]
    for q in (0.01, 0.03, 0.1, 1.0, 10.0):
        rows.append((f"kalman q={q:g}", figures(EstimatorConfig(table=true, jerk_psd=q))))
    for a in (0.2, 0.4, 0.6):
        rows.append(
            (f"alpha-beta-gamma a={a:g}", figures(EstimatorConfig(table=true, filter="alpha_beta", alpha=a)))
        )
    nominal = LineTable.from_pattern(pattern.nominal())
    rows.append(
        (
            "kalman q=0.1, NO table (uniform pitch)",
            figures(EstimatorConfig(table=nominal, jerk_psd=0.1, position_noise=15e-6, gate_min=60e-6)),
        )
    )
    run_edges = syn.edges(true, syn.constant_speed(0.06, 4.9), jitter=JITTER, seed=7)
    from mts_core.estimation.calibration import table_from_edges

    built = table_from_edges(
        zip(run_edges.t, run_edges.sensor, run_edges.rising, strict=True),
        float(true.leading[-1] - true.leading[0]),
        first=float(true.leading[0]),
    )
    for q in (0.03, 0.1):
        rows.append(
            (
                f"kalman q={q:g}, table from a calibration run",
                figures(EstimatorConfig(table=built, jerk_psd=q)),
            )
        )
    cols = ["noise30", "noise60", "noise150", "ripple", "ramp", "step_peak", "settle_ms", "a_noise"]
    print(f"jitter {JITTER * 1e6:.0f} us, pattern seed 0 (sigma 3 %); velocity errors in % of speed")
    print(f"{'filter':<40}" + "".join(f"{c:>11}" for c in cols))
    for name, r in rows:  # noqa: B007
        print(f"{name:<40}" + "".join(f"{r[c]:>11.3f}" if c in r else f"{'-':>11}" for c in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
