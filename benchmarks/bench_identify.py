"""Identification of three hidden rigs through the graph: `mts identify record` (the default
protocol, lockstep, the test-bed's sensor noise on) on each rig of
mts_core.identification.examples.HIDDEN_RIGS, `mts identify fit` from its bag alone, and the
recovery of every parameter; then the closed-loop check, `mts step --controller fuzzy4
--profile testbed` on the fitted plant.yaml against the hidden plant (true sheet speed RMS).
Prints the wall times of record (goal <= 180 s) and fit (goal <= 60 s) beside them. Run:

    mts bench identify [--rigs H1,H2,H3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOALS = {"record": 180.0, "fit": 60.0}
TOL = {"creep_coefficient": 0.10, "creep_exponent": 0.10, "runout": 0.10, "phase": 0.2, "adjuster": 0.15,
       "drag": 0.15, "closed_loop": 0.20}  # fmt: skip
OMEGA = 6.0  # rad/s (60 mm/s): where the driven drag torque is compared


def mts(*args: str) -> tuple[float, subprocess.CompletedProcess[str]]:
    t = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"mts {' '.join(args)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return time.monotonic() - t, r


def read_csv(path: Path, key: str, value: str) -> dict[str, str]:
    with open(path, newline="", encoding="utf-8") as f:
        return {r[key]: r[value] for r in csv.DictReader(f)}


def main() -> int:
    from mts_core.identification.examples import HIDDEN_RIGS
    from mts_core.plant import load_plant_config
    from mts_core.plant.config import plant_yaml_with

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rigs", default=",".join(HIDDEN_RIGS))
    p.add_argument(
        "--keep", type=Path, default=None, help="keep the runs here (default: a temporary directory)"
    )
    ns = p.parse_args()
    root = ns.keep or Path(tempfile.mkdtemp(prefix="bench-identify-"))
    root.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, name in enumerate(ns.rigs.split(",")):
        hidden = root / f"{name}.yaml"
        hidden.write_text(plant_yaml_with("profile: testbed\n", HIDDEN_RIGS[name]), encoding="utf-8")
        cfg = load_plant_config(hidden)
        rec, fit = root / f"{name}-record", root / f"{name}-fit"
        t_rec, _ = mts(
            "identify",
            "record",
            "--plant",
            str(hidden),
            "--seed",
            str(i + 1),
            "--out",
            str(rec),
            "--overwrite",
        )
        t_fit, _ = mts("identify", "fit", str(rec), "--out", str(fit), "--overwrite")
        e = {k: float(v) for k, v in read_csv(fit / "fit.csv", "parameter", "value").items()}
        val = read_csv(fit / "validation.csv", "bag", "nrmse_measured_slip")
        co, ro, tb = cfg.contact, cfg.rollers, cfg.testbed
        drag = ro.bearing_torque_driven + tb.encoder_torque + ro.bearing_viscous_driven * OMEGA
        err = {
            "creep_coefficient": e["contact.creep_coefficient"] / co.creep_coefficient - 1,
            "creep_exponent": e["contact.creep_exponent"] / co.creep_exponent - 1,
            "runout_driving": e["testbed.runout_driving"] / tb.runout_driving - 1,
            "runout_driven": e["testbed.runout_driven"] / tb.runout_driven - 1,
            "phase_driving": math.remainder(
                e["testbed.runout_phase_driving"] - tb.runout_phase_driving, 2 * math.pi
            ),
            "phase_driven": math.remainder(
                e["testbed.runout_phase_driven"] - tb.runout_phase_driven, 2 * math.pi
            ),
            "adjuster": e["testbed.adjuster_stiffness"] / tb.adjuster_stiffness - 1,
            "drag": (e["driven.coulomb_torque"] + OMEGA * e["driven.viscous"]) / drag - 1,
        }
        rms = {}
        for which, plant in (("hidden", hidden), ("twin", fit / "plant.yaml")):
            out = root / f"{name}-step-{which}"
            mts("step", "--controller", "fuzzy4", "--profile", "testbed", "--plant", str(plant), "--out", str(out),
                "--overwrite")  # fmt: skip
            rms[which] = float(read_csv(out / "metrics.csv", "controller", "true_steady_rms_pct")["fuzzy4"])
        err["closed_loop"] = rms["twin"] / rms["hidden"] - 1
        rows.append((name, t_rec, t_fit, err, rms, next(iter(val.values()), "nan")))
        print(f"{name}: record {t_rec:.0f} s, fit {t_fit:.1f} s", flush=True)
    print()
    print(f"{'rig':<4} {'record s':>8} {'fit s':>6} {'C':>7} {'exp':>7} {'e1':>7} {'e2':>7} {'phi1':>7} {'phi2':>7} "
          f"{'k':>7} {'drag':>7} {'fuzzy4 RMS hidden/twin':>24}")  # fmt: skip
    ok = True
    for name, t_rec, t_fit, err, rms, _v in rows:

        def pct(k: str, err: dict[str, float] = err) -> str:
            return f"{100 * err[k]:+6.1f}%"

        print(f"{name:<4} {t_rec:8.0f} {t_fit:6.1f} {pct('creep_coefficient')} {pct('creep_exponent')} "
              f"{pct('runout_driving')} {pct('runout_driven')} {err['phase_driving']:+7.3f} {err['phase_driven']:+7.3f} "
              f"{pct('adjuster')} {pct('drag')} {rms['hidden']:10.3f}/{rms['twin']:.3f} ({pct('closed_loop')})")  # fmt: skip
        ok &= t_rec <= GOALS["record"] and t_fit <= GOALS["fit"]
        ok &= all(
            abs(err[k]) <= TOL[k]
            for k in ("creep_coefficient", "creep_exponent", "adjuster", "drag", "closed_loop")
        )
        ok &= abs(err["runout_driving"]) <= TOL["runout"] and abs(err["runout_driven"]) <= TOL["runout"]
        ok &= abs(err["phase_driving"]) <= TOL["phase"] and abs(err["phase_driven"]) <= TOL["phase"]
    print(f"\ngoals: record <= {GOALS['record']:.0f} s, fit <= {GOALS['fit']:.0f} s; C, exponent, run-out within 10 %, "
          f"phases 0.2 rad, adjuster and driven drag 15 %, closed loop 20 %: {'met' if ok else 'NOT met'}")  # fmt: skip
    print(f"runs in {root}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
