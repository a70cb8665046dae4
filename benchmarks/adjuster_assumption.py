"""What the envelope's light-force misses rest on: the adjuster's spring, an assumption
(docs/plant.md: 1000 N/m, "0.7 N at 0.7 mm"). The position adjuster holds the driven shaft
through that spring, so the rollers' run-out (38 um each) swings the nip force by up to
K (e1 + e2) about its setting, and the nip's grip mu1 N with it. The sheet needs, to move at
its target, the driven shaft's drag (its encoder's and bearing's Coulomb torque and the
bearing's viscous torque at the sheet's speed, over R2) plus the guide's friction (mu3 times
the sheet's weight). Where the grip at the force's low point
is below that drag no law can hold the sheet: the nip slides, and the sheet stalls on the
guide. That static force balance is this benchmark's prediction; the closed loop is the check.

For each --stiffness K (testbed.adjuster_stiffness, N/m) the test-bed plant with that spring
is designed on as a lab designs on a twin of its rig:

1. its own slip map, the open-loop sweep the shipped map was made with (``mts sweep
   --profile testbed --sim-seconds 3 --forces ... --speeds ... --set
   testbed.adjuster_stiffness=K``; the shipped map is that sweep at 1000 N/m);
2. ``mts envelope`` of --controller on --estimator over --forces x --speeds x --seeds with
   ``--set testbed.adjuster_stiffness=K --set controller.slip_map_file=<that map>``.

A --set given here goes to both verbs when it is a plant parameter (and the margins are
figured on that plant: ``--set testbed.encoder_torque=5e-5``), to the envelopes alone when it
is the estimator's or the controller's (``--set controller.runout_feedforward=false``).

Per K and point it prints the prediction (the grip's margin at the force's low point over the
drag, mN, and that margin over the grip mu1 N: below 0 the nip cannot drive the sheet) beside
the worst seed's true steady / whole-sheet RMS, the share of the sheet's time stalled, the
nip force's measured range and why the point misses (mts envelope's "why"); then per K how
many points meet the bars and how many are worse than --limit (2 %: issue 25's "no point
worse"), and how many of the points the prediction decides it got right: a negative margin
(the nip slides once a turn) predicts that the point misses its bars; a margin of a fifth of
the grip or more, that the grip does not decide it (no stall, nothing worse than --limit).
Between the two the balance says nothing: the sheet's inertia carries it through a short
slide.

Run:

    mts bench adjuster_assumption [--stiffness 0,250,500,1000] [--forces 0.1,0.2]
        [--speeds 0.03,0.06,0.09,0.12,0.15] [--seeds 0,1,2] [--controller fuzzy4]
        [--estimator fused] [--set SECTION.NAME=VALUE ...] [--out DIR]

Exit status 0 (a table of findings, not a pass mark); 1 when a verb it runs fails; 2 for a
bad option, naming it (a --set is checked as the verbs check it before anything runs).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

COMFORTABLE = 0.2  # 1: a margin of this share of the grip or more is predicted to hold
# plant values each run sets itself, or that would leave the margins on another plant
NOT_SET = (
    "testbed.adjuster_stiffness",
    "controller.slip_map_file",
    "profile",
    "contact.normal_force",
    "sheet.model",
)


def drag(cfg: Any, speed: float) -> float:
    """N, what the nip must pull against to move the (rigid) sheet at ``speed`` (m/s) at a
    steady speed: the driven shaft's Coulomb (encoder, bearing) and viscous torque over its
    radius, the driven roller turning at the sheet's speed (its contact not sliding), plus the
    guide's friction under the sheet's weight."""
    from mts_core.plant.config import G

    ro, tb = cfg.rollers, cfg.testbed
    r2 = ro.radius_driven
    torque = tb.encoder_torque + ro.bearing_torque_driven + ro.bearing_viscous_driven * speed / r2
    return torque / r2 + cfg.guide.mu * cfg.sheet.mass * G


def margin(cfg: Any, force: float, stiffness: float, speed: float) -> tuple[float, float]:
    """(N, 1): the grip at the nip force's low point, mu1 (N - K (e1 + e2)) (0 where the nip
    opens), less :func:`drag`; and that margin over the grip at the setting, mu1 N (NaN for
    no grip)."""
    tb = cfg.testbed
    low = max(0.0, force - stiffness * (tb.runout_driving + tb.runout_driven))
    m = cfg.contact.mu_driving * low - drag(cfg, speed)
    grip = cfg.contact.mu_driving * force
    return m, m / grip if grip > 0.0 else math.nan


def mts(*args: str) -> None:
    """Run one mts verb; its output is kept out of the table, and a failure ends the benchmark."""
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stdout[-2000:] + r.stderr[-2000:])
        raise SystemExit(f"adjuster_assumption: mts {args[0]} exited {r.returncode}")


def text(xs: list[float] | list[int]) -> str:
    """A list as the verbs' options take it, every digit kept (str of a float round-trips)."""
    return ",".join(str(x) for x in xs)


def finite_or_nan(values: list[Any], pick: Any) -> float:
    """``pick`` (min or max) of the finite values, NaN when there is none."""
    vals = [float(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
    return float(pick(vals)) if vals else math.nan


def main(argv: list[str] | None = None) -> int:
    import pyarrow.parquet as pq
    from mts_bringup.cli.options import number, number_list, seed_list
    from mts_bringup.experiments.envelope import STALLED, over_bars, point_rows
    from mts_bringup.experiments.options import (
        FORCE_RANGE,
        LAW_SECTIONS,
        TARGET_SPEED_RANGE,
        law_settings,
        parse_plant_set,
    )
    from mts_core.control.laws import CONTROLLERS
    from mts_core.control.slipmap import SlipMap
    from mts_core.data import data_file
    from mts_core.estimation.counting import METHODS
    from mts_core.plant import load_plant_config

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stiffness", type=number_list("stiffness (N/m)", 0.0, 1e5), default="0,250,500,1000",
                    help="adjuster stiffnesses, N/m (default 0,250,500,1000)")  # fmt: skip
    ap.add_argument("--forces", type=number_list("forces (N)", *FORCE_RANGE), default="0.1,0.2")
    ap.add_argument("--speeds", type=number_list("speeds (m/s)", *TARGET_SPEED_RANGE),
                    default="0.03,0.06,0.09,0.12,0.15")  # fmt: skip
    ap.add_argument("--seeds", type=seed_list, default="0,1,2")
    ap.add_argument("--controller", default="fuzzy4", choices=CONTROLLERS)
    ap.add_argument("--estimator", default="fused", choices=METHODS)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.NAME=VALUE",
                    help="a plant parameter for every sweep and envelope (and the margins), an estimator or "
                         "controller setting for every envelope (not " + ", ".join(NOT_SET) + ")")  # fmt: skip
    ap.add_argument("--steady-bar", type=number("steady bar (%)", 0.0, 100.0), default=0.3)
    ap.add_argument("--whole-bar", type=number("whole bar (%)", 0.0, 100.0), default=0.5)
    ap.add_argument("--limit", type=number("limit (%)", 0.0, 1000.0), default=2.0,
                    help="%%: a point worse than this (steady or whole) is counted (default 2)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=None,
                    help="where the sweeps and envelopes go (default: a temporary directory)")  # fmt: skip
    ns = ap.parse_args(argv)
    for name, values in (("--stiffness", ns.stiffness), ("--forces", ns.forces), ("--speeds", ns.speeds)):
        if len(set(values)) != len(values):
            ap.error(f"{name}: a value given twice")
    try:
        sets = parse_plant_set(ns.sets)
        for key in sets:
            if key in NOT_SET:
                raise ValueError(f"--set {key}: this benchmark sets it itself")
        law_settings(ns.sets)  # the estimator's and the controller's, as the envelope checks them
        plant_sets = {k: v for k, v in sets.items() if not k.startswith(LAW_SECTIONS)}
        # the plant the margins are figured on: the file the verbs read, with the plant --sets
        cfg = load_plant_config(data_file("plant.yaml"), {"profile": "testbed", **plant_sets})
    except ValueError as e:
        ap.error(str(e))
    plant_args = [a for k, v in plant_sets.items() for a in ("--set", f"{k}={v}")]
    law_args = [a for i in ns.sets if i.strip().startswith(LAW_SECTIONS) for a in ("--set", i)]
    out = (ns.out or Path(tempfile.mkdtemp(prefix="mts-adjuster-"))).absolute()
    out.mkdir(parents=True, exist_ok=True)
    # the sweep of the shipped map's forces and speeds (and those asked): the gain schedule reads
    # the map at the rule bases' point (0.7 N, 60 mm/s) too, so a map of fewer rows is another law
    shipped = SlipMap.load(data_file("slip_map.csv"))
    sweep_forces = sorted(set(ns.forces) | set(shipped.forces))
    sweep_speeds = sorted(set(ns.speeds) | set(shipped.roller_speeds()))
    print(f"{ns.controller} on the {ns.estimator} estimate, test-bed profile, seeds {text(ns.seeds)}, each "
          f"stiffness with its own slip map; bars {ns.steady_bar} / {ns.whole_bar} %; out {out}")  # fmt: skip
    print(f"{'K N/m':>6}{'N':>5}{'mm/s':>6}  {'margin mN':>9} {'of grip':>7}  {'steady / whole %':>17}  "
          f"{'stall':>5}  {'nip force N':>11}  why")  # fmt: skip
    summary = []
    for k in ns.stiffness:
        d = out / f"k{k:g}"
        spring = ["--set", f"testbed.adjuster_stiffness={k}"]
        mts("sweep", "--profile", "testbed", "--sim-seconds", "3", "--forces", text(sweep_forces),
            "--speeds", text(sweep_speeds), *spring, *plant_args, "--out", str(d / "sweep"), "--overwrite")  # fmt: skip
        mts("envelope", "--controllers", ns.controller, "--estimators", ns.estimator, "--forces", text(ns.forces),
            "--speeds", text(ns.speeds), "--seeds", text(ns.seeds), *spring, *plant_args,
            "--set", f"controller.slip_map_file={d / 'sweep' / 'results.csv'}", *law_args,
            "--out", str(d / "envelope"), "--overwrite")  # fmt: skip
        runs = pq.read_table(d / "envelope" / "envelope.parquet").to_pylist()  # typed, full precision
        points = {
            (p["normal_force_n"], p["target_speed_mps"]): p
            for p in point_rows(runs, ns.steady_bar, ns.whole_bar)
        }
        met = worse = held = judged = 0
        for f in ns.forces:
            for v in ns.speeds:
                point = points[(f, v)]
                sel = [r for r in runs if r["normal_force_n"] == f and r["target_speed_mps"] == v]
                worst = next(r for r in sel if r["seed"] == point["worst_seed"])
                stall = finite_or_nan([r.get("true_stall_fraction") for r in sel], max)
                lo = finite_or_nan([r.get("true_nip_force_min_n") for r in sel], min)
                hi = finite_or_nan([r.get("true_nip_force_max_n") for r in sel], max)
                # worse than the limit, or no figure to tell (a run that did not complete)
                bad = any(over_bars(r, ns.limit, ns.limit) > 1.0 for r in sel)
                stalled = not stall < STALLED  # a NaN stall is no evidence of holding
                m, share = margin(cfg, f, k, v)
                met += point["meets"]
                worse += bad
                if m < 0.0 or share >= COMFORTABLE:  # a prediction either way
                    judged += 1
                    held += (not point["meets"]) if m < 0.0 else not (stalled or bad)
                steady = finite_or_nan([worst.get("true_steady_rms_pct")], max)
                whole = finite_or_nan([worst.get("true_whole_rms_pct")], max)
                print(f"{k:>6g}{f:>5g}{v * 1e3:>6.0f}  {1e3 * m:>9.1f} {100 * share:>6.0f}%  "
                      f"{steady:>7.2f} / {whole:<7.2f}  "
                      f"{100 * stall:>4.0f}%  {lo:.3f}-{hi:.3f}  {point['why'] or 'meets'}")  # fmt: skip
        summary.append((k, met, worse, held, judged))
    n = len(ns.forces) * len(ns.speeds)
    for k, met, worse, held, judged in summary:
        print(f"K {k:g} N/m: {met} of {n} points meet, {worse} worse than {ns.limit:g} %; the force balance "
              f"predicted {held} of the {judged} points it decides (margin < 0: the point misses its bars; "
              f">= {100 * COMFORTABLE:.0f} % of the grip: no stall and within {ns.limit:g} %)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
