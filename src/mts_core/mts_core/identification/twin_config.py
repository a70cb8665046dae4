"""From fitted estimates to the twin: a complete test-bed plant.yaml, fit.csv, and the
validation of the twin replaying a recording's own commands (NRMSE on held-out segments)."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from mts_core.estimation.estimator import MEASUREMENT_QUALITY
from mts_core.identification.fit import FitError, FitResult, nip_interval
from mts_core.identification.recording import Recording
from mts_core.identification.twin import Drive, drive_of, simulate
from mts_core.plant.config import _LIMITS, PlantConfig, load_plant_config

# fitted estimate -> the plant parameter it sets (the drags: bearings and encoder as one)
PLANT_KEYS = {
    "contact.creep_coefficient": "contact.creep_coefficient",
    "contact.creep_exponent": "contact.creep_exponent",
    "testbed.runout_driving": "testbed.runout_driving",
    "testbed.runout_phase_driving": "testbed.runout_phase_driving",
    "testbed.runout_driven": "testbed.runout_driven",
    "testbed.runout_phase_driven": "testbed.runout_phase_driven",
    "testbed.adjuster_stiffness": "testbed.adjuster_stiffness",
    "driven.coulomb_torque": "rollers.bearing_torque_driven",
    "driven.viscous": "rollers.bearing_viscous_driven",
    "driving.coulomb_torque": "rollers.bearing_torque_driving",
    "driving.viscous": "rollers.bearing_viscous_driving",
}
UNITS_NOTE = "SI units throughout (no _mm keys): written by mts identify fit"


def fitted_overrides(result: FitResult, base: PlantConfig) -> dict[str, Any]:
    """Dotted plant parameters the fit sets. The shafts' Coulomb drag is fitted as one
    quantity per shaft (bearings + encoder: the data cannot part them), so the encoder's own
    torque goes to 0 and the bearing torque carries the whole; without a coast-down the
    driving shaft keeps the base's total."""
    est = result.estimates
    out: dict[str, Any] = {"profile": "testbed", "testbed.encoder_torque": 0.0}
    for name, key in PLANT_KEYS.items():
        if name in est:
            v = est[name].value
            if "phase" in key:
                v = math.remainder(v, 2 * math.pi)
            out[key] = float(v)
    if "driving.coulomb_torque" not in est:
        out["rollers.bearing_torque_driving"] = (
            base.rollers.bearing_torque_driving + base.testbed.encoder_torque
        )
    for key, v in out.items():
        if key in ("profile",) or "phase" in key:
            continue
        section, _, name = key.partition(".")
        lo, hi = _LIMITS[section][name]
        if not (math.isfinite(v) and lo <= v <= hi):
            src = next((n for n, k in PLANT_KEYS.items() if k == key), key)
            raise FitError(f"the fitted {src} = {v:.4g} is outside its physical range [{lo}, {hi}] "
                           f"({est[src].signal if src in est else 'derived'}): the bag does not hold what the model needs")  # fmt: skip
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or isinstance(v, str):
        return str(v).lower() if isinstance(v, bool) else v
    if isinstance(v, int):
        return str(v)
    return repr(float(v)) if abs(v) >= 1e-3 or v == 0 else f"{v:.6e}"


def plant_yaml(result: FitResult, base: PlantConfig, base_source: str, sources: list[str]) -> str:
    """A complete plant config (every section and parameter, SI) with the fitted values set,
    each commented with its 95 % interval and signal; the intervals again in ``uncertainty:``."""
    over = fitted_overrides(result, base)
    cfg = base.with_overrides(over)
    by_key = {PLANT_KEYS[n]: e for n, e in result.estimates.items() if n in PLANT_KEYS}
    lines = [
        "# The twin of a rig: the test-bed plant fitted by `mts identify fit` to",
        *[f"#   {s}" for s in sources],
        f"# The parameters marked 'fitted' come from those bags (95 % intervals); the rest from {base_source}.",
        "# " + UNITS_NOTE + ". Bearings' Coulomb torques are the whole shaft's (bearings + encoder):",
        "# the data cannot part them, so testbed.encoder_torque is 0.",
        "",
        "profile: testbed",
        "",
    ]
    for f in dataclasses.fields(cfg):
        if f.name == "profile":
            continue
        sec = getattr(cfg, f.name)
        lines.append(f"{f.name}:")
        for g in dataclasses.fields(sec):
            key = f"{f.name}.{g.name}"
            v = getattr(sec, g.name)
            note = ""
            e = by_key.get(key)
            if e is not None:
                note = f"  # fitted: 95 % [{e.low:.4g}, {e.high:.4g}] {e.unit}, from {e.signal}"
            elif key == "testbed.encoder_torque":
                note = "  # 0: the encoders' drag is in the bearing torques (fitted per shaft)"
            elif key == "rollers.bearing_torque_driving" and "driving.coulomb_torque" not in result.estimates:
                note = "  # not identified (no coast-down in the bags): the base's bearing + encoder torque"
            lines.append(f"  {g.name}: {_fmt(v)}{note}")
        lines.append("")
    lines.append("# 95 % intervals of the fitted parameters (mts robust --plant draws around them)")
    lines.append("uncertainty:")
    for key, e in by_key.items():
        lo, hi = e.low, e.high
        if "phase" not in key:
            section, _, name = key.partition(".")
            plo, phi = _LIMITS[section][name]
            lo, hi = max(lo, plo), min(hi, phi)
        else:
            c = math.remainder(e.value, 2 * math.pi)
            lo, hi = c - e.half_width, c + e.half_width
        lines.append(f"  {key}: [{_fmt(lo)}, {_fmt(hi)}]")
    return "\n".join(lines) + "\n"


def write_fit_csv(path: Path, result: FitResult) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["parameter", "value", "low_95", "high_95", "unit", "signal", "residual_rms", "residual_unit",
                    "plant_key"])  # fmt: skip
        for e in result.estimates.values():
            w.writerow([e.name, f"{e.value:.6g}", f"{e.low:.6g}", f"{e.high:.6g}", e.unit, e.signal,
                        f"{e.residual_rms:.4g}", e.residual_unit, PLANT_KEYS.get(e.name, "")])  # fmt: skip


# -- replay and validation -------------------------------------------------------------------
def replay_drive(rec: Recording, cfg: PlantConfig) -> Drive:
    """The drive of ``rec`` with its events where the data puts them: each sheet fed so that
    it enters the nip when the load cells saw it enter, each force the load cells' reading
    (with a sheet in the nip, as the plant's normal_force means), each cut where the driving
    roller begins to coast."""
    drive = drive_of(rec)
    feeds: list[float] = []
    by_force: dict[float, list[float]] = {}
    spans = rec.segment_spans()
    for m, t0, t1 in spans:
        seg = m.segment
        if seg.kind != "sheet":
            continue
        ms = (
            (rec.sheet_t >= t0)
            & (rec.sheet_t < t1)
            & rec.sheet_present
            & (rec.sheet_quality >= MEASUREMENT_QUALITY)
        )
        v = float(np.median(rec.sheet_v[ms])) if ms.any() else seg.speed
        try:
            t_in, _step, _sd = nip_interval(rec, t0, t1, cfg.sheet.length / max(v, 1e-3))
        except FitError:
            continue
        feeds.append(max(t0, t_in - cfg.sheet.start_gap / max(seg.speed, 1e-3)))
        mf = (rec.force_t >= t_in + 0.3) & (rec.force_t < t_in + cfg.sheet.length / max(v, 1e-3) - 0.3)
        if mf.any():
            by_force.setdefault(seg.force, []).append(float(np.mean(rec.force[mf])))
    drive.feeds = feeds
    # forces: the level each set force gave with a sheet in the nip
    forces: list[tuple[float, float]] = []
    last = math.nan
    for m, t0, _t1 in spans:
        f = m.segment.force
        if f != last:
            level = float(np.median(by_force[f])) if f in by_force else f
            forces.append((0.0 if not forces else t0, level))
            last = f
    drive.forces = forces
    cuts = []
    for a, b in drive.cuts:
        sel = (rec.enc_t >= a - 0.1) & (rec.enc_t < b)
        t = rec.enc_t[sel]
        th = rec.theta[sel, 0]
        if t.size > 20:
            w = np.gradient(th, t)
            w0 = float(np.median(w[t < a + 0.005])) if (t < a + 0.005).any() else float(w[0])
            drop = np.nonzero((t >= a - 0.05) & (w < 0.97 * w0))[0]
            if drop.size:
                a = max(a - 0.05, float(t[drop[0]]) - 0.01)
        cuts.append((a, b))
    drive.cuts = cuts
    return drive


def shaft_speeds(t: np.ndarray, theta: np.ndarray, window: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """(t, omega): both shafts' speeds (rad/s) by central differences of the angles over ``window`` s."""
    dt = float(np.median(np.diff(t)))
    h = max(1, int(round(window / 2 / dt)))
    return t[h:-h], (theta[2 * h :] - theta[: -2 * h]) / (t[2 * h :] - t[: -2 * h])[:, None]


def _range(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.percentile(x, 99) - np.percentile(x, 1)) if x.size >= 10 else math.nan


def _nrmse(meas: np.ndarray, model: np.ndarray, span: float) -> float:
    ok = np.isfinite(meas) & np.isfinite(model)
    if ok.sum() < 10 or not span > 0:
        return math.nan
    return float(np.sqrt(np.mean((meas[ok] - model[ok]) ** 2)) / span)


def validate(
    rec: Recording, twin: Recording, spans: list[tuple[float, float]], radius: float
) -> dict[str, float]:
    """NRMSE of the twin against the bag over ``spans``: the RMS error there over the measured
    signal's 1-99 % range over the whole recording (its operating range: a signal held near
    one level in a span is not judged against its own tiny spread). Signals: the two encoder
    speeds, the load-cell force, the measured slip (driving roller speed less the line
    sensors' sheet speed, where they read the sheet)."""

    def within(t: np.ndarray) -> np.ndarray:
        m = np.zeros(t.size, dtype=bool)
        for a, b in spans:
            m |= (t >= a) & (t < b)
        return m

    tb, wb = shaft_speeds(rec.enc_t, rec.theta)
    tt, wt = shaft_speeds(twin.enc_t, twin.theta)
    mb = within(tb)
    out = {}
    for i, name in enumerate(("driving_speed", "driven_speed")):
        model = np.interp(tb[mb], tt, wt[:, i]) * radius
        out[name] = _nrmse(wb[mb, i] * radius, model, _range(wb[:, i] * radius))
    mf = within(rec.force_t)
    out["load_cell_force"] = _nrmse(
        rec.force[mf], np.interp(rec.force_t[mf], twin.force_t, twin.force), _range(rec.force)
    )
    # measured slip where both read the sheet
    vb = np.interp(rec.sheet_t, tb, wb[:, 0]) * radius - rec.sheet_v
    vt = np.interp(twin.sheet_t, tt, wt[:, 0]) * radius - twin.sheet_v
    reading = rec.sheet_present & (rec.sheet_quality >= MEASUREMENT_QUALITY)
    okb = reading & within(rec.sheet_t)
    okt = twin.sheet_present & (twin.sheet_quality >= MEASUREMENT_QUALITY)
    model = np.where(np.interp(rec.sheet_t, twin.sheet_t, okt.astype(float)) > 0.99,
                     np.interp(rec.sheet_t, twin.sheet_t, vt), np.nan)  # fmt: skip
    out["measured_slip"] = _nrmse(vb[okb], model[okb], _range(vb[reading]))
    return out


def replay(rec: Recording, fitted: PlantConfig, seed: int = 0) -> Recording:
    """The twin ``fitted`` over the drive ``rec`` holds (replay_drive)."""
    return simulate(fitted, replay_drive(rec, fitted), seed=seed)


def load_base(path: str | Path | None) -> tuple[PlantConfig, str]:
    """The config a fit takes its unfitted parameters from: ``path``, else the shipped
    plant.yaml, on the test-bed profile."""
    from mts_core.data import data_file

    if path is None:
        return load_plant_config(
            data_file("plant.yaml"), {"profile": "testbed"}
        ), "the shipped mts_core/data/plant.yaml"
    return load_plant_config(path, {"profile": "testbed"}), str(path)
